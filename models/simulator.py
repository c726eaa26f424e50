"""A MyoPro 2 elbow simulator: a proportional Dual Mode device worn by a simulated user.

Used for demo data, test data and, later, for checking recommendations against a
known ground truth.  numpy only; nothing here imports ``backend``.

Device (proportional Dual Mode: the seed paper, Findik, Coco & Azadeh, "Investigating
Adaptive Tuning of Assistive Exoskeletons using Offline Reinforcement Learning:
Challenges and Insights"; and ``docs/design/session-data.md``)
----------------------------------------------------------------------------------
At every sample ``i`` the device reads the two efforts (device units 0..100)::

    dominant = biceps if E_b >= E_t else triceps      (a tie counts as biceps)
    dE       = E_dominant - E_opposing                (>= 0)
    S        = min(k_p * dE, 100)  if dE > th_dominant  else 0      (dimensionless)
    angle[i+1] = clip(angle[i] + dir * S * DEG_PER_S_PER_SPEED * (t[i+1] - t[i]), 0, 135)

with ``dir = +1`` (flexion, angle increases) when the biceps dominates and ``-1``
(extension) when the triceps dominates.  **Discrete-time convention**: the
efforts logged at sample ``i`` set the motion from sample ``i`` to ``i + 1``; the
efforts of the last sample move nothing.  ``device_speed`` and ``device_step``
implement exactly this, so the law can be checked on any simulated episode.
Speed 100 is taken to be 90 deg/s at the elbow (``DEG_PER_S_PER_SPEED = 0.9``,
an assumption: a brisk but not ballistic curl); ``k_p`` defaults to 2, so a
delta effort of 50 or more runs at full speed and a delta of 20 at 36 deg/s.
Gains scale the sEMG before the effort is computed: the simulated user's
activity is expressed in *unity-gain effort units* (the effort the device would
show at gain 1.0) and the logged effort is ``clip(round(gain * activity), 0, 100)``,
so gains scale tone and noise as well as voluntary drive.

Simulated user
--------------
The user follows a task's planned target angle ``theta*(t)`` (minimum-jerk moves
between holds).  With the reaction lag ``L`` (samples) the user sees the error
``e = theta*[i-L] - theta[i-L]``, ignores it inside a tolerance ``tol``
(``e_dz = sign(e) * max(|e| - tol, 0)``) and drives the agonist with::

    v_int = v*[i] + e_dz / T_c                       intended speed (deg/s)
    X    <- X * exp(-dt / tau_x) + k_x * e_dz * dt      "push harder" when the arm lags;
                                                     reset when it points the wrong way,
                                                     bounded by the stronger muscle's max
    D0   = v_int / (k_p * DEG_PER_S_PER_SPEED) + X   the user's (threshold-blind) model
    D    = sign(D0) * max(|D0|, alpha * th_dir * min(|D0| / 2, 1))   partial threshold awareness
    D    = 0 while the target holds and |e| <= tol          ("meant to hold still")

``D > 0`` drives the biceps, ``D < 0`` the triceps; voluntary activity is capped
by the muscle's maximum, which fatigue lowers (``M_eff = M * (1 - F)``,
``F' = k_f * activity / 100 - F / tau_rec``).  The muscle activities are::

    U_b = tone_b + g * sin(theta)[vertical] + burst_b + r * max(-theta', 0) + A_b + c * A_t
    U_t = tone_t + p[horizontal]            + burst_t                      + A_t + c * A_b

(``c`` co-contraction, ``g`` the biceps' postural load against gravity in the
vertical task, ``p`` the triceps' stabilising activity while carrying the can in
the horizontal task, ``r`` the velocity-dependent stretch reflex of a spastic
biceps, ``burst`` occasional spastic bursts) and the sensor adds correlated
noise ``(sigma_abs + sigma_rel * U) * n``, ``n`` an AR(1) process.

This makes the thresholds matter both ways: a high threshold must be beaten by
voluntary drive (effort rises, movement starts late and, when ``M`` minus the
co-contraction cannot reach it, not at all: range of motion drops, lag grows);
a low one is crossed by tone, noise, postural activity and bursts while the user
means to hold still (unintended motion).  For ``"typical"`` on the paper grid
(seed 0, 10 episodes a pair), ranking pairs by ``mean(E_b + E_t) / 2 +
unintended / 2 + tracking RMSE`` (an ad-hoc score, not part of this module) puts
(20, 20) first for the vertical task (low biceps thresholds best) and (20, 25)
first for the horizontal task, whose triceps threshold must clear the postural
triceps activity, as the paper reports.

Tasks: ``"vertical"`` (curl: repeated flex/extend between about 15 and 115 deg,
biceps against gravity), ``"horizontal"`` (carrying a can between two places:
extension of about 35..50 deg from about 90 deg, triceps-driven, then back), and
any other label (e.g. ``"custom"`` or a clinic's own) gets a generic reach:
moves between random targets in 25..115 deg.  The label is kept as given.

Ground truth (``SimulatedEpisode.truth``, never in the data arrays):
``target_angle_deg`` (per sample), ``hold_mask`` (per sample: the target holds and
the user, seeing the arm within tolerance, produces no voluntary drive),
``unintended_motion_deg`` (sum of ``|angle[i+1] - angle[i]|`` over samples ``i`` in
the hold mask: motion the user did not ask for), ``tracking_rmse_deg``
(RMS of ``angle - target`` over the episode), plus ``intended_drive`` (D per
sample), ``profile``, ``k_p``, ``repeat`` and ``seed_key``.  Added for the outcome
metrics' validation and the ground-truth score (``true_score``):
``voluntary_effort_mean`` (mean over samples of the voluntary activity ``A_b + A_t``
in unity-gain effort units: the drive the user produces on purpose after weakness
and fatigue caps, without tone, reflex, bursts, co-contraction leak or noise; also
per muscle as ``voluntary_biceps_mean`` / ``voluntary_triceps_mean``, and over the
samples whose efforts moved the arm as ``voluntary_effort_moving_mean``; the mean
over all samples of the voluntary activity spent while the arm did not move, the
effort that achieved nothing, as ``voluntary_effort_still_mean``),
``onset_delay_s`` (median over the user's drive onsets, after no drive, of the time
until the arm first moves in the driven direction; NaN when none is followed),
``tracking_mae_deg`` (mean ``|angle - target|``), ``effort_sum_mean`` (mean over
samples of the logged ``E_b + E_t``), ``duration_min`` (``(t[-1] - t[0]) / 60``) and
``unintended_motion_deg_per_min`` (``unintended_motion_deg / duration_min``).

Lab annotations (issue 25): every truth also holds, per sample, ``intention`` (0 none,
1 biceps/flex, 2 triceps/extend: the sign of ``intended_drive``), ``fighting`` (1 where
the efforts of sample ``i`` move the arm to ``i + 1`` while the user wants no motion or
the other direction) and ``interaction_force_deg_s`` (the speed the user wants minus the
device's), and the episode's ``fighting_share``.  With ``annotate=True`` the episode's
``channels`` carry what a lab records from them (``lab_annotations``: label flips near
changes, dropouts, pressure ``daq_0`` / ``daq_1``), from a generator of their own.

``sample_population(n, seed)`` draws profiles from wide ranges of every user
parameter (for validation harnesses: training / held-out / reporting populations
use different seeds); a share ``SENSOR_DRIFT_SHARE`` of them has a sensor with slow
correlated noise (``sensor_drift``).

Closed loop (``simulate_closed_loop``): instead of a fixed pair, a policy
``(angle, E_b, E_t) -> (th_b, th_t)`` is asked at every sample and its answers are
held by ``models.policy``'s dwell and step limits before the device uses them;
the user realisations are those of the paired fixed-pair episodes, so the two
compare episode for episode (a constant policy reproduces a fixed pair exactly).

Randomness: every episode has its own ``numpy.random.Generator`` seeded from
``(seed, task, thresholds, repeat)`` (thresholds left out with ``paired=True``,
which gives every pair the same user realisation: common random numbers for
comparisons).  All random input is drawn before the time loop, so an episode is
identical whether simulated alone or in any batch.
"""

