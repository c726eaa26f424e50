"""Outcomes per threshold pair (JSON or CSV) and clinicians' ratings of episodes and pairs."""

from __future__ import annotations

from typing import Annotated, Any, Literal

from fastapi import APIRouter, Query, Request, Response, status

from backend import sessions
from backend.api.analysis import TaskQuery
from backend.api.deps import EpisodeDep, PageDep, PatientDep, SessionDep
from backend.api.responses import FastJSON, csv_response, download_responses, errors
from backend.outcomes import queries, service
from backend.recommendations import answer as recommendation_answer
from backend.schemas import EpisodeRatingCreate, Outcomes, Page, PairRatingCreate, RatingOut

router = APIRouter(tags=["outcomes"])


#: both rating routes: 201 with the stored rating
_RATING_CREATED: dict[str, Any] = {
    "status_code": status.HTTP_201_CREATED,
    "response_model": RatingOut,
    "responses": errors(404, 422),
}


def _rater(request: Request) -> dict[str, str | None]:
    principal = getattr(request.state, "principal", None)
    return {
        "rated_by": getattr(principal, "actor", None),
        "rated_by_name": getattr(principal, "name", None),
    }


@router.get(
    "/patients/{patient_id}/outcomes",
    response_model=Outcomes,
    response_class=FastJSON,
    responses=download_responses("text/csv", "JSON, or CSV with format=csv"),
)
def get_outcomes(
    patient: PatientDep,
    db: SessionDep,
    task: TaskQuery = None,
    format: Annotated[Literal["json", "csv"], Query(description="json (default) or csv")] = "json",
) -> Response:
    """Per threshold pair and gains: each outcome metric's mean and 95% t-interval across
    the pair's episodes (per direction where it applies), the clinicians' ratings, and the
    pair's score under the patient's objective for the task (mean and 95% t-interval of its
    trainable episodes' scores: what the recommendation ranks, before it smooths across
    pairs; null for a pair without trainable episodes)."""
    task = sessions.resolve_task(patient, task, db=db)
    answer = recommendation_answer.outcomes_with_scores(patient, task, db=db)
    if format == "csv":
        return csv_response(queries.outcomes_csv(answer), f"outcomes-{task}")
    return FastJSON(answer)


@router.post("/episodes/{episode_id}/ratings", **_RATING_CREATED)
def rate_episode(
    episode: EpisodeDep, body: EpisodeRatingCreate, request: Request, db: SessionDep
) -> RatingOut:
    """Rate one episode, 1 to 5: did it do what you wanted?"""
    row = service.rate_episode(episode, body.rating, body.note, db=db, **_rater(request))
    return RatingOut.model_validate(row)


@router.post("/patients/{patient_id}/ratings", **_RATING_CREATED)
def rate_pair(
    patient: PatientDep, body: PairRatingCreate, request: Request, db: SessionDep
) -> RatingOut:
    """Rate a recorded threshold pair of a task as a whole, 1 to 5."""
    task = sessions.resolve_task(patient, body.task.strip(), db=db)
    row = service.rate_pair(
        patient,
        task,
        body.biceps_threshold,
        body.triceps_threshold,
        body.rating,
        body.note,
        db=db,
        **_rater(request),
    )
    return RatingOut.model_validate(row)


@router.get(
    "/patients/{patient_id}/ratings", response_model=Page[RatingOut], responses=errors(404, 422)
)
def list_ratings(
    patient: PatientDep, db: SessionDep, page: PageDep, task: TaskQuery = None
) -> Page[RatingOut]:
    """A patient's ratings of episodes and pairs, newest first: who rated, when, and the note."""
    rows, total = queries.list_ratings(
        patient, db=db, task=task, limit=page.limit, offset=page.offset
    )
    return Page(items=[RatingOut.model_validate(r) for r in rows], total=total)
