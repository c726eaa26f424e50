"""Everything the fitting report and the FHIR export show, gathered from the services once.

The layouts (``pdf``, ``html``, ``fhir``) read only the dataclasses here. Where a
number comes from is decided in three functions, so that a later change of source
is a change in one place:

* :func:`recommendations` - the recommendation per task (today
  ``backend.recommendations.answer.recommendations`` in the API's shape, read generically:
  flags and any later fields appear when the recommendation carries them);
* :func:`pair_metrics` - the per-pair metrics (today the summary's,
  ``backend.analysis.summary``; later the outcome metrics). Every numeric field is a
  metric; a field shaped ``{"mean", "ci_low", "ci_high"}`` is a metric with its interval;
* :func:`metric_definitions` - labels, units and directions of the metrics (today a
  table matching the dashboard's; later the outcomes answer's ``metrics`` list).
"""

from __future__ import annotations

import dataclasses
import datetime as dt
import math
from collections.abc import Iterable, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from sqlalchemy import select
from sqlalchemy.orm import Session

from backend import __version__, analysis, sessions
from backend.auth.principal import actor_names
from backend.db import AppliedSettingRow, EpisodeRow, ModelRow, PatientRow, SessionRow, utcnow
from backend.outcomes.queries import metrics_by_episode, set_scores
from backend.preferences import list_preferences
from backend.recommendations import answer
from backend.recommendations.applied import get_all_applied
from backend.schemas import Recommendation
from backend.training import registry
from models.episode import Episode as DataEpisode

#: Keys of a per-pair row that say which pair it is, not how it went.
PAIR_KEYS = frozenset(
    {"biceps_threshold", "triceps_threshold", "biceps_gain", "triceps_gain", "episodes", "task"}
)
#: The metric the evidence heatmap shows (the dashboard's default view), if the pairs have it:
#: the objective's score, which the recommendation ranks.
HEATMAP_METRIC = "score"
#: Applied settings listed in the report (newest first).
APPLIED_ROWS = 6
#: Preferences listed per task (the newest; the rest are counted).
PREFERENCE_ROWS = 4


@dataclass(frozen=True)
class MetricInfo:
    name: str
    label: str
    unit: str = ""
    direction: str | None = None  # "higher" | "lower" is better; None: neither
    digits: int = 2
    scale: float = 1.0  # shown value = stored value x scale (a share shown in %)


#: Today's summary metrics, labelled as on the dashboard (frontend/js/views/task.js).
SUMMARY_METRICS = (
    MetricInfo("score", "Objective score (what the recommendation ranks)", "", "higher", 2),
    MetricInfo("biceps_mean", "Mean biceps effort", "0-100", "lower", 1),
    MetricInfo("triceps_mean", "Mean triceps effort", "0-100", "lower", 1),
    MetricInfo("range_of_motion_deg", "Range of motion", "deg", "higher", 0),
    MetricInfo("moving_share", "Moving share", "%", "higher", 0, 100.0),
    MetricInfo("smoothness_sparc", "Smoothness (SPARC, nearer 0 smoother)", "", "higher", 2),
    MetricInfo("paper_reward_mean", "Paper's reward (not the objective)", "", "higher", 2),
)


@dataclass(frozen=True)
class Value:
    """One metric of one pair: the mean and, when the source gives one, its 95% interval."""

    mean: float | None
    ci_low: float | None = None
    ci_high: float | None = None


@dataclass
class PairEvidence:
    biceps: float
    triceps: float
    episodes: int
    metrics: dict[str, Value]

    @property
    def pair(self) -> tuple[float, float]:
        return (self.biceps, self.triceps)


@dataclass
class Trace:
    """Mean angle with its 95% band over time of a recorded pair, shown for ``wanted``."""

    role: str  # "recommended" | "current" | "recorded"
    wanted: tuple[float, float]
    biceps: float
    triceps: float
    episodes: int
    x: np.ndarray  # seconds (or steps when the sample interval is unknown)
    x_unit: str  # "s" | "step"
    period_s: float | None
    mean: np.ndarray
    lo: np.ndarray
    hi: np.ndarray

    @property
    def substituted(self) -> bool:
        """The wanted pair was never recorded: these are the nearest recorded pair's traces."""
        return (self.biceps, self.triceps) != self.wanted


#: A (biceps, triceps) gain pair as the files recorded it (None: the file had no gain column).
Gains = tuple[float | None, float | None]