from __future__ import annotations

import zlib
from collections.abc import Callable, Iterable, Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from models.episode import Episode
from models.policy import DEFAULT_MAX_STEP, DEFAULT_MIN_DWELL_S, HoldLimits, ThresholdHold

ANGLE_MIN_DEG = 0.0
ANGLE_MAX_DEG = 135.0
MAX_SPEED = 100.0
#: Elbow speed (deg/s) per dimensionless speed unit: speed 100 ~ 90 deg/s (assumed).
DEG_PER_S_PER_SPEED = 0.9
#: Proportional multiplier used unless a call gives another.
DEFAULT_K_P = 2.0
EFFORT_MAX = 100.0

_KNOWN_TASKS = ("vertical", "horizontal")


# --------------------------------------------------------------------------- device


def device_speed(
    biceps_effort: np.ndarray | float,
    triceps_effort: np.ndarray | float,
    biceps_threshold: np.ndarray | float,
    triceps_threshold: np.ndarray | float,
    k_p: float = DEFAULT_K_P,
) -> np.ndarray:
    """Signed joint speed (dimensionless, -100..100; positive = flexion)."""
    e_b = np.asarray(biceps_effort, dtype=np.float64)
    e_t = np.asarray(triceps_effort, dtype=np.float64)
    biceps_dom = e_b >= e_t
    d_e = np.abs(e_b - e_t)
    th = np.where(biceps_dom, biceps_threshold, triceps_threshold)
    speed = np.where(d_e > th, np.minimum(k_p * d_e, MAX_SPEED), 0.0)
    return np.where(biceps_dom, speed, -speed)


def device_step(
    angle_deg: np.ndarray | float,
    biceps_effort: np.ndarray | float,
    triceps_effort: np.ndarray | float,
    biceps_threshold: np.ndarray | float,
    triceps_threshold: np.ndarray | float,
    dt_s: np.ndarray | float,
    k_p: float = DEFAULT_K_P,
) -> np.ndarray:
    """The angle one sample later, given this sample's angle and efforts."""
    s = device_speed(biceps_effort, triceps_effort, biceps_threshold, triceps_threshold, k_p)
    nxt = np.asarray(angle_deg, dtype=np.float64) + s * DEG_PER_S_PER_SPEED * np.asarray(dt_s)
    return np.clip(nxt, ANGLE_MIN_DEG, ANGLE_MAX_DEG)


# --------------------------------------------------------------------------- profiles


@dataclass(frozen=True)
class PatientProfile:
    """Parameters of a simulated user.  Efforts are unity-gain device units.

    max_effort_*:      maximum voluntary activity of each muscle (weakness)
    tone_*:            resting tone (activity with no intent)
    co_contraction:    fraction of the agonist drive that leaks to the antagonist
    noise_abs/rel:     sensor noise std = noise_abs + noise_rel * activity
    sensor_drift(_s):  std (and correlation time) of a slow correlated sensor noise
    noise_corr:        AR(1) coefficient of that noise per 0.05 s (envelope smoothing)
    reaction_lag_s:    delay of the visual/proprioceptive feedback
    correction_time_s: time constant the user means to close a seen error in
    push_gain:         effort per (deg * s) of accumulated lag ("push harder")
    push_leak_s:       leak time constant of that push
    threshold_awareness: share of the dominant threshold the user adds on purpose
    hold_tolerance_deg: error the user accepts while holding still
    burst_rate_per_min, burst_amplitude, burst_flexor_fraction: spastic bursts
    stretch_reflex:    biceps activity per deg/s of extension (velocity-dependent spasticity)
    fatigue_rate:      growth of fatigue per unit of activity (fraction per s at activity 100)
    fatigue_recovery_s: recovery time constant; max fatigue ``fatigue_max``
    gravity_load:      biceps postural activity at 90 deg in the vertical task
    carry_triceps:     triceps stabilising activity in the horizontal task
    tempo:             movement duration factor (>1 = slower than a healthy pace)
    tone_rise_per_min: biceps tone added per minute of the episode (spasticity rising
                       within a session; 0 = steady tone)
    biceps_gain, triceps_gain: device gains (0.2..20) set for this user
    """

    name: str
    description: str
    max_effort_biceps: float = 80.0
    max_effort_triceps: float = 65.0
    tone_biceps: float = 6.0
    tone_triceps: float = 4.0
    co_contraction: float = 0.2
    noise_abs: float = 3.0
    noise_rel: float = 0.08
    noise_corr: float = 0.6
    reaction_lag_s: float = 0.25
    correction_time_s: float = 0.5
    push_gain: float = 1.5
    push_leak_s: float = 2.0
    threshold_awareness: float = 0.5
    hold_tolerance_deg: float = 4.0
    burst_rate_per_min: float = 1.0
    burst_amplitude: float = 14.0
    burst_flexor_fraction: float = 0.8
    stretch_reflex: float = 0.03
    fatigue_rate: float = 0.004
    fatigue_recovery_s: float = 60.0
    fatigue_max: float = 0.6
    gravity_load: float = 6.0
    carry_triceps: float = 12.0
    tempo: float = 1.2
    biceps_gain: float = 1.0
    triceps_gain: float = 1.0
    tone_rise_per_min: float = 0.0
    #: A sensor that picks up slow correlated noise (skin contact, cable motion): std of an
    #: extra AR(1) noise per channel, unity-gain units, with correlation time
    #: ``sensor_drift_s`` (0: none).  It crosses low thresholds while the user holds still.
    sensor_drift: float = 0.0
    sensor_drift_s: float = 1.5

    def __post_init__(self) -> None:
        for g in (self.biceps_gain, self.triceps_gain):
            if not 0.2 <= g <= 20.0:
                raise ValueError(f"gain {g!r} outside 0.2..20")
        if not 0.0 <= self.co_contraction < 1.0:
            raise ValueError("co_contraction must be in [0, 1)")
        if self.tempo <= 0 or self.reaction_lag_s < 0:
            raise ValueError("tempo must be positive and reaction_lag_s non-negative")
        if self.sensor_drift < 0 or self.sensor_drift_s <= 0:
            raise ValueError("sensor_drift must be non-negative and sensor_drift_s positive")


