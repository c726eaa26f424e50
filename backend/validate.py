"""``exotune validate``: does a recommendation help the (simulated) patient?

``docs/design/outcomes.md`` ("The validation harness").  A population of simulated
patients (``models.simulator.sample_population``) is recorded as the design
says and sent through the real pipeline on a temporary database of its own
(never a clinic's): simulated episodes are written as canonical session files
and imported with ``sessions.import_session`` (ingestion, storage, outcome
metrics), then recommended by ``backend.recommendations.assessment`` (the clinical
objective and the pair surrogate, exactly what the API answers) and, for
``--design adaptive``, recorded round by round where
``backend.proposals.proposals_for`` (what ``POST /proposals`` answers) says.

Every recommendation is scored by the simulator's ground truth
(``models.ground_truth``): normalised regret, 0 = the best pair of the paper's
grid, 1 = the median pair.  Fixed rules (always 20/20, always the grid's
midpoint 35/35) are scored the same way, as yardsticks.  The confidence the
product states is checked against how often the recommendation is truly within
delta of the best (calibration).

With ``mqf=True`` (``exotune validate --mqf``; grid design) every patient-task
also trains MQF: two training jobs, created by ``backend.training.service.create_jobs``
and run by ``backend.training.runner.run_job`` (the worker's code, in this process)
on the patient's uploaded episodes, with small training settings
(``MQF_SETTINGS``, overridable, reported with the result).  Scored the same way:

* the clinical model (the shipped reward and estimator): the recorded pair of
  highest fitted-Q-evaluation value of holding it (``TrainedModel.pair_values``);
* the paper reward with the legacy estimator (``PAPER_LEGACY``): the earlier
  product's pair, the argmax of the dynamic Q;
* the clinical model's dynamic policy held with the device limits
  (``models.policy`` defaults) and run in closed loop on the simulated patient
  (``TrueValues.closed_loop``), its true value put on the pairs' regret scale by
  ``models.ground_truth.value_regret`` (negative: it beats the best static pair);
* the guard's answer stored with the model (``models.guard.decide`` against the
  surface's pair): the guarded choice (its schedule in closed loop when offered, else
  the pair) and the schedule unguarded, whether the decision was right, and on a
  recording of the same patient (``models.guard_check.check_case``) the oracle's
  headroom and the off-policy intervals' coverage and rank correlation.

With ``oracle=True`` (``--oracle``) the recommendation and the proposals rank every
episode by the simulator's true score (``models.simulator.true_score``) instead of the
objective, through the same assessment and proposals: the regret the recording design
leaves with a perfect objective, the floor under the objective's (``Pipeline.evidence``).

Populations: the objective's defaults were chosen on ``TRAINING_SEED`` and
confirmed on ``HELDOUT_SEED`` (``bench/choose_objective.py``); the figures this
command reports by default come from ``REPORT_SEED``, used for nothing else.
"""

from __future__ import annotations

import datetime as dt
import logging
import math
import tempfile
import time
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from functools import partial
from pathlib import Path
from typing import Any

import numpy as np

from models.ground_truth import REPORT_SEED, TRUTH_EPISODES, TrueValues, regret, value_regret
from models.simulator import (
    PatientProfile,
    paper_grid,
    sample_population,
    simulate_episodes,
    true_score,
)

TASKS = ("vertical", "horizontal")
GRID_BOUNDS = {"biceps": [20, 50], "triceps": [20, 50]}
#: The evenly spread design the adaptive one is compared with: a 5 x 4 lattice of the box.
LATTICE_20 = [(float(b), float(t)) for b in (20, 28, 35, 42, 50) for t in (20, 30, 40, 50)]
RULES: dict[str, tuple[float, float]] = {
    "fixed 20/20": (20.0, 20.0),
    "fixed midpoint 35/35": (35.0, 35.0),
}
DATA_SEED_OFFSET = 50_000
#: ``noise_seed`` moves every recording's seed by this much: the same patients recorded again
#: with fresh noise (the population and the ground truth do not move)
NOISE_STRIDE = 10_000_000
#: the paired comparison the summary gives (same patient-task, same noise seed): the
#: adaptive design's recommendation at 20 episodes minus the lattice's
PAIRED = ("adaptive at 20 episodes", "evenly spread 5x4 lattice")