@dataclass(frozen=True)
class ReportSession:
    id: int
    date: dt.date
    dated: bool  # recorded_at given; else ``date`` is the upload date
    episodes: int  # episodes of the task in the session
    in_model: bool | None  # the model trained on some of them; None: no model
    gains: tuple[Gains, ...] = ()  # the distinct gains of those episodes, in order
    side: str | None = None  # the device side the recording gave
    notes: str | None = None  # what the clinician typed with the upload


@dataclass(frozen=True)
class AppliedRow:
    at: dt.datetime
    biceps: float
    triceps: float
    source: str
    by: str
    model_id: int | None


@dataclass(frozen=True)
class PreferenceLine:
    """What the patient said of two recorded pairs (``backend.preferences``), as recorded."""

    at: dt.datetime
    better: tuple[float, float]
    worse: tuple[float, float]
    same: bool
    note: str | None
    by: str
    id: int  # the stored preference's (FHIR names its Observation by it)


@dataclass(frozen=True)
class ModelInfo:
    id: int
    scope: str
    created_at: dt.datetime
    dataset_sha256: str | None
    patient_data_sha256: str | None
    n_episodes: int | None
    replicates: int | None
    steps: int | None
    reward: str | None
    artifact_sha256: str
    stale: bool


@dataclass(frozen=True)
class Comparison:
    info: MetricInfo
    current: Value | None
    recommended: Value | None

    @property
    def change(self) -> float | None:
        if self.current is None or self.recommended is None:
            return None
        if self.current.mean is None or self.recommended.mean is None:
            return None
        return self.recommended.mean - self.current.mean

    @property
    def better(self) -> bool | None:
        """Whether the change is an improvement by the metric's direction (None: no direction)."""
        d = self.change
        if d is None or self.info.direction is None or abs(d) < 1e-12:
            return None
        return d > 0 if self.info.direction == "higher" else d < 0


@dataclass
class TaskReport:
    task: str
    sessions: list[ReportSession]
    recommendation: dict[str, Any] | None
    flags: list[str]
    model: ModelInfo | None
    pairs: list[PairEvidence]
    metrics: list[MetricInfo]
    heatmap_metric: MetricInfo | None
    current: AppliedRow | None
    applied: list[AppliedRow]
    applied_total: int
    comparison: list[Comparison]
    recommended_evidence: PairEvidence | None  # the pair's own, or its nearest recorded one's
    current_evidence: PairEvidence | None
    traces: list[Trace] = field(default_factory=list)
    #: the distinct gains recorded at the recommended pair (empty: never recorded there)
    recommended_gains: tuple[Gains, ...] = ()
    #: the newest ``PREFERENCE_ROWS`` preferences of the task, newest first, and how many in all
    preferences: list[PreferenceLine] = field(default_factory=list)
    preferences_total: int = 0

    @property
    def confirmation(self) -> dict[str, Any] | None:
        """The recommendation's confirmation (``backend.recommendations.answer.confirmation``)."""
        r = self.recommendation
        return None if r is None else r.get("confirmation")

    @property
    def recommended_pair(self) -> tuple[float, float] | None:
        r = self.recommendation
        return None if r is None else (r["biceps_threshold"], r["triceps_threshold"])

    @property
    def current_pair(self) -> tuple[float, float] | None:
        return None if self.current is None else (self.current.biceps, self.current.triceps)


@dataclass(frozen=True)
class Author:
    """Who made the report: the signed-in user (``clinician``) or an API key."""

    name: str  # as the account shows it (a user's name, "API key <name>")
    clinician: bool  # a signed-in user, not a tool


@dataclass
class Report:
    patient_code: str
    generated_at: dt.datetime
    version: str
    device_side: str | None  # the patient's device, else the newest recording's side
    tasks: list[TaskReport]
    device_side_recorded: bool = False  # the side is the recordings', not entered on the patient
    device_serial: str | None = None
    author: Author | None = None


# --- the sources (change these when the numbers move) --------------------------------------------


def as_dict(obj: Any) -> dict[str, Any]:
    """A recommendation as a plain dict, whether a dict, a pydantic model or a dataclass."""
    if isinstance(obj, dict):
        return obj
    if hasattr(obj, "model_dump"):
        return obj.model_dump()
    if dataclasses.is_dataclass(obj) and not isinstance(obj, type):
        return dataclasses.asdict(obj)
    return dict(vars(obj))