PROFILES: dict[str, PatientProfile] = {
    p.name: p
    for p in (
        PatientProfile(
            name="typical",
            description=(
                "Stroke survivor with moderate weakness (triceps weaker than biceps), "
                "mild co-contraction and flexor tone, rare spastic bursts, slow reactions."
            ),
        ),
        PatientProfile(
            name="weak-triceps",
            description=(
                "As typical but the triceps reaches only about 35 units and the biceps "
                "co-activates more: extension fails against high triceps thresholds."
            ),
            max_effort_triceps=35.0,
            co_contraction=0.25,
            tone_triceps=3.0,
        ),
        PatientProfile(
            name="spastic",
            description=(
                "Marked flexor spasticity: high biceps tone, frequent strong biceps bursts "
                "and a velocity-dependent biceps stretch reflex that fights extension; "
                "needs higher biceps thresholds to hold still."
            ),
            tone_biceps=11.0,
            co_contraction=0.3,
            burst_rate_per_min=6.0,
            burst_amplitude=24.0,
            burst_flexor_fraction=0.9,
            stretch_reflex=0.25,
            noise_abs=3.0,
        ),
        PatientProfile(
            name="fatigue-prone",
            description=(
                "Moderate weakness that worsens quickly with use: maximum effort falls by up "
                "to 70% over an episode, the more so the harder the user has to push."
            ),
            max_effort_biceps=75.0,
            max_effort_triceps=60.0,
            fatigue_rate=0.04,
            fatigue_recovery_s=120.0,
            fatigue_max=0.7,
        ),
        PatientProfile(
            name="rising-spasticity",
            description=(
                "Flexor tone that starts low and rises through the session (about 45 units a "
                "minute): early on low thresholds move the arm freely, later the biceps "
                "tone crosses a low biceps threshold while the user means to hold still."
            ),
            tone_biceps=2.0,
            tone_rise_per_min=45.0,
            burst_rate_per_min=0.0,
        ),
        PatientProfile(
            name="noisy-sensor",
            description=(
                "As typical but the effort sensors pick up slow correlated noise (about 9 "
                "units, 1.5 s correlation): low thresholds move the arm while the user "
                "holds still."
            ),
            sensor_drift=9.0,
        ),
        PatientProfile(
            name="healthy-control",
            description=(
                "Unimpaired user: full strength, little tone, co-contraction and noise, no "
                "bursts or fatigue within an episode, fast reactions and healthy tempo."
            ),
            max_effort_biceps=100.0,
            max_effort_triceps=100.0,
            tone_biceps=2.0,
            tone_triceps=2.0,
            co_contraction=0.08,
            noise_abs=1.5,
            noise_rel=0.05,
            reaction_lag_s=0.18,
            correction_time_s=0.35,
            threshold_awareness=0.8,
            hold_tolerance_deg=3.0,
            burst_rate_per_min=0.0,
            stretch_reflex=0.0,
            fatigue_rate=0.0,
            gravity_load=3.0,
            carry_triceps=4.0,
            tempo=1.0,
        ),
    )
}


def _profile(profile: str | PatientProfile) -> PatientProfile:
    if isinstance(profile, PatientProfile):
        return profile
    try:
        return PROFILES[profile]
    except KeyError:
        raise ValueError(f"unknown profile {profile!r}; known: {sorted(PROFILES)}") from None


# --------------------------------------------------------------------------- episodes


@dataclass
class SimulatedEpisode(Episode):
    """A simulated :class:`~models.episode.Episode` plus its ground truth.

    ``truth`` (see the module doc) is not part of the data: writers and ingestion
    see only the episode's fields.
    """

    truth: dict[str, Any] = field(default_factory=dict)


def paper_grid() -> list[tuple[float, float]]:
    """The paper's grid: biceps and triceps thresholds 20..50 in steps of 5 (49 pairs)."""
    values = [float(v) for v in range(20, 51, 5)]
    return [(b, t) for b in values for t in values]


def _task_kind(task: str) -> str:
    t = task.strip().lower()
    return t if t in _KNOWN_TASKS else "generic"


def _seed_key(
    seed: int, task: str, th_b: float, th_t: float, repeat: int, paired: bool
) -> list[int]:
    if seed < 0 or repeat < 0:
        raise ValueError("seed and repeat must be non-negative integers")
    key = [int(seed), zlib.crc32(task.encode("utf-8")), int(repeat)]
    if not paired:
        key += [int(round(th_b * 1000)), int(round(th_t * 1000))]
    return key


def _min_jerk_plan(
    t: np.ndarray, knots: list[tuple[float, float, float, float]]
) -> tuple[np.ndarray, np.ndarray]:
    """Evaluate segments ``(start_s, duration_s, from_deg, to_deg)`` on ``t``."""
    starts = np.array([k[0] for k in knots])
    durs = np.array([k[1] for k in knots])
    a0 = np.array([k[2] for k in knots])
    a1 = np.array([k[3] for k in knots])
    k = np.clip(np.searchsorted(starts, t, side="right") - 1, 0, len(knots) - 1)
    tau = np.clip((t - starts[k]) / durs[k], 0.0, 1.0)
    s = tau**3 * (10.0 - 15.0 * tau + 6.0 * tau**2)
    ds = 30.0 * tau**2 * (1.0 - tau) ** 2 / durs[k]
    amp = a1[k] - a0[k]
    return a0[k] + amp * s, amp * ds


def _target(
    kind: str, t: np.ndarray, tempo: float, rng: np.random.Generator
) -> tuple[np.ndarray, np.ndarray]:
    """A planned trajectory (angle, velocity) with amplitude, tempo and phase jitter."""
    end = float(t[-1]) + 1.0
    pace = tempo * rng.uniform(0.85, 1.15)  # trial tempo
    amp = rng.uniform(0.9, 1.1)  # trial amplitude
    knots: list[tuple[float, float, float, float]] = []
    now = 0.0

    def hold(angle: float, dur: float) -> None:
        nonlocal now
        knots.append((now, max(dur, 0.05), angle, angle))
        now += max(dur, 0.05)

    def move(a_from: float, a_to: float, dur: float) -> None:
        nonlocal now
        knots.append((now, max(dur, 0.2), a_from, a_to))
        now += max(dur, 0.2)

    if kind == "vertical":
        low = rng.uniform(12.0, 22.0)
        cur = low
        hold(cur, rng.uniform(0.3, 3.0))  # phase jitter
        while now < end:
            high = min(low + amp * rng.uniform(88.0, 102.0), 125.0)
            move(cur, high, pace * rng.uniform(1.6, 2.0))
            hold(high, pace * rng.uniform(1.0, 1.6))
            low = rng.uniform(12.0, 22.0)
            move(high, low, pace * rng.uniform(1.6, 2.0))
            hold(low, pace * rng.uniform(1.2, 2.0))
            cur = low
    elif kind == "horizontal":
        near = rng.uniform(85.0, 100.0)
        cur = near
        hold(cur, rng.uniform(0.3, 3.0))
        while now < end:
            far = near - amp * rng.uniform(35.0, 50.0)
            move(cur, far, pace * rng.uniform(1.2, 1.6))
            hold(far, pace * rng.uniform(1.0, 1.6))  # put the can down / pick it up
            near = rng.uniform(85.0, 100.0)
            move(far, near, pace * rng.uniform(1.2, 1.6))
            hold(near, pace * rng.uniform(1.0, 1.8))
            cur = near
    else:  # generic reach
        cur = rng.uniform(40.0, 100.0)
        hold(cur, rng.uniform(0.3, 3.0))
        while now < end:
            nxt = cur
            while abs(nxt - cur) < 20.0:
                nxt = rng.uniform(25.0, 115.0)
            move(cur, nxt, pace * (0.7 + 0.015 * abs(nxt - cur)) * rng.uniform(0.9, 1.1))
            hold(nxt, pace * rng.uniform(1.0, 2.5))
            cur = nxt
    return _min_jerk_plan(t, knots)


def _bursts(
    n: int, t: np.ndarray, p: PatientProfile, rng: np.random.Generator
) -> tuple[np.ndarray, np.ndarray]:
    b = np.zeros(n)
    tr = np.zeros(n)
    duration = float(t[-1]) if n else 0.0
    count = rng.poisson(p.burst_rate_per_min * duration / 60.0) if p.burst_rate_per_min > 0 else 0
    for _ in range(int(count)):
        onset = rng.uniform(0.0, duration)
        length = rng.uniform(0.3, 0.9)
        height = p.burst_amplitude * rng.lognormal(0.0, 0.35)
        flexor = rng.random() < p.burst_flexor_fraction
        u = (t - onset) / length
        shape = np.where((u >= 0) & (u <= 1), np.sin(np.pi * np.clip(u, 0, 1)), 0.0)
        if flexor:
            b += height * shape
        else:
            tr += height * shape
    return b, tr


