"""``exotune validate``: does a recommendation help the (simulated) patient?

``design/outcomes.md`` ("The validation harness").  A population of simulated
patients (``models.simulator.sample_population``) is recorded as the design
says and sent through the real pipeline on a temporary database of its own
(never a clinic's): simulated episodes are written as canonical session files
and imported with ``services.import_session`` (ingestion, storage, outcome
metrics), then recommended by ``backend.recommend.estimate`` (the clinical
objective and the pair surrogate, exactly what the API answers) and, for
``--design adaptive``, recorded round by round where
``backend.recommend.proposals`` (what ``POST /proposals`` answers) says.

Every recommendation is scored by the simulator's ground truth
(``models.validation``): normalised regret, 0 = the best pair of the paper's
grid, 1 = the median pair.  Fixed rules (always 20/20, always the grid's
midpoint 35/35) are scored the same way, as yardsticks.  The confidence the
product states is checked against how often the recommendation is truly within
delta of the best (calibration).  The MQF estimates (the paper reward's legacy
pair, the clinical reward's fitted Q evaluation, the closed-loop policy) are not
run here: they need a training job per patient and task; ``bench/bench_mqf.py``
and ``bench/closed_loop_policy.py`` measure them (``docs/benchmarks.md``).

Populations: the objective's defaults were chosen on ``TRAINING_SEED`` and
confirmed on ``HELDOUT_SEED`` (``bench/choose_objective.py``); the figures this
command reports by default come from ``REPORT_SEED``, used for nothing else.
"""

from __future__ import annotations

import datetime as dt
import math
import tempfile
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from models.simulator import PatientProfile, paper_grid, sample_population, simulate_episodes
from models.validation import REPORT_SEED, TrueValues, regret

TASKS = ("vertical", "horizontal")
GRID_BOUNDS = {"biceps": [20, 50], "triceps": [20, 50]}
#: The evenly spread design the adaptive one is compared with: a 5 x 4 lattice of the box.
LATTICE_20 = [(float(b), float(t)) for b in (20, 28, 35, 42, 50) for t in (20, 30, 40, 50)]
RULES: dict[str, tuple[float, float]] = {
    "fixed 20/20": (20.0, 20.0),
    "fixed midpoint 35/35": (35.0, 35.0),
}
DATA_SEED_OFFSET = 50_000

Progress = Callable[[str], None]


@dataclass
class CaseResult:
    """One simulated patient and task."""

    profile: str
    task: str
    regrets: dict[str, float] = field(default_factory=dict)
    pairs: dict[str, list[float]] = field(default_factory=dict)
    confidence: float | None = None
    within_delta: bool | None = None
    flags: list[str] = field(default_factory=list)
    curve: list[dict[str, Any]] = field(default_factory=list)  # adaptive: per round
    stopped_at: int | None = None  # adaptive: episodes when the stop rule fired
    seconds: float = 0.0


def _interval(values: Sequence[float]) -> dict[str, float | None]:
    """Mean with a 95% t-interval (None below two values)."""
    from models.outcomes import interval

    return interval(list(values))


def _share_interval(hits: Sequence[bool]) -> dict[str, float | None]:
    """A share with its 95% Wilson interval."""
    n = len(hits)
    if n == 0:
        return {"mean": None, "ci_low": None, "ci_high": None}
    p = sum(hits) / n
    z = 1.959963984540054
    den = 1 + z * z / n
    centre = (p + z * z / (2 * n)) / den
    half = z * math.sqrt(p * (1 - p) / n + z * z / (4 * n * n)) / den
    return {"mean": p, "ci_low": centre - half, "ci_high": centre + half}