def recommendations(patient: PatientRow, *, db: Session) -> dict[str, dict[str, Any]]:
    """Task -> the recommendation the API answers for it (``GET .../recommendations``)."""
    items = answer.recommendations(patient, db=db)
    return {(r := as_dict(Recommendation.model_validate(item)))["task"]: r for item in items}


def pair_metrics(episodes: Sequence[DataEpisode], *, db: Session) -> list[dict[str, Any]]:
    """The per-pair rows the summary answers (``GET .../summary``), for the task's episodes
    (range and SPARC read from the stored outcomes, as the summary does)."""
    return analysis.summary(episodes, outcomes=metrics_by_episode([e.id for e in episodes], db=db))


def metric_definitions(rows: Sequence[dict[str, Any]]) -> list[MetricInfo]:
    """Labels and directions of every metric the rows carry; unknown names are shown as named."""
    known = {m.name: m for m in SUMMARY_METRICS}
    names: list[str] = []
    for row in rows:
        for key in row:
            if key not in PAIR_KEYS and key not in names and _is_metric(row[key]):
                names.append(key)
    ordered = [m.name for m in SUMMARY_METRICS if m.name in names] + [
        n for n in names if n not in known
    ]
    return [known.get(n) or MetricInfo(n, n.replace("_", " ").capitalize()) for n in ordered]


# --- reading the rows generically -----------------------------------------------------------------


def _number(v: Any) -> float | None:
    if isinstance(v, bool) or not isinstance(v, int | float):
        return None
    return float(v) if math.isfinite(v) else None


def _is_metric(v: Any) -> bool:
    return v is None or _number(v) is not None or (isinstance(v, dict) and "mean" in v)


def value_of(v: Any) -> Value | None:
    """A metric field as a ``Value``: a number, or ``{"mean", "ci_low", "ci_high"}``."""
    if isinstance(v, dict) and "mean" in v:
        return Value(_number(v.get("mean")), _number(v.get("ci_low")), _number(v.get("ci_high")))
    if v is None:
        return Value(None)
    n = _number(v)
    return None if n is None else Value(n)


def evidence_of(rows: Iterable[dict[str, Any]]) -> list[PairEvidence]:
    """One entry per pair (of several gain groups at a pair, the one with the most episodes)."""
    best: dict[tuple[float, float], PairEvidence] = {}
    for row in rows:
        metrics = {
            k: val
            for k, v in row.items()
            if k not in PAIR_KEYS and (val := value_of(v)) is not None
        }
        e = PairEvidence(
            float(row["biceps_threshold"]),
            float(row["triceps_threshold"]),
            int(row.get("episodes") or 0),
            metrics,
        )
        if e.pair not in best or e.episodes > best[e.pair].episodes:
            best[e.pair] = e
    return [best[k] for k in sorted(best)]


def flags_of(rec: dict[str, Any]) -> list[str]:
    """The recommendation's flags as text: its ``messages`` (the flags in words) when it has
    them, else strings, or dicts with a code and/or message."""
    if rec.get("messages"):
        return [str(m) for m in rec["messages"]]
    out = []
    for f in rec.get("flags") or []:
        if isinstance(f, dict):
            text = " - ".join(str(f[k]) for k in ("code", "message") if f.get(k))
            out.append(text or str(f))
        else:
            out.append(str(f))
    return out


def nearest(
    pair: tuple[float, float], recorded: Iterable[tuple[float, float]]
) -> tuple[float, float] | None:
    pairs = sorted(recorded)
    if not pairs:
        return None
    return min(pairs, key=lambda p: math.hypot(p[0] - pair[0], p[1] - pair[1]))


def evidence_at(
    pair: tuple[float, float] | None, by_pair: dict[tuple[float, float], PairEvidence]
) -> PairEvidence | None:
    """The pair's evidence, or its nearest recorded pair's (``None`` when nothing is recorded)."""
    if pair is None:
        return None
    near = pair if pair in by_pair else nearest(pair, by_pair)
    return by_pair.get(near) if near is not None else None


# --- gathering --------------------------------------------------------------------------------------


def _name(actor: str | None, names: dict[str, str]) -> str:
    return "not recorded" if not actor else names.get(actor, actor)


