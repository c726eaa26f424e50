"""Request and response shapes of the REST API (``docs/design/api.md``)."""

from __future__ import annotations

import datetime as dt
from typing import Annotated, Any, Generic, Literal, TypeVar

from pydantic import AfterValidator, BaseModel, ConfigDict, Field, ValidationInfo, field_validator

from backend.ingest.types import Problem
from backend.labels import MAX_SERIAL, SERIAL_PATTERN, check_code, check_serial, check_task
from models.config import config_schema
from models.objective import WEIGHT_MAX
from models.policy import DEFAULT_DT_S, DEFAULT_MAX_STEP, DEFAULT_MIN_DWELL_S

T = TypeVar("T")
#: Ids are 32-bit integers in the database: a larger one is invalid input (422), not a 500.
MAX_ID = 2**31 - 1

#: A patient code: printable, stripped, not blank, in NFC (``backend.labels``).
PatientCode = Annotated[
    str,
    Field(
        min_length=1,
        max_length=64,
        description=(
            "Pseudonymous patient code; never a name. Printable text, stored stripped and in "
            "Unicode NFC (at most 64 characters after normalisation)"
        ),
    ),
    AfterValidator(check_code),
]
#: A device serial number as printed on the device (``backend.labels.check_serial``).
DeviceSerial = Annotated[
    str,
    Field(
        # stated here, checked by check_serial (its messages say what is wrong)
        json_schema_extra={"minLength": 1, "maxLength": MAX_SERIAL, "pattern": SERIAL_PATTERN},
        description=(
            "Serial number of the patient's MyoPro, as printed on it: ASCII letters and digits, "
            "with spaces, dots, slashes or hyphens between them"
        ),
    ),
    AfterValidator(check_serial),
]
#: The arm the patient's MyoPro is fitted to (a session's: the side its recording gave).
DeviceSide = Literal["left", "right"]
#: A task label: printable, stripped, not beginning with a formula character.
TaskLabel = Annotated[str, Field(min_length=1, max_length=64), AfterValidator(check_task)]


class Page(BaseModel, Generic[T]):
    items: list[T]
    total: int


class Health(BaseModel):
    status: Literal["ok", "degraded"] = Field(
        description="degraded: the database can be read but not written (see reason)"
    )
    version: str
    database: str
    reason: str | None = Field(
        None, description="why degraded, e.g. 'the database cannot be written: disk full'"
    )


class PatientCreate(BaseModel):
    model_config = ConfigDict(extra="forbid")

    code: PatientCode
    notes: str | None = Field(None, max_length=10_000)


class PatientUpdate(BaseModel):
    model_config = ConfigDict(extra="forbid")

    code: PatientCode | None = None
    notes: str | None = Field(None, max_length=10_000)
    device_side: DeviceSide | None = Field(
        None, description="the arm the patient's MyoPro is fitted to; null clears it"
    )
    device_serial: DeviceSerial | None = Field(
        None, description="the MyoPro's serial number; null clears it"
    )


class PatientOut(BaseModel):
    model_config = ConfigDict(from_attributes=True)

    id: int
    code: str
    notes: str | None
    device_side: DeviceSide | None = None
    device_serial: str | None = None
    created_at: dt.datetime
    updated_at: dt.datetime
    sessions: int = 0
    episodes: int = 0
    tasks: list[str] = []


class EpisodeOutcomesOut(BaseModel):
    """An episode's stored outcome metrics (``GET /patients/{id}/outcomes`` lists the metrics)."""

    model_config = ConfigDict(from_attributes=True)

    outcomes_version: int
    metrics: dict[str, float | None]
    flexion: dict[str, float | None]
    extension: dict[str, float | None]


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
    outcomes: EpisodeOutcomesOut | None = Field(
        None, validation_alias="outcome", description="what the episode did (null: not computed)"
    )