def recording_seed(seed: int, noise_seed: int, offset: int) -> int:
    """The seed of one recording of a case: ``offset`` is its place among the population's
    recordings (``index``, or ``1000 * index + round``, ``+ 999`` for the lattice)."""
    return seed + DATA_SEED_OFFSET + NOISE_STRIDE * noise_seed + offset


#: Training settings of the harness's MQF jobs (``mqf=True``) on top of the shipped config,
#: overridable (``--set``): one MQF replicate instead of two and one torch thread (the
#: shipped 3,000 steps and 5 FQE replicates are kept: the FQE pair and its interval as a
#: model has them).  On 49 pairs x 4 episodes of 40 s, two shared cores at load 3-7, the
#: clinical job took 68-254 s and the paper-reward job 19-53 s (docs/benchmarks.md).
MQF_SETTINGS: dict[str, Any] = {"max_steps": 3000, "replicates": 1, "torch_threads": 1}
#: What the paper-reward job adds: the wave-1 recommendation (``models.config.LEGACY``'s
#: reward and estimator; its 20,000 steps and 5 replicates are not used here).
PAPER_LEGACY: dict[str, Any] = {"reward": "paper", "estimator": "legacy"}
SURROGATE = "clinical objective (surrogate)"
MQF_FQE = "clinical objective (MQF's FQE pair)"
PAPER = "paper reward (legacy MQF pair)"
CLOSED_LOOP = "closed-loop policy (clinical MQF, held)"
GUARDED = "guarded choice (schedule when offered, else the pair)"
UNGUARDED = "guard's schedule, unguarded"

Progress = Callable[[str], None]
Pair = tuple[float, float]
#: the simulated patient's choice between two pairs (``--preferences``): probit on the true
#: difference, in units of the patient's best-minus-median true value on the paper grid: a
#: difference of a quarter of it is told right 84% of the time
CHOICE_SD = 0.25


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
    mqf: dict[str, Any] = field(default_factory=dict)  # mqf=True: per job, what it trained
    seconds: float = 0.0


def _interval(values: Sequence[float]) -> dict[str, float | None]:
    """Mean with a 95% t-interval (None below two values)."""
    from models.outcomes import interval

    return interval(list(values))


#: Bands of stated confidence in which the harness counts the cases truly within delta: a
#: calibrated confidence has about its band's share within in every band, not only on average.
CONFIDENCE_BANDS = ((0.0, 0.3), (0.3, 0.6), (0.6, 0.8), (0.8, 1.0))


def confidence_bands(confs: Sequence[float], hits: Sequence[bool]) -> list[dict[str, Any]]:
    """Per band of ``CONFIDENCE_BANDS`` (the last one closed): the cases stated in it, their
    mean stated confidence and the share truly within delta (95% Wilson interval)."""
    out = []
    for i, (lo, hi) in enumerate(CONFIDENCE_BANDS):
        last = i == len(CONFIDENCE_BANDS) - 1
        inside = [
            (c, h) for c, h in zip(confs, hits, strict=True) if lo <= c < hi or (last and c == hi)
        ]
        out.append(
            {
                "low": lo,
                "high": hi,
                "cases": len(inside),
                "mean_confidence": float(np.mean([c for c, _ in inside])) if inside else None,
                "share_within_delta": _share_interval([h for _, h in inside]),
            }
        )
    return out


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


def mqf_settings(overrides: Mapping[str, Any] | None = None) -> dict[str, Any]:
    """The harness's MQF training settings with ``overrides`` (``--set``) applied, checked:
    ``ValueError`` (``models.config.ConfigError``) naming a bad key or value, before any work."""
    from models.config import MQFConfig

    settings = {**MQF_SETTINGS, **dict(overrides or {})}
    for extra in ({}, PAPER_LEGACY):
        MQFConfig.from_overrides({**settings, **extra})
    return settings


