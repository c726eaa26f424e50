"""Would a per-step classifier of undriven motion make a better objective? (issue 25)

    .venv/bin/python -m bench.undriven_steps [--profiles 96] [--episodes 2] [--json FILE]

Training population only (``models.ground_truth.TRAINING_SEED``, 101); nothing here
reads a held-out population. It records profiles ``0 .. --profiles`` on both tasks over
the paper's grid (``--episodes`` episodes a pair, 40 s), keeps each episode's angle,
efforts and ground truth, and splits the profiles in three, in order:

* the first quarter trains a classifier of undriven steps: every step ``i -> i+1`` that
  moves the arm is labelled by the truth (``hold_mask[i]``: the user meant to hold still)
  and described by 11 features of angle and efforts alone (``step_features``); a
  gradient-boosted classifier (scikit-learn's ``HistGradientBoostingClassifier``, which
  GPyTorch already brings) is fitted with each step weighted by its angle;
* the second quarter fits the objective's weights (non-negative least squares of the
  true pair value on the pair-mean standardised metrics, within each patient-task, as
  ``bench/choose_objective.py`` does) for ``effort_mean``, ``path_per_min`` and
  ``unintended_motion`` with either ``low_drive_motion`` (shipped) or the classifier's
  measure, ``undriven_steps``: the angle of every moving step weighted by its predicted
  probability of being undriven, per minute;
* the second half reports each objective's regret of the best mean pair (truth:
  ``models.ground_truth.TrueValues``), for the patients with a drifting sensor and the
  others, and the classifier's AUC on every step there.

The classifier is not part of the product (docs/benchmarks.md, "A per-step classifier
of undriven motion"): this is the measurement that decided so.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from collections import defaultdict
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from bench.choose_objective import nnls_pair_weights, pair_means  # noqa: E402
from models.episode_outcomes import compute  # noqa: E402
from models.ground_truth import TRAINING_SEED, TrueValues, regret  # noqa: E402
from models.outcomes.registry import LOW_DRIVE_RANGE  # noqa: E402
from models.outcomes.rest import effort_quantiles  # noqa: E402
from models.simulator import paper_grid, sample_population, simulate_episodes  # noqa: E402

TASKS = ("vertical", "horizontal")
DATA_SEED_OFFSET = 10_000
FEATURES = (
    "excess",  # dominant minus opposing effort minus the dominant threshold
    "drive_rel",  # the driving muscle within its episode range (LOW_DRIVE_RANGE quantiles)
    "other_rel",  # the opposing muscle within its range
    "run_length",  # samples in the run of same-direction steps the step belongs to
    "run_position",  # the step's place in that run
    "run_net_deg",  # the run's net displacement
    "still_before",  # share of the second before the run in which the arm was still
    "reversed_after",  # the arm moved the other way within 0.5 s of the run's end
    "speed_deg_s",
    "drive_before",  # the driving muscle's mean over the last 0.5 s minus its threshold
    "moved_2s_deg",  # |angle(t + 1 s) - angle(t - 1 s)|
)
#: metrics of the objective, and their direction (+1 higher is better)
SIGN = {
    "effort_mean": -1.0,
    "path_per_min": 1.0,
    "unintended_motion": -1.0,
    "low_drive_motion": -1.0,
    "undriven_steps": -1.0,
}
LOG_SCALED = {"unintended_motion"}  # as the shipped objective standardises it
CLIP = 10.0


def step_features(ep: dict) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Per moving step of one episode: the features (``FEATURES``), the angle moved and the
    truth's label (the user meant to hold still)."""
    a, eb, et, t = ep["angle"], ep["eb"], ep["et"], ep["time"]
    n = a.size
    dt = float(np.median(np.diff(t)))
    th_b, th_t = ep["pair"]
    step = np.append(np.diff(a), 0.0)
    s = np.sign(step)
    moving = s != 0
    base = np.zeros(n, dtype=np.intp)
    rel = []
    for e in (eb, et):
        lo, hi = (q[0] for q in effort_quantiles(e, base, 1, LOW_DRIVE_RANGE))
        rel.append((e - lo) / max(hi - lo, 1.0))
    flex = step > 0
    drive = np.where(flex, eb, et)
    other = np.where(flex, et, eb)
    th = np.where(flex, th_b, th_t)
    new_run = np.append(True, s[1:] != s[:-1])
    run = np.cumsum(new_run) - 1
    first = np.flatnonzero(new_run)
    length = np.bincount(run)
    net = np.bincount(run, weights=step)
    k_half, k_one = max(1, round(0.5 / dt)), max(1, round(1.0 / dt))
    still = np.concatenate(([0], np.cumsum(~moving)))
    start = first[run]
    still_before = (still[start] - still[np.maximum(start - k_one, 0)]) / k_one
    end = start + length[run] - 1  # the run's last step
    c_pos = np.concatenate(([0], np.cumsum(s > 0)))
    c_neg = np.concatenate(([0], np.cumsum(s < 0)))
    stop = np.minimum(end + 1 + k_half, n)
    opposite = np.where(s > 0, c_neg[stop] - c_neg[end + 1], c_pos[stop] - c_pos[end + 1])
    drive_before = np.convolve(drive, np.ones(k_half) / k_half, "full")[:n] - th
    idx = np.arange(n)
    moved = np.abs(a[np.minimum(idx + k_one, n - 1)] - a[np.maximum(idx - k_one, 0)])
    x = np.stack(
        [
            drive - other - th,
            np.where(flex, rel[0], rel[1]),
            np.where(flex, rel[1], rel[0]),
            length[run],
            idx - start,
            np.abs(net[run]),
            still_before,
            (opposite > 0).astype(float),
            np.abs(step) / dt,
            drive_before,
            moved,
        ],
        axis=1,
    )
    return x[moving], np.abs(step[moving]), ep["hold"][moving]