class SessionOut(BaseModel):
    model_config = ConfigDict(from_attributes=True)

    id: int
    patient_id: int
    task: str | None
    recorded_at: dt.date | None
    device_side: DeviceSide | None
    file_name: str | None
    file_size: int
    sha256: str
    format: str
    warnings: list[Problem]
    notes: str | None
    created_at: dt.datetime
    episodes: list[EpisodeOut]


class DuplicateUpload(BaseModel):
    """An upload the patient already has: nothing was stored; ``session`` is the one it has."""

    duplicate: Literal[True]
    same: Literal["file", "recording"] = Field(
        description="file: the same bytes; recording: another file of the same recording "
        "(the same episodes: task, thresholds, gains and samples, whatever the delimiter, "
        "quoting, line ends, column order and names or number formatting)"
    )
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
    steps: int = Field(description="steps at full resolution (more than len(step) when binned)")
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


class Formats(BaseModel):
    columns: dict[str, list[str]] = Field(
        description="canonical field -> the column names it accepts, matched without case, "
        "spaces, underscores or quotes"
    )
    required: list[str] = Field(description="the fields every file with a header must have")


# --- training jobs, models, recommendations ------------------------------------------------


class TrainRequest(BaseModel):
    model_config = ConfigDict(extra="forbid")

    scope: Annotated[TaskLabel, Field(description='a task, "combined" or "all"')]
    config: dict[str, Any] = Field(
        default_factory=dict,
        description='MQF config overrides, e.g. {"gamma": 0}',
        json_schema_extra=config_schema(),
    )
    sessions: list[Annotated[int, Field(ge=1, le=MAX_ID)]] | None = Field(
        None, max_length=10_000, description="train on these sessions only"
    )
    since: dt.date | None = Field(
        None, description="train on sessions recorded on or after this date"
    )


class JobOut(BaseModel):
    model_config = ConfigDict(from_attributes=True)

    id: int
    patient_id: int
    scope: str
    task: str | None
    status: Literal["queued", "running", "succeeded", "failed", "cancelled"]
    progress: float
    steps_done: int
    max_steps: int | None
    metrics: dict[str, Any]
    error: str | None
    config: dict[str, Any]
    cancel_requested: bool
    attempts: int
    worker: str | None = Field(description="host:pid of the worker that ran it last")
    requested_by: str | None = Field(description="who asked: user:<id>, key:<id>, cli, ...")
    requested_by_name: str | None = Field(
        None, description="the user's name or 'API key <name>'; other requesters as recorded"
    )
    model_id: int | None
    created_at: dt.datetime
    started_at: dt.datetime | None
    heartbeat_at: dt.datetime | None
    finished_at: dt.datetime | None


class JobRef(BaseModel):
    model_config = ConfigDict(from_attributes=True)

    id: int
    scope: str
    status: str


class JobsCreated(BaseModel):
    jobs: list[JobRef]


class ModelOut(BaseModel):
    model_config = ConfigDict(from_attributes=True)

    id: int
    patient_id: int
    job_id: int | None
    task: str | None = Field(description="null for the combined model")
    tasks: list[str]
    scope: str
    created_at: dt.datetime
    config: dict[str, Any]
    reward: dict[str, Any]
    dataset: dict[str, Any]
    metrics: dict[str, Any]
    evaluation: dict[str, Any]
    recommendation: dict[str, Any]
    versions: dict[str, Any]
    artifact_sha256: str
    stale: bool


class Support(BaseModel):
    """Mirrors ``models.recommendation.Support``."""

    model_config = ConfigDict(from_attributes=True)

    nearest_recorded: list[float] | None
    episodes_there: int
    episodes_at_nearest: int | None = None
    distance: float | None = None
    never_recorded: bool


class Alternative(BaseModel):
    """Mirrors ``models.recommendation.Alternative`` (without its support)."""

    model_config = ConfigDict(from_attributes=True)

    biceps_threshold: float
    triceps_threshold: float
    value: float | None
    score: Interval | None = Field(
        None, description="the alternative's expected score with its 95% interval"
    )