class Pipeline:
    """A temporary exotune database and the use cases the API runs on it.

    ``oracle``: every episode is scored by the simulator's own true score
    (``models.simulator.true_score``) instead of the objective, the rest of the evidence
    as stored: the recommendation and the proposals then show what the recording alone
    leaves (the floor no objective computed from a log can go under).
    """

    def __init__(self, root: Path, oracle: bool = False) -> None:
        from backend import migrate
        from backend.db import Database
        from backend.settings import Settings

        self.path = root / "validate.db"
        url = f"sqlite:///{self.path}"
        migrate.upgrade(url)
        self.db = Database(url)
        # what a worker would run jobs with, on this database (torch threads: the job's config)
        self.settings = Settings(env="test", data_dir=root, database_url=url)
        #: the stored recommendation of the last model ``train`` made (per task)
        self.last_recommendation: dict[str, Any] = {}
        self.oracle = oracle
        #: ``oracle``: each uploaded session's episodes' true scores, in the file's order
        self._truths: dict[int, list[float]] = {}

    def close(self) -> None:
        self.db.dispose()

    def new_patient(self, code: str) -> int:
        from backend import patients

        with self.db.session() as s:
            p = patients.create_patient(code, "simulated (exotune validate)", db=s)
            s.commit()
            return p.id

    def upload(self, patient_id: int, task: str, episodes: Sequence[Any], name: str) -> None:
        """The episodes written as one canonical session file and imported like an upload."""
        from backend import patients, sessions
        from backend.ingest import UploadMeta
        from backend.ingest.writers import to_canonical_csv

        content = to_canonical_csv(episodes)
        with self.db.session() as s:
            patient = patients.get_patient(patient_id, db=s)
            row, _ = sessions.import_session(
                patient, name, content, UploadMeta(task=task), db=s, recorded_at=dt.date.today()
            )
            s.commit()
            if self.oracle:
                self._truths[row.id] = [true_score(e) for e in episodes]

    def evidence(self, s: Any, patient: Any, task: str, bounds: Any = None) -> Any:
        """The task's evidence as ``load_evidence`` reads it; with ``oracle`` each episode's
        score is its true score (looked up by its session and place in the file)."""
        from dataclasses import replace

        from sqlalchemy import select

        from backend.db import EpisodeRow
        from backend.recommendations.evidence import load_evidence

        ev = load_evidence(patient, task, db=s, bounds=bounds)
        if not self.oracle:
            return ev
        ids = [o.episode_id for o in ev.outcomes]
        rows = s.execute(select(EpisodeRow.id, EpisodeRow.index).where(EpisodeRow.id.in_(ids)))
        place = {episode_id: index for episode_id, index in rows}
        scores = [self._truths[o.session_id][place[o.episode_id]] for o in ev.outcomes]
        return replace(ev, scores=np.asarray(scores, dtype=float).reshape(-1))

    def recommend(self, patient_id: int, task: str, bounds: Any = None) -> Any:
        """What ``GET /recommendations`` answers for the task: the surface's assessment
        behind the task's one assessment (``backend.recommendations.assessment``)."""
        from backend import patients
        from backend.recommendations.assessment import assess_task

        with self.db.session() as s:
            patient = patients.get_patient(patient_id, db=s)
            return assess_task(self.evidence(s, patient, task, bounds)).require()

    def train(self, patient_id: int, task: str, overrides: Mapping[str, Any]) -> Any:
        """Train the task's model as ``POST /models/train`` and a worker do (a job row by
        ``jobs.service.create_jobs``, run by ``jobs.runner.run_job`` in this process):
        answers ``(models.train.TrainedModel, the job's seconds)``."""
        from sqlalchemy import select

        from backend import patients
        from backend.db import JobRow, ModelRow
        from backend.training import service as jobs
        from backend.training.runner import run_job
        from models.train import TrainedModel

        with self.db.session() as s:
            patient = patients.get_patient(patient_id, db=s)
            (job,) = jobs.create_jobs(
                patient, task, dict(overrides), db=s, requested_by="exotune validate"
            )
            s.commit()
            job_id = job.id
        # the harness reports the job itself (the error below, its figures in the result):
        # the worker's log lines (INFO per job, a failure's traceback) stay out of its output
        jobs_log = logging.getLogger("exotune.jobs")
        level = jobs_log.level
        jobs_log.setLevel(logging.CRITICAL)
        t0 = time.perf_counter()
        try:
            status = run_job(self.db, self.settings, job_id)
        finally:
            jobs_log.setLevel(level)
        seconds = time.perf_counter() - t0
        with self.db.session() as s:
            if status != "succeeded":
                row = s.get(JobRow, job_id)
                raise RuntimeError(
                    f"training job {job_id} ({task}, {dict(overrides)}) {status}: "
                    f"{row.error if row else 'no job row'}"
                )
            model = s.scalars(select(ModelRow).where(ModelRow.job_id == job_id)).one()
            blob, self.last_recommendation = model.artifact, dict(model.recommendation or {})
        return TrainedModel.from_bytes(blob), seconds

    def compare(self, patient_id: int, task: str) -> dict[str, Any] | None:
        """The comparison ``POST /proposals`` would ask for now (``proposals.comparison_for``)."""
        from backend import patients, proposals
        from backend.recommendations.assessment import assess_task

        with self.db.session() as s:
            patient = patients.get_patient(patient_id, db=s)
            return proposals.comparison_for(
                assess_task(self.evidence(s, patient, task, GRID_BOUNDS))
            )

    def prefer(self, patient_id: int, task: str, better: Pair, worse: Pair) -> None:
        """Record a preference as ``POST /preferences`` does (``preferences.record_preference``)."""
        from backend import patients, preferences

        with self.db.session() as s:
            patient = patients.get_patient(patient_id, db=s)
            preferences.record_preference(
                patient, task, better, worse, db=s, created_by="exotune validate"
            )
            s.commit()

    def propose(self, patient_id: int, task: str, count: int, seed: int) -> Any:
        """What ``POST /proposals`` answers (``models.proposals.Proposals``): the proposals
        on the task's evidence (``proposals.proposals_on``, which ``proposals_for`` runs)."""
        from backend import patients, proposals

        with self.db.session() as s:
            patient = patients.get_patient(patient_id, db=s)
            ev = self.evidence(s, patient, task, GRID_BOUNDS)
            return proposals.proposals_on(ev, count=count, seed=seed)[0]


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
    annotate: bool = False,
) -> tuple[Any, tuple[float, float]]:
    """Simulate ``episodes`` at each of ``pairs``, upload them as one session file, and
    answer what the recommendation is now (the assessment and its pair).  ``annotate``:
    the files carry a lab's annotations and pressure channels (the simulator's)."""
    eps = simulate_episodes(
        task, pairs, profile=profile, episodes_per_pair=episodes, duration_s=duration_s,
        seed=seed, annotate=annotate,
    )  # fmt: skip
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
    mqf: Mapping[str, Any] | None = None,
    noise_seed: int = 0,
    annotate: bool = False,
) -> CaseResult:
    """Record the paper's grid with ``episodes`` a pair, recommend, score; with ``mqf``
    (training settings, ``mqf_settings()``) also train and score the MQF estimates."""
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
        seed=recording_seed(seed, noise_seed, index),
        duration_s=duration_s,
        name=f"{profile.name}-{task}.csv",
        annotate=annotate,
    )
    res.regrets[SURROGATE] = regret(truth, grid, chosen)
    res.pairs[SURROGATE] = list(chosen)
    for name, pair in RULES.items():
        res.regrets[name] = regret(truth, grid, pair)
        res.pairs[name] = list(pair)
    res.confidence = float(a.confidence)
    res.within_delta = res.regrets[SURROGATE] <= 0.05 + 1e-12
    res.flags = list(a.flags)
    if mqf is not None:
        score_mqf(
            pipe, pid, profile, task, truth, grid, res, mqf,
            noise=recording_seed(seed, noise_seed, index),
        )  # fmt: skip
    res.seconds = time.perf_counter() - t0
    return res


