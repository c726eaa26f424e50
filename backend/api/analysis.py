"""Evidence per threshold pair: traces with 95% bands, and per-pair summaries."""

from __future__ import annotations

import hashlib
import re
from typing import Annotated, Literal

import orjson
from fastapi import APIRouter, Query, Response

from backend import analysis, sessions
from backend.api.deps import PatientDep, SessionDep
from backend.api.responses import FastJSON, csv_response, errors
from backend.errors import ApiError
from backend.lru import LRU
from backend.outcomes.queries import metrics_by_episode
from backend.report import tables
from backend.schemas import Summary, TaskList, Traces
from models.rewards import DEFAULT_C

router = APIRouter(tags=["analysis"])

_PAIR = re.compile(r"^\s*(\d+(?:\.\d+)?)\s*-\s*(\d+(?:\.\d+)?)\s*$")

TaskQuery = Annotated[
    str | None,
    Query(max_length=64, description="task label; optional when the patient has one task"),
]


def parse_pairs(text: str | None) -> set[tuple[float, float]] | None:
    """``"20-25,30-30"`` -> {(20, 25), (30, 30)}; 422 naming the bad item."""
    if not text:
        return None
    out = set()
    for item in text.split(","):
        m = _PAIR.match(item)
        if not m:
            raise ApiError(
                422, "invalid", f"pairs: {item!r} is not biceps-triceps, e.g. 20-25", column="pairs"
            )
        out.add((float(m.group(1)), float(m.group(2))))
    return out


@router.get("/patients/{patient_id}/tasks", response_model=TaskList, responses=errors(404, 422))
def list_tasks(patient: PatientDep, db: SessionDep) -> TaskList:
    """The task labels among a patient's episodes."""
    return TaskList(tasks=sessions.patient_tasks(patient, db=db))


#: Rendered traces answers by what they are computed from (the episodes' keys, the
#: alignment and the resolution): the same selection asked again, by this view or
#: another, is not recomputed. Stored samples never change and ids are never reused,
#: so new data is a new key. A 49-pair answer at full resolution is about 3 MB.
_TRACES: LRU[bytes] = LRU(16)


@router.get(
    "/patients/{patient_id}/traces",
    response_model=Traces,
    response_class=FastJSON,
    responses=errors(404, 422),
)
def get_traces(
    patient: PatientDep,
    db: SessionDep,
    task: TaskQuery = None,
    pairs: Annotated[
        str | None,
        Query(max_length=2000, description="e.g. 20-25,30-30; default all pairs of the task"),
    ] = None,
    align: Literal["step", "normalized"] = "step",
    points: Annotated[
        int | None,
        Query(
            ge=2,
            le=100_000,
            description="at most this many points per pair: consecutive steps binned "
            "(mean of the means, envelope of the 95% intervals); default every step",
        ),
    ] = None,
) -> Response:
    """Mean and 95% t-interval of angle and efforts per step, per threshold pair of a task."""
    task = sessions.resolve_task(patient, task, db=db)
    selected = parse_pairs(pairs)
    keys = sessions.episode_keys(patient, db=db, task=task, pairs=selected)
    key = (task, align, points, tuple(keys))  # the task: the answer names it
    body = _TRACES.get(key)
    if body is not None:
        return Response(body, media_type=FastJSON.media_type)
    episodes = sessions.load_episodes(patient, db=db, task=task, pairs=selected)
    answer = FastJSON(
        {"task": task, "align": align, "pairs": analysis.traces(episodes, align, points=points)}
    )
    if [sessions.episode_key(e) for e in episodes] == keys:  # else an upload came in between
        _TRACES.put(key, bytes(answer.body))
    return answer


#: Per-pair summaries by what they are computed from (see get_summary).
_SUMMARIES: LRU[list[dict]] = LRU(32)
_SORTED = orjson.OPT_SORT_KEYS | orjson.OPT_NON_STR_KEYS


@router.get(
    "/patients/{patient_id}/summary",
    response_model=Summary,
    response_class=FastJSON,
    responses={200: {"content": {"text/csv": {}}}, **errors(404, 422)},
)
def get_summary(
    patient: PatientDep,
    db: SessionDep,
    task: TaskQuery = None,
    c: Annotated[
        float, Query(gt=0, le=1000, description="reward constant c (effort units)")
    ] = DEFAULT_C,
    format: Annotated[
        Literal["json", "csv"], Query(description="csv: one row per pair, spreadsheet-safe")
    ] = "json",
) -> Response:
    """Per threshold pair: mean efforts, range of motion, moving share, smoothness, paper reward."""
    task = sessions.resolve_task(patient, task, db=db)
    keys = sessions.episode_keys(patient, db=db, task=task)
    stored = metrics_by_episode([k[0] for k in keys], db=db)
    # The episodes' keys and their stored outcome metrics (which a refresh may change) say
    # what the summary is computed from.
    key = (c, tuple(keys), hashlib.sha256(orjson.dumps(stored, option=_SORTED)).digest())
    pairs = _SUMMARIES.get(key)
    if pairs is None:
        episodes = sessions.load_episodes(patient, db=db, task=task)
        if [sessions.episode_key(e) for e in episodes] == keys:
            pairs = analysis.summary(episodes, c, stored)
            _SUMMARIES.put(key, pairs)
        else:  # an upload came in between
            pairs = analysis.summary(
                episodes, c, metrics_by_episode([e.id for e in episodes], db=db)
            )
    if format == "csv":
        return csv_response(tables.summary_csv(task, pairs), f"summary-{task}")
    return FastJSON({"task": task, "reward": {"name": "paper", "params": {"c": c}}, "pairs": pairs})