class Interval(BaseModel):
    """An estimate with its 95% interval: every interval the API answers has this shape
    (``null`` where it cannot be computed, e.g. a t-interval below two episodes)."""

    mean: float | None
    ci_low: float | None
    ci_high: float | None


class BestRecorded(BaseModel):
    biceps_threshold: float
    triceps_threshold: float
    episodes: int
    score: Interval


class Confirmation(BaseModel):
    status: Literal["confirmed", "to_confirm"]
    episodes: int
    needed: int
    message: str
    best_recorded: BestRecorded | None


class Dynamic(BaseModel):
    """The guard's verdict on changing thresholds during the task (``models.guard.decide``),
    from the newest model trained for the task (docs/adr/0027)."""

    offered: bool = Field(
        description=(
            "true only when the lower end of the 95% interval of the gain over holding "
            "`held_pair` is above zero, on the clinical reward (`gain`) and on the score the "
            "pairs are ranked by (`objective_gain`); false: hold the pair"
        )
    )
    gain: Interval | None = Field(
        description=(
            "the best in-support change's gain over holding `held_pair`, in mean clinical "
            "reward per step, with its 95% interval (valued on episodes it was not chosen "
            "on); null when too few episodes were recorded to value a change"
        )
    )
    objective_gain: Interval | None = Field(
        None,
        description=(
            "the same change's gain over holding `held_pair` on the task's objective (the "
            "score the pairs are ranked by, each 10 s of an episode scored from its outcomes), "
            "with its 95% interval, on the same episodes as `gain`; null when not valued on "
            "it (a model trained before ADR 0029)"
        ),
    )
    reason: str = Field(description="the verdict in one sentence")
    model_id: int = Field(description="the trained model whose guard gave the verdict")
    held_pair: list[float] = Field(
        min_length=2,
        max_length=2,
        description="[biceps, triceps]: the pair the change was valued against",
    )
    schedule: list[dict[str, Any]] | None = Field(
        None,
        description=(
            "the change valued: [{from_s, pair: [biceps, triceps]}, ...], the pair to set "
            "from each time (s from the start of the task), stepped by the device's limits"
        ),
    )
    episode_most_different: int | None = Field(
        None,
        description=(
            "the recorded episode (its id) at the schedule's pair furthest from `held_pair`: "
            "where the change would differ most"
        ),
    )


class Recommendation(BaseModel):
    """Mirrors ``backend.training.registry.ModelRecommendation`` (``models.recommendation.Recommendation``
    plus the model's id, scope, creation time and staleness; None when no model covers the
    task). From the estimator (``estimator: "surrogate"``) or, for a legacy model, its Q."""

    model_config = ConfigDict(from_attributes=True)

    task: str
    biceps_threshold: float
    triceps_threshold: float
    confidence: float | None
    support: Support
    alternatives: list[Alternative]
    value: float | None
    definitions: dict[str, str | None]
    evaluation: dict[str, Any]
    estimator: str = "mqf"
    objective: dict[str, Any] | None = None
    score: Interval | None = None
    p_best: float | None = None
    delta: float | None = None
    flags: list[str] = []
    messages: list[str] = []
    gap: Interval | None = None
    runner_up: list[float] | None = None
    predicted: dict[str, Any] | None = None
    current: dict[str, Any] | None = None
    fqe: dict[str, Any] | None = None
    n_episodes: int | None = None
    method: str | None = None
    confirmation: Confirmation | None = Field(
        None,
        description=(
            "whether the pair can be set as it is (recorded at least `needed` times) or must "
            "be recorded first ('to_confirm'), with the best recorded pair beside it"
        ),
    )
    model_id: int | None
    model_scope: str | None
    created_at: dt.datetime
    stale: bool | None
    dynamic: Dynamic | None = Field(
        None,
        description=(
            "whether changing thresholds during the task is offered instead of holding one "
            "pair, from the newest model trained for the task; null when none has been"
        ),
    )