class Pipeline:
    """A temporary exotune database and the use cases the API runs on it."""

    def __init__(self, root: Path) -> None:
        from backend import migrate
        from backend.db import Database

        self.path = root / "validate.db"
        url = f"sqlite:///{self.path}"
        migrate.upgrade(url)
        self.db = Database(url)

    def close(self) -> None:
        self.db.dispose()

    def new_patient(self, code: str) -> int:
        from backend import services

        with self.db.session() as s:
            p = services.create_patient(code, "simulated (exotune validate)", db=s)
            s.commit()
            return p.id

    def upload(self, patient_id: int, task: str, episodes: Sequence[Any], name: str) -> None:
        """The episodes written as one canonical session file and imported like an upload."""
        from backend import services
        from backend.ingest import UploadMeta
        from backend.ingest.writers import to_canonical_csv

        content = to_canonical_csv(episodes)
        with self.db.session() as s:
            patient = services.get_patient(patient_id, db=s)
            services.import_session(
                patient, name, content, UploadMeta(task=task), db=s, recorded_at=dt.date.today()
            )
            s.commit()

    def recommend(self, patient_id: int, task: str, bounds: Any = None) -> Any:
        """What ``GET /recommendations`` answers for the task: the estimator's assessment."""
        from backend import recommend, services

        with self.db.session() as s:
            patient = services.get_patient(patient_id, db=s)
            return recommend.estimate(patient, task, db=s, bounds=bounds)

    def propose(self, patient_id: int, task: str, count: int, seed: int) -> Any:
        """What ``POST /proposals`` answers (``models.proposals.Proposals``)."""
        from backend import proposals, services

        with self.db.session() as s:
            patient = services.get_patient(patient_id, db=s)
            return proposals.proposals_for(
                patient, task, db=s, count=count, bounds=GRID_BOUNDS, seed=seed
            ).result


def record(
    pipe: Pipeline,
    patient_id: int,
    profile: PatientProfile,
    task: str,
    pairs: Sequence[tuple[float, float]],
    *,
    episodes: int,
    seed: int,
    duration_s: float,
    name: str,
    bounds: Any = None,
) -> tuple[Any, tuple[float, float]]:
    """Simulate ``episodes`` at each of ``pairs``, upload them as one session file, and
    answer what the recommendation is now (the assessment and its pair)."""
    eps = simulate_episodes(
        task, pairs, profile=profile, episodes_per_pair=episodes, duration_s=duration_s, seed=seed
    )
    pipe.upload(patient_id, task, eps, name)
    a = pipe.recommend(patient_id, task, bounds=bounds)
    return a, (float(a.recommended[0]), float(a.recommended[1]))


def run_grid_case(
    pipe: Pipeline,
    profile: PatientProfile,
    task: str,
    *,
    episodes: int,
    seed: int,
    duration_s: float,
    index: int,
) -> CaseResult:
    """Record the paper's grid with ``episodes`` a pair, recommend, score."""
    t0 = time.perf_counter()
    grid = paper_grid()
    truth = TrueValues(profile, task, duration_s=duration_s)
    res = CaseResult(profile.name, task)
    pid = pipe.new_patient(f"SIM-{seed}-{index}-{task[:1].upper()}")
    a, chosen = record(
        pipe,
        pid,
        profile,
        task,
        grid,
        episodes=episodes,
        seed=seed + DATA_SEED_OFFSET + index,
        duration_s=duration_s,
        name=f"{profile.name}-{task}.csv",
    )
    res.regrets["clinical objective (surrogate)"] = regret(truth, grid, chosen)
    res.pairs["clinical objective (surrogate)"] = list(chosen)
    for name, pair in RULES.items():
        res.regrets[name] = regret(truth, grid, pair)
        res.pairs[name] = list(pair)
    res.confidence = float(a.confidence)
    res.within_delta = res.regrets["clinical objective (surrogate)"] <= 0.05 + 1e-12
    res.flags = list(a.flags)
    res.seconds = time.perf_counter() - t0
    return res