@dataclass
class _Spec:
    index: int
    task: str
    th_b: float
    th_t: float
    repeat: int
    key: list[int]


@dataclass(frozen=True)
class _Control:
    """A closed loop: the policy asked at every sample, held by the limits."""

    policy: Callable[[np.ndarray], np.ndarray]
    limits: HoldLimits

    def hold(self, rows: int) -> ThresholdHold:
        return ThresholdHold(self.limits, rows)


@dataclass
class _Inputs:
    """All random input of a batch, drawn per episode before the time loop: ``[episodes, n]``."""

    time: np.ndarray
    target: np.ndarray
    vtarget: np.ndarray
    burst_b: np.ndarray
    burst_t: np.ndarray
    white: np.ndarray  # [2, episodes, n]: the sensor noise's innovations
    lag: np.ndarray  # reaction lag in samples
    tone_scale: np.ndarray
    drift: np.ndarray | None = None  # [2, episodes, n]: slow correlated sensor noise, unit std


def _check_settings(duration_s: float, rate_hz: float, jitter_s: float, k_p: float) -> int:
    """The samples per episode; ``ValueError`` naming a setting that cannot be simulated."""
    if not duration_s > 0 or not rate_hz > 0:
        raise ValueError("duration_s and rate_hz must be positive")
    if jitter_s < 0:
        raise ValueError("jitter_s must be non-negative")
    if not k_p > 0:
        raise ValueError("k_p must be positive")
    n = int(round(duration_s * rate_hz))
    if n < 2:
        raise ValueError("an episode needs at least two samples")
    return n


def _random_inputs(
    specs: Sequence[_Spec], p: PatientProfile, n: int, rate_hz: float, jitter_s: float
) -> _Inputs:
    """Per episode from its own seed, in this order: clock, plan, bursts, noise, lag, tone."""
    bsz = len(specs)
    step = 1.0 / rate_hz
    ins = _Inputs(
        time=np.empty((bsz, n)),
        target=np.empty((bsz, n)),
        vtarget=np.empty((bsz, n)),
        burst_b=np.empty((bsz, n)),
        burst_t=np.empty((bsz, n)),
        white=np.empty((2, bsz, n)),
        lag=np.empty(bsz, dtype=np.int64),
        tone_scale=np.empty(bsz),
    )
    for j, sp in enumerate(specs):
        rng = np.random.Generator(np.random.PCG64(np.random.SeedSequence(sp.key)))
        dt = np.full(n - 1, step)
        if jitter_s > 0:
            dt = np.maximum(step + jitter_s * rng.standard_normal(n - 1), 0.25 * step)
        ins.time[j, 0] = 0.0
        np.cumsum(dt, out=ins.time[j, 1:])
        ins.target[j], ins.vtarget[j] = _target(_task_kind(sp.task), ins.time[j], p.tempo, rng)
        ins.burst_b[j], ins.burst_t[j] = _bursts(n, ins.time[j], p, rng)
        ins.white[:, j, :] = rng.standard_normal((2, n))
        ins.lag[j] = int(round(p.reaction_lag_s * rng.uniform(0.85, 1.15) * rate_hz))
        ins.tone_scale[j] = rng.uniform(0.85, 1.15)
        if p.sensor_drift > 0:  # drawn last: the other draws stay those of a clean sensor
            if ins.drift is None:
                ins.drift = np.zeros((2, bsz, n))
            ins.drift[:, j, :] = _drift_noise(rng.standard_normal((2, n)), step, p.sensor_drift_s)
    return ins


def _drift_noise(white: np.ndarray, step: float, corr_s: float) -> np.ndarray:
    """Unit-variance AR(1) noise with correlation time ``corr_s`` from ``white`` ``[2, n]``."""
    rho = float(np.exp(-step / corr_s))
    innov = np.sqrt(1.0 - rho**2)
    out = np.empty_like(white)
    out[:, 0] = white[:, 0]
    for i in range(1, white.shape[1]):
        out[:, i] = rho * out[:, i - 1] + innov * white[:, i]
    return out


@dataclass(frozen=True)
class _Body:
    """The profile's constants for a batch (per episode where they differ)."""

    p: PatientProfile
    grav: np.ndarray
    carry: np.ndarray
    tone_b: np.ndarray
    tone_t: np.ndarray
    rho: float  # sensor noise correlation per sample
    innov: float
    to_effort: float  # the user's model: effort per deg/s
    push_cap: float

    @classmethod
    def of(
        cls, p: PatientProfile, specs: Sequence[_Spec], ins: _Inputs, step: float, k_p: float
    ) -> _Body:
        kinds = np.array([_task_kind(sp.task) for sp in specs])
        rho = p.noise_corr ** (step / 0.05)
        return cls(
            p=p,
            grav=np.where(kinds == "vertical", p.gravity_load, 0.0),
            carry=np.where(kinds == "horizontal", p.carry_triceps, 0.0),
            tone_b=p.tone_biceps * ins.tone_scale,
            tone_t=p.tone_triceps * ins.tone_scale,
            rho=rho,
            innov=np.sqrt(1.0 - rho**2),
            to_effort=1.0 / (k_p * DEG_PER_S_PER_SPEED),
            push_cap=max(p.max_effort_biceps, p.max_effort_triceps),
        )


@dataclass
class _State:
    """What carries over from one sample to the next (per episode)."""

    push: np.ndarray
    fat_b: np.ndarray
    fat_t: np.ndarray
    n_b: np.ndarray
    n_t: np.ndarray
    prev_dt: np.ndarray
    th_b: np.ndarray  # the thresholds the user knows (and, without a controller, the device uses)
    th_t: np.ndarray


@dataclass
class _Trace:
    """The time loop's output per episode and sample: ``[episodes, n]``."""

    angle: np.ndarray
    e_b: np.ndarray
    e_t: np.ndarray
    drive: np.ndarray
    vol_b: np.ndarray
    vol_t: np.ndarray
    hold_mask: np.ndarray
    held: np.ndarray | None = None  # closed loop: [episodes, n, 2]
    raw: np.ndarray | None = None
    changes: np.ndarray | None = None


def _intent(
    i: int, angle: np.ndarray, ins: _Inputs, body: _Body, moving: np.ndarray, s: _State
) -> tuple[np.ndarray, np.ndarray]:
    """The user's drive at sample ``i`` from the lagged perception of the error, and whether
    the user relaxes (holding, inside the tolerance); updates the leaky push."""
    p = body.p
    rows = np.arange(angle.shape[0])
    seen = np.maximum(i - ins.lag, 0)
    err = ins.target[rows, seen] - angle[rows, seen]
    e_dz = np.sign(err) * np.maximum(np.abs(err) - p.hold_tolerance_deg, 0.0)
    relaxed = ~moving[:, i] & (e_dz == 0.0)
    push = s.push * np.exp(-s.prev_dt / p.push_leak_s) + p.push_gain * e_dz * s.prev_dt
    push = np.where((push * e_dz < 0.0) | relaxed, 0.0, push)
    s.push = np.clip(push, -body.push_cap, body.push_cap)
    d0 = (ins.vtarget[:, i] + e_dz / p.correction_time_s) * body.to_effort + s.push
    th_dir = np.where(d0 >= 0.0, s.th_b, s.th_t)
    floor = p.threshold_awareness * th_dir * np.minimum(np.abs(d0) * 0.5, 1.0)
    drive = np.sign(d0) * np.maximum(np.abs(d0), floor)
    return np.where(relaxed, 0.0, drive), relaxed