class Recommendations(BaseModel):
    items: list[Recommendation]


class PolicyRequest(BaseModel):
    model_config = ConfigDict(extra="forbid")

    states: list[tuple[float, float, float]] = Field(
        min_length=1,
        max_length=10_000,
        description="[angle_deg, biceps_effort, triceps_effort] in device units",
    )
    task: str | None = Field(
        None, max_length=64, description="for a combined model trained with a task one-hot"
    )
    dt_s: float = Field(
        DEFAULT_DT_S,
        gt=0,
        le=10,
        allow_inf_nan=False,
        description="seconds between consecutive states (0.05 = the MyoPro's 20 Hz log)",
    )
    min_dwell_s: float = Field(
        DEFAULT_MIN_DWELL_S,
        ge=0,
        le=3600,
        allow_inf_nan=False,
        description=(
            "the pair changes at most once per this many seconds (the first state sets it); "
            "0 or at least dt_s; 0 = it may change at every state"
        ),
    )
    max_step: float | None = Field(
        DEFAULT_MAX_STEP,
        gt=0,
        le=100,
        allow_inf_nan=False,
        description=(
            "largest move of one threshold per change, in device units; null = no step limit "
            "(with min_dwell_s 0: the raw per-state answer, the behaviour before these limits)"
        ),
    )

    @field_validator("min_dwell_s")
    @classmethod
    def _dwell_at_least_one_state(cls, v: float, info: ValidationInfo) -> float:
        interval = info.data.get("dt_s")
        if interval is not None and 0 < v < interval:
            raise ValueError(
                f"{v:g} s is shorter than one state interval (dt_s {interval:g} s): "
                "give 0 for no dwell or at least dt_s"
            )
        return v

    @field_validator("states")
    @classmethod
    def _finite(cls, v: list[tuple[float, float, float]]) -> list[tuple[float, float, float]]:
        import math

        for i, s in enumerate(v):
            if not all(math.isfinite(x) for x in s):
                raise ValueError(f"state {i} has a NaN or infinite value")
            if not (-5 <= s[0] <= 140 and 0 <= s[1] <= 100 and 0 <= s[2] <= 100):
                raise ValueError(
                    f"state {i} is outside the device range (angle 0-135 deg, efforts 0-100)"
                )
        return v


class PolicyLimits(BaseModel):
    dt_s: float
    min_dwell_s: float
    max_step: float | None = Field(description="null: no step limit")


class PolicyOut(BaseModel):
    thresholds: list[tuple[float, float]] = Field(
        description="per state, the pair a device sets: held by min_dwell_s and max_step, in range"
    )
    raw_thresholds: list[tuple[float, float]] = Field(
        description="per state, the policy's own answer argmax_a Q(s, a), clipped into the range"
    )
    changes: int = Field(description="times the held pair changes after the first state sets it")
    limits: PolicyLimits
    trained_range: dict[str, list[float]]
    offered: bool = Field(
        description=(
            "whether the product offers changing thresholds during this task (the guard's "
            "verdict, `dynamic`); false: the policy is answered for research use only, and "
            "holding `dynamic.held_pair` is as good or better"
        )
    )
    dynamic: Dynamic | None = Field(
        description="the guard's verdict for the task, as in the recommendations; null for a model without one"
    )
    schedule_thresholds: list[tuple[float, float]] | None = Field(
        description=(
            "per state, the pair the change the guard valued (`dynamic.schedule`) sets at that "
            "time (state i at i * dt_s s), held by the same limits; null without a schedule"
        )
    )


class AppliedCreate(BaseModel):
    model_config = ConfigDict(extra="forbid")

    task: TaskLabel
    biceps_threshold: float = Field(ge=0, le=100)
    triceps_threshold: float = Field(ge=0, le=100)
    source: Literal["recommendation", "manual"]
    model_id: int | None = Field(None, ge=1, le=MAX_ID)
    notes: str | None = Field(None, max_length=10_000)


