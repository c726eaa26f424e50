"""The model registry, recommendations, the dynamic threshold policy, and applied settings."""

from __future__ import annotations

from collections.abc import Sequence
from typing import TYPE_CHECKING, Annotated, Any

import numpy as np
from fastapi import APIRouter, Query, Request, Response, status
from sqlalchemy.orm import Session

from backend.api.deps import ModelDep, PageDep, PatientDep, SessionDep
from backend.api.responses import download, download_responses, errors, from_row
from backend.auth.principal import actor_names
from backend.db import AppliedSettingRow, ModelRow
from backend.errors import ApiError
from backend.lru import LRU
from backend.recommendations import answer, applied
from backend.schemas import (
    AppliedCreate,
    AppliedOut,
    Dynamic,
    ModelOut,
    Page,
    PolicyLimits,
    PolicyOut,
    PolicyRequest,
    Recommendation,
    Recommendations,
)
from backend.training import registry
from models.policy import hold_thresholds

if TYPE_CHECKING:
    from models.train import TrainedModel  # torch: imported when a policy is first asked for

router = APIRouter(tags=["models"])
recommendations_router = APIRouter(tags=["recommendations"])
policy_router = APIRouter(tags=["policy"])
applied_router = APIRouter(tags=["applied"])


def model_out(m: ModelRow, *, db: Session) -> ModelOut:
    """The registry row as answered, saying whether its data changed since."""
    return from_row(ModelOut, m, stale=registry.is_stale(m, db=db))


@router.get(
    "/patients/{patient_id}/models", response_model=Page[ModelOut], responses=errors(404, 422)
)
def list_models(patient: PatientDep, db: SessionDep, page: PageDep) -> Page[ModelOut]:
    """A patient's trained models, newest first, each saying whether its data changed since."""
    rows, total = registry.get_all_models(patient, db=db, limit=page.limit, offset=page.offset)
    return Page(items=[model_out(m, db=db) for m in rows], total=total)


@router.get("/models/{model_id}", response_model=ModelOut, responses=errors(404, 422))
def get_model(model: ModelDep, db: SessionDep) -> ModelOut:
    """One model: config, reward, dataset fingerprint, metrics, evaluation, recommendation."""
    return model_out(model, db=db)


@router.get(
    "/models/{model_id}/download",
    response_class=Response,
    responses=download_responses("application/octet-stream", "the model artifact"),
)
def download_model(model: ModelDep) -> Response:
    """The artifact: a JSON manifest and safetensors weights (``models.train.TrainedModel.from_bytes``)."""
    return download(
        model.artifact,
        f"exotune-model-{model.id}",
        "bin",
        "application/octet-stream",
        sha256=model.artifact_sha256,
    )


@recommendations_router.get(
    "/patients/{patient_id}/recommendations",
    response_model=Recommendations,
    responses=errors(404, 422),
)
def get_recommendations(
    patient: PatientDep, db: SessionDep, task: Annotated[str | None, Query(max_length=64)] = None
) -> Recommendations:
    """Per task: the recommended pair with its uncertainty, expected outcomes and evaluation."""
    items = answer.recommendations(patient, db=db, task=task)
    return Recommendations(items=[Recommendation.model_validate(r) for r in items])


_LOADED: LRU[TrainedModel] = LRU(16)


def _loaded(model: ModelRow) -> TrainedModel:
    """The model's weights, loaded once per artifact (by content hash) and kept for the next call."""
    trained = _LOADED.get(model.artifact_sha256)
    if trained is None:
        from models.train import TrainedModel

        trained = TrainedModel.from_bytes(model.artifact)
        _LOADED.put(model.artifact_sha256, trained)
    return trained