def record(first: int, last: int, episodes: int) -> list[dict]:
    """Profiles ``first .. last - 1`` of the training population, every episode's data,
    outcome metrics and truth."""
    out = []
    for prof in sample_population(last, TRAINING_SEED)[first:]:
        for task in TASKS:
            eps = simulate_episodes(
                task, paper_grid(), profile=prof, episodes_per_pair=episodes,
                seed=TRAINING_SEED + DATA_SEED_OFFSET, paired=True,
            )  # fmt: skip
            outs = compute(eps)
            for e, o in zip(eps, outs, strict=True):
                out.append(
                    {
                        "profile": prof,
                        "task": task,
                        "pair": e.pair,
                        "drifting": prof.sensor_drift > 0,
                        "metrics": o.metrics,
                        "time": np.asarray(e.time_s, float),
                        "angle": np.asarray(e.angle_deg, float),
                        "eb": np.asarray(e.biceps_effort, float),
                        "et": np.asarray(e.triceps_effort, float),
                        "hold": np.asarray(e.truth["hold_mask"], bool),
                        "minutes": float(e.truth["duration_min"]),
                    }
                )
    return out


def train_classifier(eps: list[dict]):
    from sklearn.ensemble import HistGradientBoostingClassifier

    parts = [step_features(e) for e in eps]
    x = np.concatenate([p[0] for p in parts])
    w = np.concatenate([p[1] for p in parts])
    y = np.concatenate([p[2] for p in parts])
    clf = HistGradientBoostingClassifier(
        max_iter=300, learning_rate=0.05, early_stopping=False, random_state=0
    )
    return clf.fit(x, y, sample_weight=w)


def add_undriven(clf, eps: list[dict]) -> float:
    """Each episode's ``undriven_steps`` (deg/min) into its metrics; the AUC over the steps."""
    from sklearn.metrics import roc_auc_score

    probs, labels = [], []
    for e in eps:
        x, moved, hold = step_features(e)
        p = clf.predict_proba(x)[:, 1] if len(x) else np.zeros(0)
        e["metrics"] = {**e["metrics"], "undriven_steps": float((p * moved).sum() / e["minutes"])}
        probs.append(p)
        labels.append(hold)
    return float(roc_auc_score(np.concatenate(labels), np.concatenate(probs)))


def _cells(eps: list[dict]) -> dict[tuple[str, str], list[dict]]:
    cells: dict[tuple[str, str], list[dict]] = defaultdict(list)
    for e in eps:
        cells[(e["profile"].name, e["task"])].append(e)
    return cells