class AppliedOut(BaseModel):
    model_config = ConfigDict(from_attributes=True)

    id: int
    patient_id: int
    task: str
    biceps_threshold: float
    triceps_threshold: float
    source: str
    model_id: int | None
    notes: str | None
    applied_by: str | None = Field(description="who recorded it: user:<id> or key:<id>")
    applied_by_name: str | None = Field(
        None, description="the user's name or 'API key <name>' (null when not recorded)"
    )
    created_at: dt.datetime


class MetricSupport(BaseModel):
    """The values a metric can take; its intervals never leave them."""

    lower: float | None = Field(description="lowest value (null: unbounded below)")
    upper: float | None = Field(description="highest value (null: unbounded above)")


class MetricInfo(BaseModel):
    name: str
    unit: str
    direction: Literal["higher", "lower"]
    definition: str
    reference: str
    support: MetricSupport = Field(
        description=(
            "the metric's support: each pair's 95% interval is the t-interval intersected "
            "with it (a range of motion is never negative, a share stays within 0..1)"
        )
    )


class ObjectiveIn(BaseModel):
    """``PUT .../objective``: a preset, or custom weights (which win), and threshold bounds."""

    model_config = ConfigDict(extra="forbid")

    task: TaskLabel
    preset: str | None = Field(
        None, max_length=32, description="balanced (default), least_effort, ..."
    )
    weights: dict[str, Annotated[float, Field(ge=0, le=WEIGHT_MAX)]] | None = Field(
        None,
        max_length=32,
        description=(
            f"metric name -> weight from 0 to {WEIGHT_MAX:g} (custom objective); weights are "
            "relative and stored normalised to sum to 1"
        ),
    )
    rating_weight: float | None = Field(
        None, ge=0, lt=1, description="share of the score from ratings, [0, 1)"
    )
    bounds: dict[str, Any] | None = Field(
        None, description='{"biceps": [lo, hi], "triceps": [lo, hi]}, integers in 0..100'
    )


class ObjectiveOut(BaseModel):
    task: str
    stored: bool  # false: the default objective (nothing stored for this task)
    preset: str
    weights: dict[str, float]
    rating_weight: float
    sensor_weights: dict[str, float] = Field(
        default_factory=dict,
        description="fighting_share and interaction_force, added with these weights "
        "(relative to weights, which sum to 1) for episodes whose logs carry them",
    )
    reference: dict[str, dict[str, float]]
    definition: str
    bounds: dict[str, list[int]] | None
    default_bounds: dict[str, list[int]]
    updated_at: dt.datetime | None
    updated_by: str | None
    presets: dict[str, dict[str, float]]
    metrics: list[MetricInfo]


# --- proposals: what to record next ---------------------------------------------------------


class ProposalBounds(BaseModel):
    model_config = ConfigDict(extra="forbid")

    biceps: tuple[Annotated[int, Field(ge=0, le=100)], Annotated[int, Field(ge=0, le=100)]]
    triceps: tuple[Annotated[int, Field(ge=0, le=100)], Annotated[int, Field(ge=0, le=100)]]

    @field_validator("biceps", "triceps")
    @classmethod
    def _ordered(cls, v: tuple[int, int]) -> tuple[int, int]:
        if v[0] >= v[1]:
            raise ValueError(f"lo must be below hi, got [{v[0]}, {v[1]}]")
        return v


#: Pairs proposed when the caller names no count (REST, the CLI, a fitting's replayed rounds),
#: and the most one request may ask for.
PROPOSAL_COUNT = 4
PROPOSAL_COUNT_MAX = 10