def run_adaptive_case(
    pipe: Pipeline,
    profile: PatientProfile,
    task: str,
    *,
    budget: int,
    per_round: int,
    seed: int,
    duration_s: float,
    index: int,
) -> CaseResult:
    """Start with no data; record what the proposals say, round by round, up to ``budget``."""
    t0 = time.perf_counter()
    grid = paper_grid()
    truth = TrueValues(profile, task, duration_s=duration_s)
    res = CaseResult(profile.name, task)
    pid = pipe.new_patient(f"SIMA-{seed}-{index}-{task[:1].upper()}")
    recorded = 0
    rnd = 0
    while True:
        # seed 0 every round, as the dashboard asks: the start design continues round to round
        prop = pipe.propose(pid, task, max(1, min(per_round, budget - recorded)), seed=0)
        if recorded:
            # what the card said after this round: stop or not, and what stopping would cost
            res.curve[-1]["stop"] = bool(prop.stop)
            res.curve[-1]["expected_regret"] = prop.expected_regret
            if prop.stop and res.stopped_at is None:
                res.stopped_at = recorded
        if recorded >= budget:
            break
        pairs = [(float(p.biceps_threshold), float(p.triceps_threshold)) for p in prop.proposals]
        # each round is a new recording: its own seed, one episode per proposed pair
        a, chosen = record(
            pipe,
            pid,
            profile,
            task,
            pairs,
            episodes=1,
            seed=seed + DATA_SEED_OFFSET + 1000 * index + rnd,
            duration_s=duration_s,
            name=f"{profile.name}-{task}-round{rnd}.csv",
            bounds=GRID_BOUNDS,
        )
        recorded += len(pairs)
        rnd += 1
        res.curve.append(
            {
                "episodes": recorded,
                "regret": regret(truth, grid, chosen),
                "confidence": float(a.confidence),
                "pair": list(chosen),
            }
        )
    final = res.curve[-1]
    res.regrets["adaptive (proposals)"] = final["regret"]
    res.pairs["adaptive (proposals)"] = final["pair"]
    res.confidence = final["confidence"]
    # the evenly spread design with 20 episodes (the 5 x 4 lattice), next to the adaptive
    # design's recommendation after its first 20 (the same as a run with budget 20)
    at_20 = [p for p in res.curve if p["episodes"] == len(LATTICE_20)]
    if at_20 and budget > len(LATTICE_20):
        res.regrets["adaptive after 20 episodes"] = at_20[0]["regret"]
        res.pairs["adaptive after 20 episodes"] = at_20[0]["pair"]
    if at_20:
        lid = pipe.new_patient(f"SIML-{seed}-{index}-{task[:1].upper()}")
        _, chosen = record(
            pipe,
            lid,
            profile,
            task,
            LATTICE_20,
            episodes=1,
            seed=seed + DATA_SEED_OFFSET + 1000 * index + 999,
            duration_s=duration_s,
            name=f"{profile.name}-{task}-lattice.csv",
            bounds=GRID_BOUNDS,
        )
        res.regrets["evenly spread 5x4 lattice"] = regret(truth, grid, chosen)
        res.pairs["evenly spread 5x4 lattice"] = list(chosen)
    for name, pair in RULES.items():
        res.regrets[name] = regret(truth, grid, pair)
    res.seconds = time.perf_counter() - t0
    return res


def summarise(cases: Sequence[CaseResult]) -> dict[str, Any]:
    methods: dict[str, list[float]] = {}
    for c in cases:
        for m, r in c.regrets.items():
            methods.setdefault(m, []).append(r)
    out: dict[str, Any] = {
        "methods": {
            m: {
                "mean": float(np.mean(v)),
                "worst": float(np.max(v)),
                "n": len(v),
                "interval": _interval(v),
            }
            for m, v in methods.items()
        }
    }
    confs = [c.confidence for c in cases if c.confidence is not None and c.within_delta is not None]
    hits = [
        bool(c.within_delta)
        for c in cases
        if c.confidence is not None and c.within_delta is not None
    ]
    if confs:
        out["calibration"] = {
            "mean_confidence": float(np.mean(confs)),
            "share_within_delta": _share_interval(hits),
            "cases": len(confs),
        }
    curves = [c.curve for c in cases if c.curve]
    if curves:
        by_n: dict[int, list[dict[str, Any]]] = {}
        for cv in curves:
            for pt in cv:
                by_n.setdefault(pt["episodes"], []).append(pt)
        out["adaptive_curve"] = [
            {
                "episodes": n,
                "mean_regret": float(np.mean([p["regret"] for p in v])),
                "worst": float(np.max([p["regret"] for p in v])),
                # what the card predicted stopping there would cost, and how often it said stop
                "mean_expected_regret": float(np.mean([p["expected_regret"] for p in v])),
                "says_stop": int(sum(p["stop"] for p in v)),
                "cases": len(v),
            }
            for n, v in sorted(by_n.items())
        ]
        stops = [c.stopped_at for c in cases if c.curve]
        fired = [s for s in stops if s is not None]
        # the regret of the recommendation the clinician had when the card said "stop"
        at_stop = [
            p["regret"]
            for c in cases
            if c.stopped_at is not None
            for p in c.curve
            if p["episodes"] == c.stopped_at
        ]
        out["stop_rule"] = {
            "fired": len(fired),
            "cases": len(stops),
            "mean_episodes_when_fired": float(np.mean(fired)) if fired else None,
            "mean_regret_when_fired": float(np.mean(at_stop)) if at_stop else None,
        }
    return out