def _sessions(
    patient: PatientRow, task: str, model: ModelRow | None, *, db: Session
) -> list[ReportSession]:
    rows = db.execute(
        select(
            EpisodeRow.id,
            EpisodeRow.session_id,
            EpisodeRow.biceps_gain,
            EpisodeRow.triceps_gain,
            SessionRow.recorded_at,
            SessionRow.created_at,
            SessionRow.device_side,
            SessionRow.notes,
        )
        .join(SessionRow, SessionRow.id == EpisodeRow.session_id)
        .where(EpisodeRow.patient_id == patient.id, EpisodeRow.task == task)
        .order_by(EpisodeRow.session_id, EpisodeRow.index)
    ).all()
    trained = (
        {e.get("episode_id") for e in model.dataset.get("episodes", [])}
        if model is not None
        else None
    )
    by_session: dict[int, list[Any]] = {}
    for ep_id, sid, b_gain, t_gain, recorded, created, side, notes in rows:
        entry = by_session.setdefault(sid, [recorded, created, 0, False, {}, side, notes])
        entry[2] += 1
        entry[4][(b_gain, t_gain)] = None  # a dict keeps the first-seen order
        if trained is not None and ep_id in trained:
            entry[3] = True
    out = [
        ReportSession(
            id=sid,
            date=recorded or created.date(),
            dated=recorded is not None,
            episodes=n,
            in_model=None if trained is None else hit,
            gains=tuple(gains),
            side=side,
            notes=notes.strip() if notes and notes.strip() else None,
        )
        for sid, (recorded, created, n, hit, gains, side, notes) in by_session.items()
    ]
    return sorted(out, key=lambda s: (s.date, s.id))


def _model_info(model: ModelRow, stale: bool) -> ModelInfo:
    training = (model.metrics or {}).get("training", {})
    return ModelInfo(
        id=model.id,
        scope=model.scope,
        created_at=model.created_at,
        dataset_sha256=model.dataset.get("sha256"),
        patient_data_sha256=model.dataset.get("patient_data_sha256"),
        n_episodes=model.dataset.get("n_episodes"),
        replicates=(model.config or {}).get("replicates"),
        steps=training.get("steps"),
        reward=(model.reward or {}).get("name"),
        artifact_sha256=model.artifact_sha256,
        stale=stale,
    )


def _period(group: Sequence[DataEpisode]) -> float | None:
    steps = [np.median(np.diff(e.time_s)) for e in group if e.time_s.size > 1]
    if not steps:
        return None
    p = float(np.median(steps))
    return p if math.isfinite(p) and p > 0 else None


def traces_of(
    episodes: Sequence[DataEpisode], wanted: Sequence[tuple[str, tuple[float, float]]]
) -> list[Trace]:
    """``(role, pair)`` -> the angle trace of the pair, or of its nearest recorded pair."""
    recorded = {e.pair for e in episodes}
    out = []
    for role, pair in wanted:
        shown = pair if pair in recorded else nearest(pair, recorded)
        if shown is None:
            continue
        group = [e for e in episodes if e.pair == shown]
        entry = max(analysis.traces(group, "step"), key=lambda t: t["episodes"])
        period = _period(group)
        steps = np.asarray(entry["step"], dtype=float)
        out.append(
            Trace(
                role=role,
                wanted=pair,
                biceps=shown[0],
                triceps=shown[1],
                episodes=len(group),
                x=steps * period if period else steps,
                x_unit="s" if period else "step",
                period_s=period,
                mean=np.asarray(entry["angle"]["mean"], dtype=float),
                lo=np.asarray(entry["angle"]["lo"], dtype=float),
                hi=np.asarray(entry["angle"]["hi"], dtype=float),
            )
        )
    return out


def gains_at(
    episodes: Sequence[DataEpisode], pair: tuple[float, float] | None
) -> tuple[Gains, ...]:
    """The distinct (biceps, triceps) gains of the episodes recorded at ``pair``, in order."""
    found = {(e.biceps_gain, e.triceps_gain): None for e in episodes if e.pair == pair}
    return tuple(found)


def author_of(actor: str | None, *, db: Session) -> Author | None:
    """``user:3`` / ``key:2`` (``Principal.actor``) as the report's author, named as the
    account shows it (``actor_names``)."""
    if not actor:
        return None
    name = actor_names([actor], db=db).get(actor, actor)
    return Author(name=name, clinician=actor.startswith("user:"))