class Standard:
    """Each metric standardised on its own scale (``log(1 + m)`` for ``LOG_SCALED``) by its
    median and robust spread on the fitting episodes, signed, clipped at +-``CLIP``."""

    def __init__(self, names: list[str], eps: list[dict]):
        self.names = names
        x = self._raw(eps)
        q1, med, q3 = np.nanpercentile(x, [25, 50, 75], axis=0)
        spread = (q3 - q1) / 1.349
        spread = np.where(spread < 1e-3, np.nanstd(x, axis=0), spread)
        self.centre, self.scale = med, np.maximum(spread, 1e-6)

    def _raw(self, eps: list[dict]) -> np.ndarray:
        x = np.array(
            [
                [np.nan if e["metrics"][n] is None else e["metrics"][n] for n in self.names]
                for e in eps
            ],
            float,
        )
        for j, n in enumerate(self.names):
            if n in LOG_SCALED:
                x[:, j] = np.log1p(x[:, j])
        return x

    def __call__(self, eps: list[dict]) -> np.ndarray:
        z = (self._raw(eps) - self.centre) / self.scale
        z = np.clip(np.nan_to_num(z, nan=-CLIP), -CLIP, CLIP)
        return z * np.array([SIGN[n] for n in self.names])


def fit_weights(std: Standard, eps: list[dict], truths: dict) -> np.ndarray:
    """``choose_objective``'s non-negative least squares on these episodes' metrics."""
    blocks = []
    for key, cell in _cells(eps).items():
        pairs, zm = pair_means(std(cell), [e["pair"] for e in cell])
        values = truths[key].of(pairs)
        blocks.append((zm, np.array([values[p] for p in pairs])))
    return nnls_pair_weights(blocks)


def regrets(std: Standard, w: np.ndarray, eps: list[dict], truths: dict) -> dict:
    """Regret of the best mean pair per patient-task: mean, drifting / others, worst."""
    rs, drifting = [], []
    for key, cell in _cells(eps).items():
        pairs, zm = pair_means(std(cell), [e["pair"] for e in cell])
        best = pairs[int(np.argmax(zm @ w))]
        rs.append(regret(truths[key], paper_grid(), best))
        drifting.append(cell[0]["drifting"])
    r, d = np.array(rs), np.array(drifting)
    return {
        "mean": float(r.mean()),
        "drifting": float(r[d].mean()) if d.any() else None,
        "others": float(r[~d].mean()) if (~d).any() else None,
        "worst": float(r.max()),
        "above_0.5": int((r > 0.5).sum()),
        "cases": int(r.size),
    }


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--profiles", type=int, default=96, help="training profiles (a multiple of 4)")
    ap.add_argument("--episodes", type=int, default=2, help="episodes a pair")
    ap.add_argument("--json", type=Path, default=None)
    args = ap.parse_args(argv)
    if args.profiles < 8 or args.profiles % 4:
        ap.error("--profiles must be a multiple of 4, at least 8")
    t0 = time.perf_counter()
    q = args.profiles // 4
    train_clf = record(0, q, args.episodes)
    fit_eps = record(q, 2 * q, args.episodes)
    test_eps = record(2 * q, args.profiles, args.episodes)
    print(f"recorded {len(train_clf) + len(fit_eps) + len(test_eps)} episodes in "
          f"{time.perf_counter() - t0:.0f} s")  # fmt: skip
    clf = train_classifier(train_clf)
    auc = {"fit": add_undriven(clf, fit_eps), "test": add_undriven(clf, test_eps)}
    truths = {}
    for key, cell in {**_cells(fit_eps), **_cells(test_eps)}.items():
        truths[key] = TrueValues(cell[0]["profile"], key[1])
    result: dict = {
        "profiles": args.profiles,
        "episodes": args.episodes,
        "auc": auc,
        "objectives": {},
    }
    for measure in ("low_drive_motion", "undriven_steps"):
        names = ["effort_mean", "path_per_min", "unintended_motion", measure]
        std = Standard(names, fit_eps)
        w = fit_weights(std, fit_eps, truths)
        result["objectives"][measure] = {
            "weights": dict(zip(names, np.round(w, 4).tolist(), strict=True)),
            "fit": regrets(std, w, fit_eps, truths),
            "test": regrets(std, w, test_eps, truths),
        }
    result["seconds"] = time.perf_counter() - t0
    print(f"classifier AUC on every moving step: fit {auc['fit']:.3f}, test {auc['test']:.3f}")

    def fmt(v: float | None, digits: int = 3) -> str:
        return "-" if v is None else f"{v:.{digits}f}"

    for measure, r in result["objectives"].items():
        t = r["test"]
        print(
            f"{measure:17s} test mean {fmt(t['mean'])} drifting {fmt(t['drifting'])} others "
            f"{fmt(t['others'])} worst {fmt(t['worst'], 2)} above 0.5 {t['above_0.5']} of "
            f"{t['cases']} | fit {fmt(r['fit']['mean'])} | weights {r['weights']}"
        )
    if args.json:
        args.json.write_text(json.dumps(result, indent=2) + "\n", encoding="utf-8")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