def run(
    *,
    profiles: int = 8,
    episodes: int = 4,
    design: str = "grid",
    seed: int = REPORT_SEED,
    budget: int = 20,
    per_round: int = 4,
    duration_s: float = 40.0,
    tasks: Sequence[str] = TASKS,
    progress: Progress | None = None,
) -> dict[str, Any]:
    """Run the harness; answers the summary and every case (JSON-able)."""
    if design not in ("grid", "adaptive"):
        raise ValueError(f"unknown design {design!r}: use grid or adaptive")
    if profiles < 1 or episodes < 1 or budget < 1 or per_round < 1:
        raise ValueError("profiles, episodes, budget and per_round must be at least 1")
    t0 = time.perf_counter()
    cases: list[CaseResult] = []
    with tempfile.TemporaryDirectory(prefix="exotune-validate-") as tmp:
        pipe = Pipeline(Path(tmp))
        try:
            for i, prof in enumerate(sample_population(profiles, seed)):
                for task in tasks:
                    if design == "grid":
                        c = run_grid_case(
                            pipe,
                            prof,
                            task,
                            episodes=episodes,
                            seed=seed,
                            duration_s=duration_s,
                            index=i,
                        )
                    else:
                        c = run_adaptive_case(
                            pipe,
                            prof,
                            task,
                            budget=budget,
                            per_round=per_round,
                            seed=seed,
                            duration_s=duration_s,
                            index=i,
                        )
                    cases.append(c)
                    if progress:
                        progress(
                            f"{c.profile} {c.task}: "
                            + ", ".join(f"{m} {r:.2f}" for m, r in c.regrets.items())
                        )
        finally:
            pipe.close()
    return {
        "design": design,
        "profiles": profiles,
        "episodes_per_pair": episodes if design == "grid" else None,
        "budget": budget if design == "adaptive" else None,
        "seed": seed,
        "duration_s": duration_s,
        "seconds": time.perf_counter() - t0,
        "summary": summarise(cases),
        "cases": [c.__dict__ for c in cases],
    }


def render(result: dict[str, Any]) -> str:
    """The summary as a plain-text table."""
    lines = [
        f"design {result['design']}, {result['profiles']} profiles x {len(TASKS)} tasks, "
        f"seed {result['seed']}, {result['seconds']:.0f} s",
        f"{'method':34s} {'mean regret':>11s} {'worst':>7s}",
    ]
    for m, v in sorted(result["summary"]["methods"].items(), key=lambda kv: kv[1]["mean"]):
        lines.append(f"{m:34s} {v['mean']:11.3f} {v['worst']:7.3f}")
    cal = result["summary"].get("calibration")
    if cal:
        s = cal["share_within_delta"]
        lines.append(
            f"calibration: mean stated confidence {cal['mean_confidence']:.2f}, truly within "
            f"delta {s['mean']:.2f} [{s['ci_low']:.2f}, {s['ci_high']:.2f}] over {cal['cases']} cases"
        )
    for pt in result["summary"].get("adaptive_curve", []):
        lines.append(
            f"  after {pt['episodes']:3d} episodes: mean regret {pt['mean_regret']:.3f} "
            f"(predicted {pt['mean_expected_regret']:.3f}; card says stop in "
            f"{pt['says_stop']} of {pt['cases']})"
        )
    st = result["summary"].get("stop_rule")
    if st:
        lines.append(
            f"stop rule fired in {st['fired']} of {st['cases']} cases"
            + (
                f", on average at {st['mean_episodes_when_fired']:.1f} episodes "
                f"(mean regret then {st['mean_regret_when_fired']:.3f})"
                if st["mean_episodes_when_fired"] is not None
                else ""
            )
        )
    return "\n".join(lines)
