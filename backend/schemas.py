"""Request and response shapes of the REST API (``api.md``)."""

from __future__ import annotations

import datetime as dt
from typing import Generic, Literal, TypeVar

from pydantic import BaseModel, ConfigDict, Field, field_validator

T = TypeVar("T")


class Page(BaseModel, Generic[T]):
    items: list[T]
    total: int


class Health(BaseModel):
    status: Literal["ok"]
    version: str
    database: str


class PatientCreate(BaseModel):
    model_config = ConfigDict(extra="forbid")

    code: str = Field(
        min_length=1, max_length=64, description="Pseudonymous patient code; never a name"
    )
    notes: str | None = Field(None, max_length=10_000)

    @field_validator("code")
    @classmethod
    def _strip(cls, v: str) -> str:
        v = v.strip()
        if not v:
            raise ValueError("code must not be blank")
        return v


class PatientUpdate(BaseModel):
    model_config = ConfigDict(extra="forbid")

    code: str | None = Field(None, min_length=1, max_length=64)
    notes: str | None = Field(None, max_length=10_000)


class PatientOut(BaseModel):
    id: int
    code: str
    notes: str | None
    created_at: dt.datetime
    updated_at: dt.datetime
    sessions: int = 0
    episodes: int = 0
    tasks: list[str] = []


class Warning_(BaseModel):
    code: str
    message: str
    row: int | None = None
    column: str | None = None


class EpisodeOut(BaseModel):
    model_config = ConfigDict(from_attributes=True)

    id: int
    index: int
    task: str
    biceps_threshold: float
    triceps_threshold: float
    biceps_gain: float | None
    triceps_gain: float | None
    samples: int
    duration_s: float
    sample_rate_hz: float | None
    first_row: int | None
    flags: list[str]


class SessionOut(BaseModel):
    model_config = ConfigDict(from_attributes=True)

    id: int
    patient_id: int
    task: str | None
    recorded_at: dt.date | None
    device_side: Literal["left", "right"] | None
    file_name: str | None
    file_size: int
    sha256: str
    format: str
    warnings: list[Warning_]
    notes: str | None
    created_at: dt.datetime
    episodes: list[EpisodeOut]


class DuplicateUpload(BaseModel):
    duplicate: Literal[True]
    session: SessionOut


class Samples(BaseModel):
    time_s: list[float]
    angle_deg: list[float]
    biceps_effort: list[float]
    triceps_effort: list[float]


class Band(BaseModel):
    mean: list[float | None]
    lo: list[float | None]
    hi: list[float | None]
    n: list[int]


class PairTrace(BaseModel):
    biceps_threshold: float
    triceps_threshold: float
    biceps_gain: float | None
    triceps_gain: float | None
    episodes: int
    step: list[float]
    angle: Band
    biceps: Band
    triceps: Band


class Traces(BaseModel):
    task: str
    align: Literal["step", "normalized"]
    pairs: list[PairTrace]


class PairSummary(BaseModel):
    biceps_threshold: float
    triceps_threshold: float
    biceps_gain: float | None
    triceps_gain: float | None
    episodes: int
    biceps_mean: float | None
    triceps_mean: float | None
    range_of_motion_deg: float | None
    moving_share: float | None
    smoothness_sparc: float | None
    paper_reward_mean: float | None


class Summary(BaseModel):
    task: str
    reward: dict
    pairs: list[PairSummary]


class TaskList(BaseModel):
    tasks: list[str]