def _muscles(
    i: int, drive: np.ndarray, angle: np.ndarray, ins: _Inputs, body: _Body, s: _State
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Voluntary activity (weakness, fatigue) and each muscle's total activity (tone, gravity,
    reflex, bursts, co-contraction): ``(a_b, a_t, u_b, u_t)``."""
    p, cc = body.p, body.p.co_contraction
    a_b = np.minimum(np.maximum(drive, 0.0), p.max_effort_biceps * (1.0 - s.fat_b))
    a_t = np.minimum(np.maximum(-drive, 0.0), p.max_effort_triceps * (1.0 - s.fat_t))
    if i > 0:
        ext_speed = np.maximum(angle[:, i - 1] - angle[:, i], 0.0) / s.prev_dt
    else:
        ext_speed = np.zeros(angle.shape[0])
    u_b = (
        body.tone_b
        + _rising_tone(i, ins, p)
        + body.grav * np.sin(np.deg2rad(angle[:, i]))
        + ins.burst_b[:, i]
        + p.stretch_reflex * ext_speed
        + a_b
        + cc * a_t
    )
    u_t = body.tone_t + body.carry + ins.burst_t[:, i] + a_t + cc * a_b
    return a_b, a_t, u_b, u_t


def _rising_tone(i: int, ins: _Inputs, p: PatientProfile) -> np.ndarray | float:
    """Biceps tone added by spasticity that rises within a session (``tone_rise_per_min``)."""
    if p.tone_rise_per_min == 0.0:
        return 0.0
    return p.tone_rise_per_min * (ins.time[:, i] - ins.time[:, 0]) / 60.0


def _sensor(
    i: int, u_b: np.ndarray, u_t: np.ndarray, ins: _Inputs, body: _Body, s: _State
) -> tuple[np.ndarray, np.ndarray]:
    """The logged efforts: correlated noise, gain, rounding, saturation."""
    p = body.p
    if i > 0:
        s.n_b = body.rho * s.n_b + body.innov * ins.white[0, :, i]
        s.n_t = body.rho * s.n_t + body.innov * ins.white[1, :, i]
    drift_b = drift_t = 0.0
    if ins.drift is not None:
        drift_b = p.sensor_drift * ins.drift[0, :, i]
        drift_t = p.sensor_drift * ins.drift[1, :, i]
    e_b = (
        np.clip(
            np.rint(p.biceps_gain * (u_b + (p.noise_abs + p.noise_rel * u_b) * s.n_b + drift_b)),
            0.0,
            EFFORT_MAX,
        )
        + 0.0
    )  # no -0.0
    e_t = (
        np.clip(
            np.rint(p.triceps_gain * (u_t + (p.noise_abs + p.noise_rel * u_t) * s.n_t + drift_t)),
            0.0,
            EFFORT_MAX,
        )
        + 0.0
    )  # no -0.0
    return e_b, e_t


def _fatigue(dt: np.ndarray, a_b: np.ndarray, a_t: np.ndarray, body: _Body, s: _State) -> None:
    p, cc = body.p, body.p.co_contraction
    if p.fatigue_rate > 0:
        s.fat_b = np.clip(
            s.fat_b
            + dt * (p.fatigue_rate * (a_b + cc * a_t) / 100.0 - s.fat_b / p.fatigue_recovery_s),
            0.0,
            p.fatigue_max,
        )
        s.fat_t = np.clip(
            s.fat_t
            + dt * (p.fatigue_rate * (a_t + cc * a_b) / 100.0 - s.fat_t / p.fatigue_recovery_s),
            0.0,
            p.fatigue_max,
        )


def _controller(
    i: int, control: _Control, hold: ThresholdHold, state: np.ndarray, relaxed: np.ndarray,
    time_i: np.ndarray, tr: _Trace, s: _State,
) -> None:  # fmt: skip
    """Closed loop: this sample's state sets the thresholds the device uses from it on."""
    bsz = state.shape[0]
    if i == 0 and not relaxed.all():  # the plans start holding: no drive, no awareness
        raise AssertionError("closed loop: an episode does not start at rest")
    raw = np.asarray(control.policy(state), dtype=np.float64)
    if raw.shape != (bsz, 2):
        raise ValueError(
            f"the controller must answer [{bsz}, 2] thresholds for [{bsz}, 3] states, "
            f"got {raw.shape}"
        )
    held = hold(time_i, raw)
    assert tr.raw is not None and tr.held is not None
    tr.raw[:, i] = raw
    tr.held[:, i] = held
    s.th_b, s.th_t = held[:, 0], held[:, 1]  # known to the user from the next sample


def _run(
    specs: Sequence[_Spec], ins: _Inputs, body: _Body, step: float, k_p: float,
    control: _Control | None,
) -> _Trace:  # fmt: skip
    """The time loop: perception and intent, muscles, sensor, fatigue, controller, device."""
    bsz, n = ins.time.shape
    tr = _Trace(
        angle=np.empty((bsz, n)),
        e_b=np.empty((bsz, n)),
        e_t=np.empty((bsz, n)),
        drive=np.empty((bsz, n)),
        vol_b=np.empty((bsz, n)),
        vol_t=np.empty((bsz, n)),
        hold_mask=np.zeros((bsz, n), dtype=bool),
    )
    hold = None
    if control is not None:
        hold = control.hold(bsz)
        tr.held = np.empty((bsz, n, 2))
        tr.raw = np.empty((bsz, n, 2))
    s = _State(
        push=np.zeros(bsz),
        fat_b=np.zeros(bsz),
        fat_t=np.zeros(bsz),
        n_b=ins.white[0, :, 0].copy(),
        n_t=ins.white[1, :, 0].copy(),
        prev_dt=np.full(bsz, step),
        th_b=np.array([sp.th_b for sp in specs], dtype=np.float64),
        th_t=np.array([sp.th_t for sp in specs], dtype=np.float64),
    )
    angle = tr.angle
    angle[:, 0] = np.clip(ins.target[:, 0], ANGLE_MIN_DEG, ANGLE_MAX_DEG)
    moving = np.abs(ins.vtarget) > 1e-6
    dt_all = np.diff(ins.time, axis=1)
    for i in range(n):
        dt = dt_all[:, i] if i < n - 1 else s.prev_dt
        drive, relaxed = _intent(i, angle, ins, body, moving, s)
        a_b, a_t, u_b, u_t = _muscles(i, drive, angle, ins, body, s)
        e_b, e_t = _sensor(i, u_b, u_t, ins, body, s)
        tr.e_b[:, i] = e_b
        tr.e_t[:, i] = e_t
        tr.drive[:, i] = drive
        tr.vol_b[:, i] = a_b
        tr.vol_t[:, i] = a_t
        tr.hold_mask[:, i] = relaxed
        _fatigue(dt, a_b, a_t, body, s)
        if control is not None:
            assert hold is not None
            state = np.stack([angle[:, i], e_b, e_t], axis=1)
            _controller(i, control, hold, state, relaxed, ins.time[:, i], tr, s)
        if i < n - 1:  # the device
            angle[:, i + 1] = device_step(angle[:, i], e_b, e_t, s.th_b, s.th_t, dt, k_p)
        s.prev_dt = dt
    if hold is not None:
        tr.changes = hold.changes
    return tr