def collect(
    patient: PatientRow,
    *,
    db: Session,
    task: str | None = None,
    all_traces: bool = False,
    now: dt.datetime | None = None,
    actor: str | None = None,
) -> Report:
    """The report of ``patient``: one ``TaskReport`` per task (or only ``task``), made by
    ``actor`` (``Principal.actor`` of the caller: the clinician signed in).

    Traces: of the recommended and the current pair (``all_traces``: of every recorded pair).
    """
    tasks = sessions.resolve_tasks(patient, task, db=db)
    recs = recommendations(patient, db=db)
    models: dict[int, tuple[ModelRow, ModelInfo]] = {}
    applied_by_task: dict[str, tuple[list[AppliedSettingRow], int]] = {
        t: get_all_applied(patient, db=db, task=t, limit=APPLIED_ROWS) for t in tasks
    }
    names = actor_names((a.applied_by for rows, _ in applied_by_task.values() for a in rows), db=db)
    out = []
    for t in tasks:
        rec = recs.get(t)
        model = None
        if rec is not None and rec.get("model_id") is not None:  # a recommendation needs no model
            mid = rec["model_id"]
            if mid not in models:
                m = registry.get_model(mid, db=db)
                models[mid] = (m, _model_info(m, bool(rec.get("stale"))))
            model = models[mid]
        episodes = sessions.load_episodes(patient, db=db, task=t)
        rows = pair_metrics(episodes, db=db)
        set_scores(rows, answer.pair_scores(patient, t, db=db))
        pairs = evidence_of(rows)
        infos = metric_definitions(rows)
        by_pair = {p.pair: p for p in pairs}
        applied_rows, applied_total = applied_by_task[t]
        applied = [
            AppliedRow(
                a.created_at,
                a.biceps_threshold,
                a.triceps_threshold,
                a.source,
                _name(a.applied_by, names),
                a.model_id,
            )
            for a in applied_rows
        ]
        current = applied[0] if applied else None
        said, said_total = list_preferences(patient, db=db, task=t, limit=PREFERENCE_ROWS)
        preferences = [
            PreferenceLine(
                p.created_at if p.created_at.tzinfo else p.created_at.replace(tzinfo=dt.UTC),
                (p.better_biceps, p.better_triceps),
                (p.worse_biceps, p.worse_triceps),
                p.same,
                p.note,
                p.created_by_name or "not recorded",
                p.id,
            )
            for p in said
        ]

        rec_pair = None if rec is None else (rec["biceps_threshold"], rec["triceps_threshold"])
        cur_pair = None if current is None else (current.biceps, current.triceps)
        rec_ev, cur_ev = evidence_at(rec_pair, by_pair), evidence_at(cur_pair, by_pair)
        comparison = [
            Comparison(
                info,
                cur_ev.metrics.get(info.name) if cur_ev else None,
                rec_ev.metrics.get(info.name) if rec_ev else None,
            )
            for info in infos
        ]
        wanted = [(role, p) for role, p in (("recommended", rec_pair), ("current", cur_pair)) if p]
        if all_traces:
            wanted += [("recorded", p.pair) for p in pairs if p.pair not in (rec_pair, cur_pair)]
        heat = next((i for i in infos if i.name == HEATMAP_METRIC), infos[0] if infos else None)
        out.append(
            TaskReport(
                task=t,
                sessions=_sessions(patient, t, model[0] if model else None, db=db),
                recommendation=rec,
                flags=flags_of(rec) if rec else [],
                model=model[1] if model else None,
                pairs=pairs,
                metrics=infos,
                heatmap_metric=heat,
                current=current,
                applied=applied,
                applied_total=applied_total,
                comparison=comparison,
                recommended_evidence=rec_ev,
                current_evidence=cur_ev,
                traces=traces_of(episodes, wanted),
                recommended_gains=gains_at(episodes, rec_pair),
                preferences=preferences,
                preferences_total=said_total,
            )
        )
    side = patient.device_side or db.scalar(
        select(SessionRow.device_side)
        .where(SessionRow.patient_id == patient.id, SessionRow.device_side.is_not(None))
        .order_by(SessionRow.created_at.desc(), SessionRow.id.desc())
        .limit(1)
    )
    return Report(
        patient_code=patient.code,
        generated_at=now or utcnow(),
        version=__version__,
        device_side=side,
        tasks=out,
        device_side_recorded=patient.device_side is None and side is not None,
        device_serial=patient.device_serial,
        author=author_of(actor, db=db),
    )