class ProposalRequest(BaseModel):
    model_config = ConfigDict(extra="forbid")

    task: Annotated[TaskLabel, Field(description="the task label, e.g. vertical")]
    count: int = Field(
        PROPOSAL_COUNT, ge=1, le=PROPOSAL_COUNT_MAX, description="how many pairs to propose"
    )
    bounds: ProposalBounds | None = Field(
        None,
        description="integer thresholds to stay inside (default: the objective's for the "
        "task, else 10-65 for both muscles)",
    )
    seed: int = Field(0, ge=0, le=MAX_ID, description="same seed and data: same answer")


class ProposedPair(BaseModel):
    biceps_threshold: int
    triceps_threshold: int
    why: str
    expected_improvement: float | None = Field(
        description="expected gain over the best so far, in score units (none before any episode)"
    )


class BestSoFar(BaseModel):
    biceps_threshold: int
    triceps_threshold: int
    score: Interval


class Comparison(BaseModel):
    a: tuple[int, int] = Field(description="[biceps, triceps], the pair of higher estimate")
    b: tuple[int, int] = Field(description="[biceps, triceps]")
    why: str


class ProposalsOut(BaseModel):
    task: str
    proposals: list[ProposedPair]
    best_so_far: BestSoFar | None = Field(
        description="the pair recommended now (the recommendation's estimator); none before any episode"
    )
    confirmation: Confirmation | None = Field(
        None, description="whether the best so far can be set as it is, or must be recorded first"
    )
    compare: Comparison | None = Field(
        None,
        description=(
            "when asking the patient which of two recorded pairs felt better is the most "
            "informative next step (EUBO over the recorded pairs, while their order is "
            "unsure): the two pairs and why; record the answer with POST preferences"
        ),
    )
    stop: bool
    stop_reason: str
    method: Literal["space-filling start", "qLogNEI"]
    messages: list[str] = Field(
        description="the recommendation's flags in words (flat, edge, thin), as its card shows them"
    )
    episodes_recorded: int = Field(description="trainable episodes of the task (the fit's data)")
    episodes_outside_bounds: int = Field(
        description="of those, recorded outside the bounds: they count, nothing there is proposed"
    )
    predicted_gap: float | None = Field(
        description="expected gap between the best of all pairs and the best so far (score units)"
    )
    expected_regret: float | None = Field(
        description=(
            "what stopping now is expected to cost: predicted_gap over the expected difference "
            "between the best and the median pair (0 = nothing to gain; the stop rule fires "
            "below 0.1)"
        )
    )
    confidence: float | None = Field(
        description="probability that the best so far is within delta of the best"
    )
    delta: float | None
    bounds: ProposalBounds
    bounds_source: Literal["request", "objective", "default"]
    objective: str
    seed: int


class RoundPair(BaseModel):
    biceps_threshold: float
    triceps_threshold: float
    episodes: int = Field(description="episodes the round recorded at the pair")


class RoundBest(BaseModel):
    biceps_threshold: float
    triceps_threshold: float
    score: Interval
    episodes: int = Field(description="episodes recorded at the pair by the end of the round")
    confirmed: bool = Field(description="recorded at least twice: it could be set as it is")


class FittingRound(BaseModel):
    round: int = Field(description="1 for the first round")
    started_at: dt.datetime = Field(description="the round's first upload")
    ended_at: dt.datetime = Field(description="the round's last upload")
    sessions: int
    episodes: int = Field(description="usable episodes the round added")
    episodes_total: int = Field(description="usable episodes of the task after the round")
    pairs: list[RoundPair] = Field(description="the pairs the round recorded")
    best_so_far: RoundBest | None = Field(
        description="the pair recommended after the round (none when no recorded pair lies "
        "inside today's bounds: stop_reason says so)"
    )
    stop: bool = Field(description="whether the stop rule fired after the round")
    stop_reason: str
    expected_regret: float | None = Field(
        description="what more recording could still gain after the round (the stop rule's "
        "quantity, as the proposals answer's expected_regret; it fires below 0.1)"
    )
    confidence: float | None = Field(
        description="probability that the best so far is within delta of the best"
    )