def _truths(
    specs: Sequence[_Spec], ins: _Inputs, tr: _Trace, p: PatientProfile, k_p: float
) -> list[dict[str, Any]]:
    """Each episode's ground truth (what the log does not show): the plan, the drive, the
    tracking error, unintended motion and the voluntary effort."""
    time, angle, target = ins.time, tr.angle, ins.target
    bsz, n = time.shape
    moved = np.abs(np.diff(angle, axis=1))
    unintended = (moved * tr.hold_mask[:, :-1]).sum(axis=1)
    rmse = np.sqrt(np.mean((angle - target) ** 2, axis=1))
    mae = np.mean(np.abs(angle - target), axis=1)
    vol_b = tr.vol_b.mean(axis=1)
    moving_step = np.zeros((bsz, n), dtype=bool)
    moving_step[:, :-1] = moved > 0  # the efforts of sample i moved the arm to i + 1
    vol_all = tr.vol_b + tr.vol_t
    vol_still = np.where(moving_step, 0.0, vol_all).mean(axis=1)
    vol_moving = np.where(moving_step, vol_all, 0.0).sum(axis=1) / np.maximum(
        moving_step.sum(axis=1), 1
    )
    vol_t = tr.vol_t.mean(axis=1)
    effort_sum = (tr.e_b + tr.e_t).mean(axis=1)
    duration_min = (time[:, -1] - time[:, 0]) / 60.0
    out = []
    for j, sp in enumerate(specs):
        truth = {
            "target_angle_deg": target[j].copy(),
            "hold_mask": tr.hold_mask[j].copy(),
            "unintended_motion_deg": float(unintended[j]),
            "tracking_rmse_deg": float(rmse[j]),
            "intended_drive": tr.drive[j].copy(),
            "profile": p.name,
            "k_p": float(k_p),
            "repeat": sp.repeat,
            "seed_key": list(sp.key),
            "voluntary_effort_mean": float(vol_b[j] + vol_t[j]),
            "voluntary_biceps_mean": float(vol_b[j]),
            "voluntary_triceps_mean": float(vol_t[j]),
            "voluntary_effort_moving_mean": float(vol_moving[j]),
            "voluntary_effort_still_mean": float(vol_still[j]),
            "onset_delay_s": _onset_delay(time[j], angle[j], tr.drive[j]),
            "tracking_mae_deg": float(mae[j]),
            "effort_sum_mean": float(effort_sum[j]),
            "duration_min": float(duration_min[j]),
            "unintended_motion_deg_per_min": float(unintended[j] / duration_min[j]),
        }
        if tr.held is not None and tr.raw is not None and tr.changes is not None:
            truth.update(
                thresholds_held=tr.held[j].copy(),
                thresholds_raw=tr.raw[j].copy(),
                threshold_changes=int(tr.changes[j]),
            )
        out.append(truth)
    return out


#: Annotation noise (``lab_annotations``): labels within ``LABEL_EDGE_S`` of a change of the
#: clean label take the other side's label with probability ``LABEL_FLIP_P`` (a pressure
#: sensor's hysteresis); dropouts (no label, NaN) occur ``DROPOUT_PER_MIN`` times a minute
#: for ``DROPOUT_S`` seconds each (lost contact).
LABEL_EDGE_S = 0.1
LABEL_FLIP_P = 0.3
DROPOUT_PER_MIN = 2.0
DROPOUT_S = (0.1, 0.4)
#: Pressure channels ``daq_0`` (flexion side) and ``daq_1`` (extension side): an offset,
#: plus the speed the user wants minus the device's (deg/s) over ``DAQ_DEG_S_PER_UNIT``,
#: plus sensor noise of std ``DAQ_NOISE``.
DAQ_OFFSET = (-2.8, -3.0)
DAQ_DEG_S_PER_UNIT = 30.0
DAQ_NOISE = 0.05