@policy_router.post(
    "/models/{model_id}/policy", response_model=PolicyOut, responses=errors(404, 422)
)
def policy(model: ModelDep, body: PolicyRequest) -> PolicyOut:
    """Thresholds a device would set along the states given (``dt_s`` apart).

    The policy's own answer per state is ``th_i(s) = argmax_a Q_i(s, a)`` in the
    trained range (``raw_thresholds``); ``thresholds`` holds it as a device and a
    person can follow: a change at most every ``min_dwell_s`` seconds, by at most
    ``max_step`` units per threshold (``models.policy.hold_thresholds``).
    ``min_dwell_s: 0, max_step: null`` gives the raw answer in ``thresholds`` too.
    ``offered`` and ``dynamic``: the guard's verdict for the task (``models.guard.decide``);
    the policy answers whether or not it is offered, for research use.
    ``schedule_thresholds``: the change the guard valued, along the same states.
    """
    if body.task is not None and body.task not in model.tasks:
        raise ApiError(
            422,
            "invalid",
            f"model {model.id} was trained on {', '.join(model.tasks)}, not {body.task!r}",
            column="task",
        )
    trained = _loaded(model)
    raw = trained.policy(np.asarray(body.states, dtype=np.float64), task=body.task)
    rng = trained.manifest["trained_range"]
    held = _held(raw, body, rng)
    dynamic = registry.dynamic_of(model, body.task or model.task or "")
    return PolicyOut(
        offered=bool(dynamic and dynamic["offered"]),
        dynamic=Dynamic.model_validate(dynamic) if dynamic else None,
        schedule_thresholds=_schedule_along(dynamic, len(body.states), body),
        thresholds=[(float(b), float(t)) for b, t in held],
        raw_thresholds=[(float(b), float(t)) for b, t in raw],
        changes=int(np.any(held[1:] != held[:-1], axis=1).sum()),
        limits=PolicyLimits(dt_s=body.dt_s, min_dwell_s=body.min_dwell_s, max_step=body.max_step),
        trained_range=rng,
    )


def _schedule_along(
    dynamic: dict[str, Any] | None, n: int, body: PolicyRequest
) -> list[tuple[float, float]] | None:
    """The guard's schedule (``[{from_s, pair}, ...]``) at the ``n`` states' times, held by
    the request's limits as the policy's answer is."""
    schedule = (dynamic or {}).get("schedule")
    if not schedule:
        return None
    t = np.arange(n) * body.dt_s
    raw = np.empty((n, 2))
    for step in sorted(schedule, key=lambda s: s["from_s"]):
        raw[t >= float(step["from_s"]) - 1e-9] = step["pair"]
    raw[t < float(min(s["from_s"] for s in schedule)) - 1e-9] = schedule[0]["pair"]
    return [(float(b), float(th)) for b, th in _held(raw, body, None)]


def _held(raw: np.ndarray, body: PolicyRequest, trained_range: Any) -> np.ndarray:
    """``raw`` pairs held by the request's device limits (``models.policy.hold_thresholds``)."""
    return hold_thresholds(
        raw,
        dt_s=body.dt_s,
        min_dwell_s=body.min_dwell_s,
        max_step=body.max_step,
        trained_range=trained_range,
    )


@applied_router.post(
    "/patients/{patient_id}/applied",
    status_code=status.HTTP_201_CREATED,
    response_model=AppliedOut,
    responses=errors(404, 422),
)
def record_applied(
    patient: PatientDep, body: AppliedCreate, request: Request, db: SessionDep
) -> AppliedOut:
    """Record which pair the clinician set on the device, and where it came from."""
    principal = getattr(request.state, "principal", None)
    row = applied.record_applied(
        patient, db=db, **body.model_dump(), applied_by=getattr(principal, "actor", None)
    )
    return applied_out([row], db=db)[0]


def applied_out(rows: Sequence[AppliedSettingRow], *, db: Session) -> list[AppliedOut]:
    """Applied settings as the API answers them: with the display name of who applied each."""
    names = actor_names((r.applied_by for r in rows), db=db)
    return [
        AppliedOut.model_validate(r).model_copy(
            update={"applied_by_name": names.get(r.applied_by or "", r.applied_by)}
        )
        for r in rows
    ]


@applied_router.get(
    "/patients/{patient_id}/applied", response_model=Page[AppliedOut], responses=errors(404, 422)
)
def list_applied(
    patient: PatientDep,
    db: SessionDep,
    page: PageDep,
    task: Annotated[str | None, Query(max_length=64)] = None,
) -> Page[AppliedOut]:
    """What was set on the device, newest first."""
    rows, total = applied.get_all_applied(
        patient, db=db, task=task, limit=page.limit, offset=page.offset
    )
    return Page(items=applied_out(rows, db=db), total=total)
