"""``exotune outcomes-check DIR``: do the outcome measures track a folder's annotations?

For a folder of annotated logs (real or simulated, any supported format), every
episode that carries the ``fighting`` or ``intention`` annotation
(``docs/design/session-data.md``, "Annotated lab logs") gives:

* its **fighting share**: the share of its samples annotated ``fighting`` (an empty
  cell counts as not fighting, as in ``fighting_share``);
* its **intention agreement**: over its samples with an ``intention`` label, the share
  whose motion agrees with it: the arm flexes (angular speed above the movement onset
  speed, ``models.outcomes.ONSET_SPEED_DEG_S``) where the label is biceps, extends
  where it is triceps, and stays still where it is none;

and each outcome measure's value (``backend.outcomes.store.compute``, the upload's
own code: the pressure channels and the annotation are used when present).  The
answer is, per measure, Spearman's rho across the episodes with each of the two,
its 95% interval (Fisher's z, ``models.stats.spearman_interval``) and the number of
episodes.  No database: the files are parsed (``backend.ingest``) and forgotten.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from backend.errors import Invalid, NoData, NotFound
from backend.ingest import IngestError, UploadMeta, ingest
from models.episode import Episode
from models.episode_outcomes import FIGHTING, compute
from models.outcomes import METRICS, ONSET_SPEED_DEG_S
from models.stats import spearman, spearman_interval

INTENTION = "intention"
#: Measures left out: the annotation itself (its rank against its own share is 1).
_SKIPPED = frozenset({"fighting_share"})
#: The task label the check parses files with (a log without a task column needs one;
#: the check does not depend on it).
CHECK_TASK = "outcomes-check"


def intention_agreement(episode: Episode) -> float | None:
    """Share of the labelled samples whose motion agrees with the ``intention`` label
    (module doc); None without labelled samples."""
    label = episode.channels.get(INTENTION)
    if label is None or episode.samples < 2:
        return None
    t, a = episode.time_s, episode.angle_deg
    speed = np.gradient(a, t)
    moved = np.where(speed > ONSET_SPEED_DEG_S, 1.0, np.where(speed < -ONSET_SPEED_DEG_S, 2.0, 0.0))
    ok = np.isfinite(label)
    if not ok.any():
        return None
    return float(np.mean(moved[ok] == label[ok]))


def fighting_share(episode: Episode) -> float | None:
    """Share of the episode's samples annotated fighting (None without the annotation)."""
    f = episode.channels.get(FIGHTING)
    if f is None or episode.samples == 0:
        return None
    return float(np.count_nonzero(np.nan_to_num(f) > 0.5) / episode.samples)


def _files(folder: Path) -> list[Path]:
    if not folder.exists():
        raise NotFound(f"no folder {str(folder)!r}", column="dir")
    if not folder.is_dir():
        raise Invalid(f"{str(folder)!r} is not a folder", column="dir")
    return sorted(p for p in folder.iterdir() if p.is_file() and not p.name.startswith("."))


def _correlation(x: list[float], y: list[float]) -> dict[str, Any]:
    xs, ys = np.asarray(x, float), np.asarray(y, float)
    ok = np.isfinite(xs) & np.isfinite(ys)
    n = int(ok.sum())
    rho = spearman(xs[ok], ys[ok])
    ci = spearman_interval(rho, n) if rho is not None else None
    return {
        "rho": rho,
        "ci_low": ci[0] if ci else None,
        "ci_high": ci[1] if ci else None,
        "n": n,
    }


def check_folder(folder: Path | str, *, min_episode_s: float = 2.0) -> dict[str, Any]:
    """The check of every annotated episode in ``folder`` (module doc).

    ``{"folder", "files": [{"file", "format"?, "episodes", "annotated", "problem"?}],
    "episodes", "fighting_share": {"mean", "min", "max"}, "intention_agreement": {...},
    "measures": [{"metric", "unit", "direction", "fighting": {"rho", "ci_low", "ci_high",
    "n"}, "intention_agreement": {...}}]}``.  ``NotFound`` for a missing folder,
    ``NoData`` naming what was found when no file holds an annotated episode; a file
    that does not parse is listed with its first problem and left out.
    """
    folder = Path(folder)
    files: list[dict[str, Any]] = []
    annotated: list[Episode] = []
    for path in _files(folder):
        entry: dict[str, Any] = {"file": path.name, "episodes": 0, "annotated": 0}
        try:
            res = ingest(
                path.read_bytes(), UploadMeta(task=CHECK_TASK, min_episode_s=min_episode_s)
            )
        except IngestError as exc:
            first = exc.problems[0] if exc.problems else None
            entry["problem"] = first.message if first else "the file does not parse"
            files.append(entry)
            continue
        eps = [e for e in res.episodes if FIGHTING in e.channels or INTENTION in e.channels]
        entry.update(format=res.format, episodes=len(res.episodes), annotated=len(eps))
        files.append(entry)
        annotated.extend(eps)
    if not annotated:
        seen = ", ".join(
            f"{f['file']} ({f.get('problem') or str(f['episodes']) + ' episodes, none annotated'})"
            for f in files
        )
        raise NoData(
            f"no annotated episodes in {str(folder)!r} (an annotated log has a fighting or "
            f"intention column): {seen or 'the folder is empty'}",
            column="dir",
        )
    outcomes = _outcomes_by_channels(annotated)
    share = [fighting_share(e) for e in annotated]
    agree = [intention_agreement(e) for e in annotated]
    share_f = [np.nan if v is None else v for v in share]
    agree_f = [np.nan if v is None else v for v in agree]
    measures = []
    for m in METRICS:
        if m.name in _SKIPPED:
            continue
        vals = [o.metrics.get(m.name) for o in outcomes]
        vf = [np.nan if v is None else float(v) for v in vals]
        if not np.isfinite(vf).any():
            continue
        measures.append(
            {
                "metric": m.name,
                "unit": m.unit,
                "direction": m.direction,
                "fighting": _correlation(vf, share_f),
                "intention_agreement": _correlation(vf, agree_f),
            }
        )
    return {
        "folder": str(folder),
        "files": files,
        "episodes": len(annotated),
        "fighting_share": _spread(share_f),
        "intention_agreement": _spread(agree_f),
        "measures": measures,
    }


def _outcomes_by_channels(episodes: list[Episode]) -> list[Any]:
    """``compute`` over groups of episodes with the same channels (``compute`` passes a
    channel only when every episode of its call has it), in the episodes' order."""
    groups: dict[tuple[str, ...], list[int]] = {}
    for i, e in enumerate(episodes):
        groups.setdefault(tuple(sorted(e.channels)), []).append(i)
    out: list[Any] = [None] * len(episodes)
    for idx in groups.values():
        for i, o in zip(idx, compute([episodes[i] for i in idx]), strict=True):
            out[i] = o
    return out


def _spread(values: list[float]) -> dict[str, float | int | None]:
    v = np.asarray(values, float)
    v = v[np.isfinite(v)]
    if not v.size:
        return {"mean": None, "min": None, "max": None, "n": 0}
    return {"mean": float(v.mean()), "min": float(v.min()), "max": float(v.max()), "n": int(v.size)}