def _clean_labels(
    time: np.ndarray, angle: np.ndarray, drive: np.ndarray, k_p: float
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Per sample, from the truth: intention (0 none, 1 biceps/flex, 2 triceps/extend: the
    sign of the user's drive), fighting (the device moves the arm from ``i`` to ``i + 1``
    while the user wants no motion or the other direction), and the interaction force
    (speed wanted minus device speed, deg/s)."""
    intention = np.where(drive > 0, 1.0, np.where(drive < 0, 2.0, 0.0))
    step = np.zeros_like(angle)
    step[:, :-1] = np.diff(angle, axis=1)
    dt = np.empty_like(time)
    dt[:, :-1] = np.diff(time, axis=1)
    dt[:, -1] = dt[:, -2] if time.shape[1] > 1 else 1.0
    device_dir = np.sign(step)
    wanted_dir = np.where(intention == 1.0, 1.0, np.where(intention == 2.0, -1.0, 0.0))
    fighting = (device_dir != 0) & (device_dir != wanted_dir)
    wanted = np.clip(drive * k_p * DEG_PER_S_PER_SPEED, -MAX_SPEED * DEG_PER_S_PER_SPEED,
                     MAX_SPEED * DEG_PER_S_PER_SPEED)  # fmt: skip
    force = wanted - step / dt
    return intention, fighting.astype(np.float64), force


def _label_noise(
    labels: np.ndarray, time: np.ndarray, rng: np.random.Generator, dropouts: np.ndarray
) -> np.ndarray:
    """One episode's labels with flips near changes and the dropouts (NaN) applied."""
    out = labels.copy()
    n = labels.size
    if n > 1:
        dt = float(np.median(np.diff(time)))
        k = max(int(round(LABEL_EDGE_S / max(dt, 1e-9))), 1)
        change = np.flatnonzero(labels[1:] != labels[:-1])  # between i and i + 1
        for c in change.tolist():
            before, after = labels[c], labels[c + 1]
            lo, hi = max(c - k + 1, 0), min(c + k + 1, n)
            flip = rng.random(hi - lo) < LABEL_FLIP_P
            idx = np.arange(lo, hi)
            out[idx[flip & (idx <= c)]] = after  # the new label early
            out[idx[flip & (idx > c)]] = before  # the old label late
    out[dropouts] = np.nan
    return out


def lab_annotations(episode: SimulatedEpisode, seed: int = 0) -> dict[str, np.ndarray]:
    """The channels an annotated lab log carries, for one simulated episode (``channels``).

    ``intention`` and ``fighting`` from the truth (``_clean_labels``, kept clean in
    ``truth["intention"]`` / ``truth["fighting"]``) with sensor-like noise: label flips near
    transitions and short dropouts (NaN: no label); ``daq_0`` / ``daq_1`` the pressure
    between arm and brace on the flexion and extension side.  The noise has its own
    generator (``seed`` and the episode's seed key), so the data arrays never change.
    """
    t = episode.truth
    time = episode.time_s
    rng = np.random.Generator(
        np.random.PCG64(np.random.SeedSequence([0xA11, int(seed), *t["seed_key"]]))
    )
    n = time.size
    drop = np.zeros(n, dtype=bool)
    duration = float(time[-1] - time[0]) if n else 0.0
    for _ in range(int(rng.poisson(DROPOUT_PER_MIN * duration / 60.0))):
        start = rng.uniform(time[0], time[-1])
        drop |= (time >= start) & (time < start + rng.uniform(*DROPOUT_S))
    force = t["interaction_force_deg_s"] / DAQ_DEG_S_PER_UNIT
    noise = DAQ_NOISE * rng.standard_normal((2, n))
    return {
        "daq_0": DAQ_OFFSET[0] + np.maximum(force, 0.0) + noise[0],
        "daq_1": DAQ_OFFSET[1] + np.maximum(-force, 0.0) + noise[1],
        "intention": _label_noise(t["intention"], time, rng, drop),
        "fighting": _label_noise(t["fighting"], time, rng, drop),
    }


def _simulate(
    specs: Sequence[_Spec],
    p: PatientProfile,
    *,
    duration_s: float,
    rate_hz: float,
    jitter_s: float,
    k_p: float,
    control: _Control | None = None,
    annotate: bool = False,
) -> list[SimulatedEpisode]:
    """Simulate a batch of episodes together: the random input first, then the time loop,
    then each episode with its truth (and, with ``annotate``, its lab annotations)."""
    n = _check_settings(duration_s, rate_hz, jitter_s, k_p)
    if not specs:
        return []
    step = 1.0 / rate_hz
    ins = _random_inputs(specs, p, n, rate_hz, jitter_s)
    tr = _run(specs, ins, _Body.of(p, specs, ins, step, k_p), step, k_p, control)
    truths = _truths(specs, ins, tr, p, k_p)
    intention, fighting, force = _clean_labels(ins.time, tr.angle, tr.drive, k_p)
    for j, truth in enumerate(truths):
        truth.update(
            intention=intention[j],
            fighting=fighting[j],
            interaction_force_deg_s=force[j],
            fighting_share=float(fighting[j].mean()),
        )
    out = []
    for j, sp in enumerate(specs):
        first = (sp.th_b, sp.th_t) if tr.held is None else tuple(tr.held[j, 0])
        out.append(
            SimulatedEpisode(
                index=sp.index,
                task=sp.task,
                biceps_threshold=float(first[0]),
                triceps_threshold=float(first[1]),
                time_s=ins.time[j].copy(),
                angle_deg=tr.angle[j].copy(),
                biceps_effort=tr.e_b[j].copy(),
                triceps_effort=tr.e_t[j].copy(),
                biceps_gain=float(p.biceps_gain),
                triceps_gain=float(p.triceps_gain),
                truth=truths[j],
            )
        )
        if annotate:
            out[-1].channels = lab_annotations(out[-1])
    return out


def _onset_delay(t: np.ndarray, angle: np.ndarray, drive: np.ndarray) -> float:
    """Median time from the user's drive starting (after none) to the arm first moving that way.

    Attempts the arm never follows before the drive stops are left out; NaN without any.
    """
    step = np.sign(np.diff(angle))
    on = np.flatnonzero((drive[1:] != 0.0) & (drive[:-1] == 0.0)) + 1
    delays = []
    for i in on:
        zero = np.flatnonzero(drive[i:] == 0.0)
        end = min(i + (int(zero[0]) if zero.size else drive.size - i), step.size)
        moved = np.flatnonzero(step[i:end] == np.sign(drive[i]))
        if moved.size:
            delays.append(float(t[i + moved[0]] - t[i]))
    return float(np.median(delays)) if delays else float("nan")


def _check_pair(b: float, t: float) -> None:
    """A pair the device can be set to: both thresholds in 0..100."""
    if not (0.0 <= b <= 100.0 and 0.0 <= t <= 100.0):
        raise ValueError(f"thresholds ({b}, {t}) outside 0..100")


def simulate_episodes(
    tasks: str | Iterable[str],
    pairs: Iterable[tuple[float, float]],
    *,
    profile: str | PatientProfile = "typical",
    episodes_per_pair: int = 10,
    duration_s: float = 40.0,
    rate_hz: float = 20.0,
    seed: int = 0,
    jitter_s: float = 0.0,
    k_p: float = DEFAULT_K_P,
    paired: bool = False,
    annotate: bool = False,
) -> list[SimulatedEpisode]:
    """Simulate every task x pair x repeat, in that order; ``index`` counts from 0.

    ``annotate``: give every episode the channels of an annotated lab log
    (``lab_annotations``: ``daq_0``, ``daq_1``, ``intention``, ``fighting``); the data
    arrays are the same either way.

    ``jitter_s`` is the standard deviation (s) of the sample-interval jitter (0: a
    regular clock at ``1 / rate_hz``; about 0.003 looks like real logs); time always
    increases strictly.  Episode ``k`` of (task, pair) equals
    ``simulate_episode(task, b, t, seed=seed, repeat=k, ...)`` apart from ``index``.
    """
    task_list = [tasks] if isinstance(tasks, str) else list(tasks)
    pair_list = [(float(b), float(t)) for b, t in pairs]
    if episodes_per_pair < 0:
        raise ValueError("episodes_per_pair must be non-negative")
    for b, t in pair_list:
        _check_pair(b, t)
    p = _profile(profile)
    specs: list[_Spec] = []
    for task in task_list:
        for b, t in pair_list:
            for k in range(episodes_per_pair):
                specs.append(
                    _Spec(len(specs), task, b, t, k, _seed_key(seed, task, b, t, k, paired))
                )
    return _simulate(
        specs, p, duration_s=duration_s, rate_hz=rate_hz, jitter_s=jitter_s, k_p=k_p,
        annotate=annotate,
    )  # fmt: skip


def simulate_episode(
    task: str,
    biceps_threshold: float,
    triceps_threshold: float,
    *,
    profile: str | PatientProfile = "typical",
    duration_s: float = 40.0,
    rate_hz: float = 20.0,
    seed: int = 0,
    repeat: int = 0,
    jitter_s: float = 0.0,
    k_p: float = DEFAULT_K_P,
    paired: bool = False,
    annotate: bool = False,
) -> SimulatedEpisode:
    """One episode (``index`` 0); see ``simulate_episodes``."""
    b, t = float(biceps_threshold), float(triceps_threshold)
    _check_pair(b, t)
    spec = _Spec(0, task, b, t, int(repeat), _seed_key(seed, task, b, t, int(repeat), paired))
    return _simulate(
        [spec],
        _profile(profile),
        duration_s=duration_s,
        rate_hz=rate_hz,
        jitter_s=jitter_s,
        k_p=k_p,
        annotate=annotate,
    )[0]


def simulate_closed_loop(
    task: str,
    policy: Callable[[np.ndarray], np.ndarray],
    *,
    profile: str | PatientProfile = "typical",
    episodes: int = 10,
    duration_s: float = 40.0,
    rate_hz: float = 20.0,
    seed: int = 0,
    jitter_s: float = 0.0,
    k_p: float = DEFAULT_K_P,
    min_dwell_s: float = DEFAULT_MIN_DWELL_S,
    max_step: float | None = DEFAULT_MAX_STEP,
    trained_range: Mapping[str, Sequence[float]] | None = None,
) -> list[SimulatedEpisode]:
    """Episodes whose thresholds a policy sets as they run, held by dwell and step limits.

    At every sample ``i`` the device reads the efforts, then asks
    ``policy(states [episodes, 3]) -> [episodes, 2]`` (states: angle at ``i``,
    ``E_b``, ``E_t`` of sample ``i``; answers: biceps, triceps thresholds; a
    ``models.train.TrainedModel.policy`` fits), holds the answers with
    ``models.policy.ThresholdHold`` (``min_dwell_s``, ``max_step`` (None: no step
    limit), clipped into ``trained_range``, None = 0..100) and uses the held pair
    to move the arm from ``i`` to ``i + 1``.  The user's threshold awareness at
    sample ``i`` uses the pair held at ``i - 1`` (the setting the user has felt;
    at sample 0 every plan holds still and the user produces no drive).

    The user realisations are those of ``simulate_episodes(..., paired=True)``
    with the same ``seed``: episode ``k`` meets the user of repeat ``k`` of every
    fixed pair, so a policy that always answers one pair reproduces that pair's
    paired episodes bit for bit.  ``biceps_threshold`` / ``triceps_threshold``
    are the pair set at the start; ``truth`` adds ``thresholds_held`` and
    ``thresholds_raw`` (``[n, 2]`` per sample) and ``threshold_changes`` (the
    first setting included).  ``true_score`` works on the truth as for fixed pairs.
    """
    if isinstance(episodes, bool) or not isinstance(episodes, (int, np.integer)) or episodes < 0:
        raise ValueError(f"episodes must be a non-negative integer, got {episodes!r}")
    if not callable(policy):
        raise ValueError("policy must be callable: states [m, 3] -> thresholds [m, 2]")
    limits = HoldLimits.make(
        min_dwell_s=min_dwell_s,
        max_step=max_step,
        trained_range=trained_range,
        dt_s=1.0 / rate_hz if rate_hz > 0 else None,
    )
    specs = [
        _Spec(k, task, 0.0, 0.0, k, _seed_key(seed, task, 0.0, 0.0, k, True))
        for k in range(int(episodes))
    ]
    return _simulate(
        specs,
        _profile(profile),
        duration_s=duration_s,
        rate_hz=rate_hz,
        jitter_s=jitter_s,
        k_p=k_p,
        control=_Control(policy, limits),
    )


# --------------------------------------------------------------------------- truth score


#: The parts of ``true_score`` (what ``true_score(..., without=...)`` may leave out).
TRUTH_PARTS = ("tracking", "effort", "unintended")


def true_score(truth: Mapping[str, Any] | SimulatedEpisode, without: Iterable[str] = ()) -> float:
    """The fixed ground-truth score of one episode (``docs/design/outcomes.md``), higher is better.

    ``true_score = 1 - e_track / 20 - e_effort / 100 - u / 86`` with ``e_track`` the mean
    absolute tracking error (deg, ``tracking_mae_deg``), ``e_effort`` the mean over
    samples of the logged biceps + triceps effort (``effort_sum_mean``) and ``u`` the
    unintended motion in deg/min (``unintended_motion_deg_per_min``).  Fixed before any
    tuning; never change it to suit a method.  Takes an episode's ``truth`` dict (or the
    episode itself).

    ``without``: parts of ``TRUTH_PARTS`` left out (their terms count 0): the score an
    objective that measured the other parts exactly, and these not at all, would give
    (``bench/objective_floor.py``).  Regret is always scored with the whole score.
    """
    t = truth.truth if isinstance(truth, SimulatedEpisode) else truth
    left_out = set(without)
    unknown = left_out - set(TRUTH_PARTS)
    if unknown:
        raise ValueError(f"unknown part(s) {sorted(unknown)} of the true score: use {TRUTH_PARTS}")
    terms = {
        "tracking": float(t["tracking_mae_deg"]) / 20.0,
        "effort": float(t["effort_sum_mean"]) / 100.0,
        "unintended": float(t["unintended_motion_deg_per_min"]) / 86.0,
    }
    score = 1.0
    for part in TRUTH_PARTS:  # in this order, as the formula reads (the same float to the bit)
        if part not in left_out:
            score -= terms[part]
    return float(score)


# --------------------------------------------------------------------------- populations

#: Ranges ``sample_population`` draws each profile parameter from (uniform; ``log`` =
#: log-uniform).  Wide on purpose: from near-healthy to severe weakness, tone,
#: spasticity, co-contraction, noise, fatigue and slow reactions.  The device gains
#: are drawn as a clinician sets them: the ``*_logged_max`` entries are the logged
#: effort a muscle's full voluntary activity reaches (``gain * max_effort``), so a
#: gain scales tone and noise along with it (gains end up about 0.4..4).
POPULATION_RANGES: dict[str, tuple[float, float, str]] = {
    "max_effort_biceps": (35.0, 100.0, "uniform"),
    "max_effort_triceps": (25.0, 100.0, "uniform"),
    "tone_biceps": (1.0, 14.0, "uniform"),
    "tone_triceps": (1.0, 10.0, "uniform"),
    "co_contraction": (0.02, 0.4, "uniform"),
    "noise_abs": (1.0, 5.0, "uniform"),
    "noise_rel": (0.02, 0.15, "uniform"),
    "noise_corr": (0.3, 0.85, "uniform"),
    "reaction_lag_s": (0.12, 0.45, "uniform"),
    "correction_time_s": (0.3, 0.8, "uniform"),
    "push_gain": (0.8, 2.5, "uniform"),
    "threshold_awareness": (0.2, 0.9, "uniform"),
    "hold_tolerance_deg": (2.5, 6.0, "uniform"),
    "burst_rate_per_min": (0.0, 6.0, "uniform"),
    "burst_amplitude": (8.0, 26.0, "uniform"),
    "burst_flexor_fraction": (0.5, 0.95, "uniform"),
    "stretch_reflex": (0.0, 0.3, "uniform"),
    "fatigue_rate": (0.0, 0.05, "uniform"),
    "fatigue_recovery_s": (40.0, 150.0, "uniform"),
    "fatigue_max": (0.3, 0.7, "uniform"),
    "gravity_load": (2.0, 9.0, "uniform"),
    "carry_triceps": (4.0, 16.0, "uniform"),
    "tempo": (0.9, 1.6, "uniform"),
    "biceps_logged_max": (40.0, 100.0, "uniform"),
    "triceps_logged_max": (40.0, 100.0, "uniform"),
}


#: Share of sampled users whose effort sensor picks up slow correlated noise, and the
#: range of its std (unity-gain units; ``PatientProfile.sensor_drift``).  Drawn after
#: ``POPULATION_RANGES``, so every other parameter of a profile is as without it.
SENSOR_DRIFT_SHARE = 0.25
SENSOR_DRIFT_RANGE = (5.0, 12.0)


def sample_population(n: int, seed: int) -> list[PatientProfile]:
    """``n`` simulated users drawn from ``POPULATION_RANGES``; deterministic in ``seed``.

    Profile ``i`` depends only on ``(seed, i)``, so the first ``k`` profiles of a larger
    population are the profiles of ``sample_population(k, seed)``.  Names are
    ``"pop{seed}-{i}"``.  Use different seeds for training, held-out and reporting
    populations.
    """
    if isinstance(n, bool) or not isinstance(n, (int, np.integer)) or n < 0:
        raise ValueError(f"n must be a non-negative integer, got {n!r}")
    if isinstance(seed, bool) or not isinstance(seed, (int, np.integer)) or seed < 0:
        raise ValueError(f"seed must be a non-negative integer, got {seed!r}")
    out = []
    for i in range(int(n)):
        rng = np.random.Generator(np.random.PCG64(np.random.SeedSequence([int(seed), 0x5A3D, i])))
        values: dict[str, float] = {}
        for name, (lo, hi, kind) in POPULATION_RANGES.items():
            if kind == "log":
                values[name] = float(np.exp(rng.uniform(np.log(lo), np.log(hi))))
            else:
                values[name] = float(rng.uniform(lo, hi))
        drifting = rng.uniform() < SENSOR_DRIFT_SHARE
        drift = float(rng.uniform(*SENSOR_DRIFT_RANGE))
        values["sensor_drift"] = drift if drifting else 0.0
        for m in ("biceps", "triceps"):
            gain = values.pop(f"{m}_logged_max") / values[f"max_effort_{m}"]
            values[f"{m}_gain"] = float(np.clip(gain, 0.2, 20.0))
        desc = (
            f"Sampled user {i} of population seed {seed}: max effort biceps "
            f"{values['max_effort_biceps']:.0f} / triceps {values['max_effort_triceps']:.0f}, "
            f"tone {values['tone_biceps']:.0f} / {values['tone_triceps']:.0f}, "
            f"co-contraction {values['co_contraction']:.2f}, bursts "
            f"{values['burst_rate_per_min']:.1f}/min, reflex {values['stretch_reflex']:.2f}, "
            f"fatigue {values['fatigue_rate']:.3f}, lag {values['reaction_lag_s']:.2f} s, "
            f"gains {values['biceps_gain']:.2f} / {values['triceps_gain']:.2f}"
            + (f", drifting sensor {drift:.1f}." if drifting else ".")
        )
        out.append(PatientProfile(name=f"pop{seed}-{i}", description=desc, **values))
    return out