def _training(model: Any, seconds: float) -> dict[str, Any]:
    """What one job trained: steps, why it stopped, its seconds (reported with the figures)."""
    t = model.manifest["training"]
    return {
        "steps": t["steps"],
        "stop_reason": t["stop_reason"],
        "reward": model.manifest["reward"]["name"],
        "estimator": t["estimator"],
        "seconds": round(seconds, 1),
    }


def score_mqf(
    pipe: Pipeline,
    patient_id: int,
    profile: PatientProfile,
    task: str,
    truth: TrueValues,
    grid: Sequence[tuple[float, float]],
    res: CaseResult,
    settings: Mapping[str, Any],
    *,
    noise: int = 0,
) -> None:
    """Train the clinical and the paper-reward model on the patient's episodes and add
    their pairs' regrets and the closed-loop policy's to ``res``."""
    clinical, secs = pipe.train(patient_id, task, settings)
    values = clinical.pair_values(task)
    top = max(values, key=lambda v: v["mean"])
    pair = (float(top["biceps_threshold"]), float(top["triceps_threshold"]))
    res.regrets[MQF_FQE] = regret(truth, grid, pair)
    res.pairs[MQF_FQE] = list(pair)
    res.mqf["clinical"] = _training(clinical, secs) | {
        "fqe_value": {k: top[k] for k in ("mean", "ci_low", "ci_high")},
        "fqe_p_within_delta": top.get("p_within_delta"),
    }

    legacy, secs = pipe.train(patient_id, task, {**settings, **PAPER_LEGACY})
    rec = legacy.manifest["recommendations"][task]
    pair = (float(rec["biceps_threshold"]), float(rec["triceps_threshold"]))
    res.regrets[PAPER] = regret(truth, grid, pair)
    res.pairs[PAPER] = list(pair)
    res.mqf["paper"] = _training(legacy, secs)

    t0 = time.perf_counter()
    value = truth.closed_loop(clinical.policy, trained_range=clinical.manifest["trained_range"])
    if value["mean"] is None:
        raise RuntimeError(f"closed loop of {profile.name} {task}: no episode scored")
    res.regrets[CLOSED_LOOP] = value_regret(truth, grid, value["mean"])
    res.mqf["closed_loop"] = {"value": value, "seconds": round(time.perf_counter() - t0, 1)}
    score_guard(pipe.last_recommendation.get(task, {}), profile, task, truth, grid, res, noise)


