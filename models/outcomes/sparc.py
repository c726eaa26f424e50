"""SPARC, the spectral arc length of a speed profile (Balasubramanian et al. 2015).

``sparc`` answers one profile; ``sparc_rows`` a matrix of magnitude spectra at once
(what the batch computation uses for every movement).
"""

from __future__ import annotations

import math

import numpy as np

from models.outcomes.registry import SPARC_AMP_TH, SPARC_FC_HZ


def sparc(
    speed: np.ndarray,
    fs: float,
    fc: float = SPARC_FC_HZ,
    amp_th: float = SPARC_AMP_TH,
    padlevel: int = 4,
) -> float | None:
    """Spectral arc length of one speed profile (Balasubramanian et al. 2015).

    The maths of ``backend.analysis.sparc`` (the whole-episode version it replaces):
    magnitude spectrum of the zero-padded profile normalised to its maximum, kept up
    to ``fc`` and then up to the last frequency whose magnitude reaches ``amp_th``;
    SPARC is minus the arc length of that curve with the frequency axis normalised
    to 0..1.  Closer to 0 is smoother.  ``None`` for fewer than 4 samples or a zero
    profile.
    """
    speed = np.asarray(speed, dtype=float)
    if speed.size < 4 or not np.isfinite(fs) or fs <= 0 or not np.any(speed):
        return None
    nfft = int(2 ** (np.ceil(np.log2(speed.size)) + padlevel))
    mag = np.abs(np.fft.rfft(speed, nfft))
    value = float(sparc_rows(mag[None, :], np.array([fs]), nfft, fc, amp_th)[0])
    return value if math.isfinite(value) else None


def sparc_rows(mag: np.ndarray, fs: np.ndarray, nfft: int, fc: float, amp_th: float) -> np.ndarray:
    """SPARC of each row of a magnitude-spectrum matrix (rows: profiles, bins 0..nfft/2)."""
    nbin = mag.shape[1]
    peak = mag.max(axis=1)
    ok = mag >= (amp_th * peak)[:, None]
    kmax = np.minimum(np.floor(fc * nfft / fs).astype(np.int64), nbin - 1)  # last bin <= fc
    if kmax.size and kmax.min() < nbin - 1:
        ok &= np.arange(nbin)[None, :] <= kmax[:, None]
    last = nbin - 1 - np.argmax(ok[:, ::-1], axis=1)  # the peak bin is always ok
    width = max(int(last.max()) + 1, 2) if last.size else 2
    with np.errstate(invalid="ignore", divide="ignore"):
        m = mag[:, :width] / peak[:, None]
        df = np.where(last > 0, 1.0 / np.maximum(last, 1), 0.0).astype(m.dtype)
    seg = np.hypot(df[:, None], np.diff(m, axis=1))
    seg[np.arange(width - 1)[None, :] >= last[:, None]] = 0.0
    out = -seg.sum(axis=1, dtype=np.float64)
    return np.where(peak > 0, out, np.nan)