class FittingRounds(BaseModel):
    task: str
    round_gap_s: float = Field(
        description="the rule: a new round starts at an upload more than this many seconds "
        "after the task's upload before it"
    )
    stop_regret: float = Field(description="the stop rule fires when expected_regret is below this")
    rounds: list[FittingRound] = Field(
        description="oldest first; each replays the proposals answer (4 pairs, seed 0) on the "
        "episodes uploaded until the round's end, scored as now"
    )


# --- outcomes and ratings ------------------------------------------------------------------


class MetricInterval(Interval):
    flexion: Interval | None = None
    extension: Interval | None = None


class RatingSummary(BaseModel):
    mean: float | None
    count: int


class PairOutcomes(BaseModel):
    biceps_threshold: float
    triceps_threshold: float
    biceps_gain: float | None
    triceps_gain: float | None
    episodes: int
    metrics: dict[str, MetricInterval]
    rating: RatingSummary
    score: Interval | None = Field(
        None,
        description=(
            "the objective's score of the pair: mean and 95% t-interval of its trainable "
            "episodes' scores (higher is better, 0 is a typical patient); null without any"
        ),
    )


class ObjectiveInfo(BaseModel):
    preset: str | None
    weights: dict[str, float]
    rating_weight: float
    sensor_weights: dict[str, float] = Field(
        default_factory=dict,
        description="measures from the patient's own pressure sensors and annotations "
        "(fighting_share, interaction_force), added with these weights (relative to "
        "weights, which sum to 1) for episodes whose logs carry them",
    )


class Outcomes(BaseModel):
    task: str
    metrics: list[MetricInfo]
    objective: ObjectiveInfo | None = Field(
        None, description="the patient's objective for the task, which scored the pairs"
    )
    pairs: list[PairOutcomes]


Stars = Annotated[int, Field(ge=1, le=5, description="1 (not at all) to 5 (what was wanted)")]
Note = Annotated[str | None, Field(None, max_length=10_000)]


class EpisodeRatingCreate(BaseModel):
    model_config = ConfigDict(extra="forbid")

    rating: Stars
    note: Note = None


class PairRatingCreate(BaseModel):
    model_config = ConfigDict(extra="forbid")

    task: TaskLabel
    biceps_threshold: float = Field(ge=0, le=100)
    triceps_threshold: float = Field(ge=0, le=100)
    rating: Stars
    note: Note = None


Threshold = Annotated[float, Field(ge=0, le=100, allow_inf_nan=False)]
ThresholdPair = Annotated[
    tuple[Threshold, Threshold],
    Field(description="[biceps, triceps]: a pair recorded for the task, each 0 to 100"),
]


class PreferenceCreate(BaseModel):
    """Which of two recorded pairs of a task felt better to the patient."""

    model_config = ConfigDict(
        extra="forbid",
        json_schema_extra={
            "description": (
                "better and worse must differ and each be recorded for the task (an episode "
                "of the task at the pair; else 404 naming it); same: the two felt about the "
                "same (the order then says nothing)"
            )
        },
    )

    task: Annotated[TaskLabel, Field(description="the task label, e.g. vertical")]
    better: ThresholdPair
    worse: ThresholdPair
    same: bool = Field(False, description="the two pairs felt about the same")
    note: Note = None


class PreferenceOut(BaseModel):
    model_config = ConfigDict(from_attributes=True)

    id: int
    patient_id: int
    task: str
    better: tuple[float, float]
    worse: tuple[float, float]
    same: bool
    note: str | None
    created_by: str | None
    created_by_name: str | None
    created_at: dt.datetime


class RatingOut(BaseModel):
    model_config = ConfigDict(from_attributes=True)

    id: int
    patient_id: int
    episode_id: int | None
    task: str
    biceps_threshold: float
    triceps_threshold: float
    rating: int
    note: str | None
    rated_by: str | None
    rated_by_name: str | None
    created_at: dt.datetime