def score_guard(
    stored: Mapping[str, Any],
    profile: PatientProfile,
    task: str,
    truth: TrueValues,
    grid: Sequence[tuple[float, float]],
    res: CaseResult,
    noise: int,
) -> None:
    """The guard's answer stored with the model (``recommendation[task]["dynamic"]``, against
    the surface's pair) scored by the truth, and the off-policy intervals' coverage, rank
    correlation and the oracle's headroom on a recording of the same patient
    (``models.guard_check``)."""
    from models.guard_check import check_case, score_decision

    t0 = time.perf_counter()
    dyn = stored.get("dynamic")
    if not isinstance(dyn, dict):
        raise RuntimeError(f"{profile.name} {task}: the model stored no guard decision")
    scored = score_decision(truth, list(grid), dyn, res.regrets[SURROGATE])
    res.regrets[GUARDED] = scored["regret_guarded"]
    if scored["regret_unguarded"] is not None:
        res.regrets[UNGUARDED] = scored["regret_unguarded"]
    check = check_case(profile, task, noise_seed=noise)
    res.mqf["guard"] = scored | {
        "reason": dyn["reason"],
        "headroom": check.headroom,
        "covered": check.covered,
        "valued": check.valued,
        "rank_clinical": check.rank_clinical,
        "rank_score": check.rank_score,
        "seconds": round(time.perf_counter() - t0, 1),
    }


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
    noise_seed: int = 0,
    preferences: int = 0,
    annotate: bool = False,
) -> CaseResult:
    """Start with no data; record what the proposals say, round by round, up to ``budget``.

    ``preferences``: that many of the patient's choices between two recorded pairs (the
    proposals' ``compare``, answered by ``felt``), spread evenly over the rounds, each
    recorded after its round's episodes."""
    t0 = time.perf_counter()
    grid = paper_grid()
    truth = TrueValues(profile, task, duration_s=duration_s)
    res = CaseResult(profile.name, task)
    pid = pipe.new_patient(f"SIMA-{seed}-{index}-{task[:1].upper()}")
    recorded = 0
    rnd = 0
    rounds = -(-budget // per_round)
    felt_so_far = 0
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
            seed=recording_seed(seed, noise_seed, 1000 * index + rnd),
            duration_s=duration_s,
            name=f"{profile.name}-{task}-round{rnd}.csv",
            bounds=GRID_BOUNDS,
            annotate=annotate,
        )
        recorded += len(pairs)
        rnd += 1
        due = round(preferences * rnd / rounds) - felt_so_far
        for _ in range(max(0, due)):
            q = pipe.compare(pid, task)
            if q is None:
                break
            rng = np.random.default_rng(
                recording_seed(seed, noise_seed, 1000 * index + 500 + felt_so_far)
            )
            better, worse = felt(truth, grid, tuple(q["a"]), tuple(q["b"]), rng)
            pipe.prefer(pid, task, better, worse)
            felt_so_far += 1
        if felt_so_far:
            a = pipe.recommend(pid, task, bounds=GRID_BOUNDS)
            chosen = (float(a.recommended[0]), float(a.recommended[1]))
        res.curve.append(
            {
                "episodes": recorded,
                "regret": regret(truth, grid, chosen),
                "confidence": float(a.confidence),
                "pair": list(chosen),
                "preferences": felt_so_far,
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
            seed=recording_seed(seed, noise_seed, 1000 * index + 999),
            duration_s=duration_s,
            name=f"{profile.name}-{task}-lattice.csv",
            bounds=GRID_BOUNDS,
            annotate=annotate,
        )
        res.regrets["evenly spread 5x4 lattice"] = regret(truth, grid, chosen)
        res.pairs["evenly spread 5x4 lattice"] = list(chosen)
    for name, pair in RULES.items():
        res.regrets[name] = regret(truth, grid, pair)
    res.seconds = time.perf_counter() - t0
    return res


def felt(
    truth: TrueValues, grid: Sequence[Pair], a: Pair, b: Pair, rng: np.random.Generator
) -> tuple[Pair, Pair]:
    """The simulated patient's answer to "which felt better?": ``(better, worse)``, a
    probit choice on the true difference (``CHOICE_SD`` of the best-minus-median gap)."""
    from scipy.stats import norm

    values = truth.of(grid)
    gap = max(values.values()) - float(np.median(list(values.values())))
    ta, tb = (truth.of([p])[(float(p[0]), float(p[1]))] for p in (a, b))
    p_a = float(norm.cdf((ta - tb) / (CHOICE_SD * max(gap, 1e-9))))
    return (a, b) if rng.random() < p_a else (b, a)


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
    diffs = []
    for c in cases:
        at_20 = [p["regret"] for p in c.curve if p["episodes"] == len(LATTICE_20)]
        if at_20 and PAIRED[1] in c.regrets:
            diffs.append(at_20[0] - c.regrets[PAIRED[1]])
    if diffs:
        # per patient-task, so that what the patients share cancels (their spread is most
        # of the methods' own intervals)
        out["paired"] = {
            "name": f"{PAIRED[0]} minus {PAIRED[1]}",
            "cases": len(diffs),
            "lower": sum(d < 0 for d in diffs),
            "higher": sum(d > 0 for d in diffs),
            "difference": _interval(diffs),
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
            "bands": confidence_bands(confs, hits),
        }
    jobs: dict[str, list[dict[str, Any]]] = {}
    for c in cases:
        for kind, info in c.mqf.items():
            if kind != "guard":
                jobs.setdefault(kind, []).append(info)
    guard = [c.mqf["guard"] for c in cases if "guard" in c.mqf]
    if guard:
        offered = [g for g in guard if g["offered"]]
        rich = [
            (c.regrets[GUARDED], c.mqf["guard"]["headroom"])
            for c in cases
            if "guard" in c.mqf and c.mqf["guard"]["headroom"] >= 0.3
        ]
        out["guard"] = {
            "cases": len(guard),
            "offered": len(offered),
            "offered_truly_better": sum(bool(g["truly_better"]) for g in offered),
            "right": sum(bool(g["right"]) for g in guard),
            "guarded_minus_held_worst": max(
                c.regrets[GUARDED] - c.regrets[SURROGATE] for c in cases if GUARDED in c.regrets
            ),
            "headroom_mean": float(np.mean([g["headroom"] for g in guard])),
            "cases_headroom_ge_0.3": len(rich),
            "recovered_share_headroom_ge_0.3": (
                float(np.mean([-r / h for r, h in rich])) if rich else None
            ),
            "coverage": sum(g["covered"] for g in guard) / max(1, sum(g["valued"] for g in guard)),
            "rank_clinical_mean": float(np.nanmean([g["rank_clinical"] for g in guard])),
            "rank_score_mean": float(np.nanmean([g["rank_score"] for g in guard])),
        }
    if jobs:
        out["mqf_jobs"] = {
            kind: {
                "mean_seconds": float(np.mean([i["seconds"] for i in infos])),
                "cases": len(infos),
            }
            | (
                {
                    "steps": sorted({i["steps"] for i in infos}),
                    "stop_reasons": {
                        r: sum(i["stop_reason"] == r for i in infos)
                        for r in sorted({i["stop_reason"] for i in infos})
                    },
                }
                if kind != "closed_loop"
                else {}
            )
            for kind, infos in jobs.items()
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
    mqf: bool = False,
    mqf_overrides: Mapping[str, Any] | None = None,
    progress: Progress | None = None,
    noise_seed: int = 0,
    preferences: int = 0,
    annotate: bool = False,
    oracle: bool = False,
) -> dict[str, Any]:
    """Run the harness; answers the summary and every case (JSON-able).

    ``oracle``: rank by each episode's true score instead of the objective (``Pipeline``):
    the regret the recording design leaves with a perfect objective.

    ``annotate``: the uploaded files carry the simulator's lab annotations and pressure
    channels, so the objective's sensor terms count (``models.objective.SENSOR_METRICS``).

    ``noise_seed``: the recordings' noise (``NOISE_STRIDE``); another value records the
    same population again, to see how much of a figure is the noise of one recording.

    ``mqf``: also train MQF per patient-task and score its estimates (grid design),
    with ``MQF_SETTINGS`` and ``mqf_overrides`` (training settings, as ``--set``).
    """
    if design not in ("grid", "adaptive"):
        raise ValueError(f"unknown design {design!r}: use grid or adaptive")
    if profiles < 1 or episodes < 1 or budget < 1 or per_round < 1:
        raise ValueError("profiles, episodes, budget and per_round must be at least 1")
    if not 0 <= noise_seed < 100:
        raise ValueError("noise_seed must be from 0 to 99")
    if not 0 <= preferences < 500:
        raise ValueError("preferences must be from 0 to 499")
    if preferences and design != "adaptive":
        raise ValueError("preferences are recorded in the adaptive design only")
    # a case's recording seeds are 1000 * index + round (+ 999: the lattice), below NOISE_STRIDE
    if design == "adaptive" and -(-budget // per_round) >= 999:
        raise ValueError("budget / per_round: at most 998 rounds")
    if profiles * 1000 >= NOISE_STRIDE:
        raise ValueError(f"profiles: at most {NOISE_STRIDE // 1000 - 1}")
    if mqf_overrides and not mqf:
        raise ValueError("MQF training settings were given without mqf (--set needs --mqf)")
    if mqf and design != "grid":
        raise ValueError("mqf scores the MQF estimates on the grid design only")
    if oracle and mqf:
        raise ValueError(
            "oracle ranks the recommendation and proposals by the truth; MQF trains on the "
            "stored outcomes: use one or the other"
        )
    settings = mqf_settings(mqf_overrides) if mqf else None
    t0 = time.perf_counter()
    cases: list[CaseResult] = []
    with tempfile.TemporaryDirectory(prefix="exotune-validate-") as tmp:
        pipe = Pipeline(Path(tmp), oracle=oracle)
        try:
            run_case = (
                partial(run_grid_case, episodes=episodes, mqf=settings)
                if design == "grid"
                else partial(
                    run_adaptive_case, budget=budget, per_round=per_round, preferences=preferences
                )
            )
            for i, prof in enumerate(sample_population(profiles, seed)):
                for task in tasks:
                    c = run_case(
                        pipe,
                        prof,
                        task,
                        seed=seed,
                        duration_s=duration_s,
                        index=i,
                        noise_seed=noise_seed,
                        annotate=annotate,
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
        "noise_seed": noise_seed,
        "preferences": preferences if design == "adaptive" else None,
        "annotate": annotate,
        "oracle": oracle,
        "duration_s": duration_s,
        "tasks": list(tasks),
        "mqf_settings": settings,
        "paper_legacy": PAPER_LEGACY if settings is not None else None,
        "seconds": time.perf_counter() - t0,
        "summary": summarise(cases),
        "cases": [c.__dict__ for c in cases],
    }


def _span(iv: Mapping[str, float | None], digits: int = 3) -> str:
    """An interval's ``[ci_low, ci_high]``; empty without one."""
    lo, hi = iv.get("ci_low"), iv.get("ci_high")
    return "" if lo is None or hi is None else f"[{lo:.{digits}f}, {hi:.{digits}f}]"


def render(result: dict[str, Any]) -> str:
    """The summary as a plain-text table."""
    lines = [
        f"design {result['design']}, {result['profiles']} profiles x {len(result['tasks'])} "
        f"tasks, seed {result['seed']}, noise seed {result.get('noise_seed', 0)}, "
        + (f"{result['preferences']} preferences, " if result.get("preferences") else "")
        + ("annotated, " if result.get("annotate") else "")
        + ("ranked by the true score (oracle), " if result.get("oracle") else "")
        + f"{result['seconds']:.0f} s",
        f"{'method':40s} {'mean regret':>11s} {'95% interval':>16s} {'worst':>7s}",
    ]
    for m, v in sorted(result["summary"]["methods"].items(), key=lambda kv: kv[1]["mean"]):
        lines.append(f"{m:40s} {v['mean']:11.3f} {_span(v['interval']):>16s} {v['worst']:7.3f}")
    paired = result["summary"].get("paired")
    if paired:
        d = paired["difference"]
        lines.append(
            f"paired, {paired['name']}: {d['mean']:+.3f} {_span(d)} "
            f"(lower in {paired['lower']}, higher in {paired['higher']} of {paired['cases']})"
        )
    settings = result.get("mqf_settings")
    if settings is not None:
        given = ", ".join(f"{k}={v}" for k, v in settings.items())
        extra = ", ".join(f"{k}={v}" for k, v in result["paper_legacy"].items())
        lines.append(
            f"MQF jobs: the shipped config with {given}; the paper-reward job also {extra}"
        )
        for kind, j in result["summary"].get("mqf_jobs", {}).items():
            what = (
                f"steps {j['steps']}, stopped by {j['stop_reasons']}, "
                if kind != "closed_loop"
                else f"{TRUTH_EPISODES}-episode closed loop, "
            )
            lines.append(f"  {kind}: {what}{j['mean_seconds']:.1f} s on average")
    g = result["summary"].get("guard")
    if g:
        lines.append(
            f"guard: offered in {g['offered']} of {g['cases']} cases (truly better in "
            f"{g['offered_truly_better']}), right in {g['right']}; guarded minus held at worst "
            f"{g['guarded_minus_held_worst']:+.3f}; oracle headroom {g['headroom_mean']:.3f} on "
            f"average ({g['cases_headroom_ge_0.3']} cases >= 0.3); intervals cover the true "
            f"value in {g['coverage']:.0%}, rank correlation {g['rank_clinical_mean']:.2f} "
            f"(clinical) / {g['rank_score_mean']:.2f} (true score)"
        )
    cal = result["summary"].get("calibration")
    if cal:
        s = cal["share_within_delta"]
        lines.append(
            f"calibration: mean stated confidence {cal['mean_confidence']:.2f}, truly within "
            f"delta {s['mean']:.2f} {_span(s, 2)} over {cal['cases']} cases"
        )
        lines.append(
            "  by stated confidence: "
            + "; ".join(
                f"{b['low']:.1f}-{b['high']:.1f}: {b['share_within_delta']['mean']:.2f} of "
                f"{b['cases']} within"
                for b in cal.get("bands", [])
                if b["cases"]
            )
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
