"""Tables (SQLAlchemy 2 ORM), engine and sessions.

Names are singular snake_case; constraints follow one naming convention so
that Alembic's batch mode on SQLite can find them again.
"""

from __future__ import annotations

import datetime as dt
import json
import sqlite3
import threading
from collections.abc import Iterator
from contextlib import contextmanager
from typing import Annotated, Any

import numpy as np
from sqlalchemy import (
    JSON,
    Boolean,
    Date,
    DateTime,
    Float,
    ForeignKey,
    Index,
    Integer,
    LargeBinary,
    MetaData,
    String,
    Text,
    UniqueConstraint,
    create_engine,
    event,
    func,
    insert,
)
from sqlalchemy.engine import Engine
from sqlalchemy.orm import (
    DeclarativeBase,
    Mapped,
    Session,
    mapped_column,
    relationship,
    sessionmaker,
    validates,
)

from backend.labels import code_skeleton, normal_code
from models.episode import ARRAYS as EPISODE_ARRAYS

NAMING_CONVENTION = {
    "ix": "ix_%(column_0_label)s",
    "uq": "uq_%(table_name)s_%(column_0_name)s",
    "ck": "ck_%(table_name)s_%(constraint_name)s",
    "fk": "fk_%(table_name)s_%(column_0_name)s_%(referred_table_name)s",
    "pk": "pk_%(table_name)s",
}


def utcnow() -> dt.datetime:
    return dt.datetime.now(dt.UTC)


class Base(DeclarativeBase):
    metadata = MetaData(naming_convention=NAMING_CONVENTION)


#: Ids are never reused (a deleted patient's id would mix two audit histories): SQLite's
#: AUTOINCREMENT keeps a high-water mark; PostgreSQL's sequences never go back (migration 0004).
NEVER_REUSED = {"sqlite_autoincrement": True}
#: a row of one patient's: deleted with the patient, indexed (one definition for every such table)
PatientRef = Annotated[int, mapped_column(ForeignKey("patient.id", ondelete="CASCADE"), index=True)]


class PatientRow(Base):
    __tablename__ = "patient"
    __table_args__ = NEVER_REUSED

    id: Mapped[int] = mapped_column(primary_key=True)
    # pseudonymous, never a name; unique among the patients one user sees (ADR 0004), in
    # NFC, and no look-alike of another code the same user sees (ADR 0016)
    code: Mapped[str] = mapped_column(String(64), index=True)
    # UTS #39 skeleton of the code (backend.labels.code_skeleton), set with the code
    code_skeleton: Mapped[str] = mapped_column(Text, index=True)
    notes: Mapped[str | None] = mapped_column(Text)
    # the patient's MyoPro (ADR 0024): the arm it is fitted to and its serial number, as the
    # clinician enters them (a session's ``device_side`` is what its recording said)
    device_side: Mapped[str | None] = mapped_column(String(8))
    device_serial: Mapped[str | None] = mapped_column(String(40))
    created_at: Mapped[dt.datetime] = mapped_column(DateTime(timezone=True), default=utcnow)
    updated_at: Mapped[dt.datetime] = mapped_column(
        DateTime(timezone=True), default=utcnow, onupdate=utcnow
    )

    sessions: Mapped[list[SessionRow]] = relationship(
        back_populates="patient", cascade="all, delete-orphan", passive_deletes=True
    )

    @validates("code")
    def _normal_code(self, _key: str, code: str) -> str:
        """Every code set is stored in NFC with its skeleton: no way in skips either."""
        code = normal_code(code)
        self.code_skeleton = code_skeleton(code)
        return code


class SessionRow(Base):
    """One uploaded session file and what was parsed from it."""

    __tablename__ = "session"
    __table_args__ = (
        UniqueConstraint("patient_id", "sha256", name="uq_session_patient_sha256"),
        # one recording per patient, whatever its file's bytes (ADR 0018); an index, which
        # SQLite adds without recreating the table (migration 0009)
        Index("uq_session_patient_content_sha256", "patient_id", "content_sha256", unique=True),
        NEVER_REUSED,
    )

    id: Mapped[int] = mapped_column(primary_key=True)
    patient_id: Mapped[PatientRef]
    task: Mapped[str | None] = mapped_column(
        String(64)
    )  # the upload's task; episodes carry their own
    recorded_at: Mapped[dt.date | None] = mapped_column(Date)
    device_side: Mapped[str | None] = mapped_column(String(8))
    file_name: Mapped[str | None] = mapped_column(String(255))  # patient data: may carry a name
    file_size: Mapped[int] = mapped_column(Integer)
    sha256: Mapped[str] = mapped_column(String(64))
    # the recording's digest (backend.ingest.recording); null only for a session stored
    # before migration 0009 that repeats an earlier session's recording
    content_sha256: Mapped[str | None] = mapped_column(String(64))
    format: Mapped[str] = mapped_column(String(16))
    warnings: Mapped[list[dict[str, Any]]] = mapped_column(JSON, default=list)
    notes: Mapped[str | None] = mapped_column(Text)
    created_at: Mapped[dt.datetime] = mapped_column(DateTime(timezone=True), default=utcnow)

    patient: Mapped[PatientRow] = relationship(back_populates="sessions")
    episodes: Mapped[list[EpisodeRow]] = relationship(
        back_populates="session",
        cascade="all, delete-orphan",
        passive_deletes=True,
        order_by="EpisodeRow.index",
    )
    file: Mapped[SessionFileRow] = relationship(cascade="all, delete-orphan", passive_deletes=True)


class SessionFileRow(Base):
    """The uploaded bytes, kept so every number can be traced back to them."""

    __tablename__ = "session_file"

    session_id: Mapped[int] = mapped_column(
        ForeignKey("session.id", ondelete="CASCADE"), primary_key=True
    )
    data: Mapped[bytes] = mapped_column(LargeBinary)


class EpisodeRow(Base):
    __tablename__ = "episode"
    __table_args__ = (
        UniqueConstraint("session_id", "index", name="uq_episode_session_index"),
        NEVER_REUSED,
    )

    id: Mapped[int] = mapped_column(primary_key=True)
    session_id: Mapped[int] = mapped_column(
        ForeignKey("session.id", ondelete="CASCADE"), index=True
    )
    patient_id: Mapped[PatientRef]
    index: Mapped[int] = mapped_column(Integer)
    task: Mapped[str] = mapped_column(String(64), index=True)
    biceps_threshold: Mapped[float] = mapped_column(Float)
    triceps_threshold: Mapped[float] = mapped_column(Float)
    biceps_gain: Mapped[float | None] = mapped_column(Float)
    triceps_gain: Mapped[float | None] = mapped_column(Float)
    samples: Mapped[int] = mapped_column(Integer)
    duration_s: Mapped[float] = mapped_column(Float)
    sample_rate_hz: Mapped[float | None] = mapped_column(Float)
    first_row: Mapped[int | None] = mapped_column(Integer)
    flags: Mapped[list[str]] = mapped_column(JSON, default=list)

    session: Mapped[SessionRow] = relationship(back_populates="episodes")
    series: Mapped[EpisodeSeriesRow] = relationship(
        cascade="all, delete-orphan", passive_deletes=True
    )
    #: What the episode did (``backend.outcomes``); loaded with the episode for its answer.
    outcome: Mapped[OutcomeRow | None] = relationship(
        cascade="all, delete-orphan", passive_deletes=True, lazy="selectin"
    )


SERIES_FIELDS = EPISODE_ARRAYS


class EpisodeSeriesRow(Base):
    """An episode's time series as whole little-endian float64 arrays (ADR 0001)."""

    __tablename__ = "episode_series"

    episode_id: Mapped[int] = mapped_column(
        ForeignKey("episode.id", ondelete="CASCADE"), primary_key=True
    )
    time_s: Mapped[bytes] = mapped_column(LargeBinary)
    angle_deg: Mapped[bytes] = mapped_column(LargeBinary)
    biceps_effort: Mapped[bytes] = mapped_column(LargeBinary)
    triceps_effort: Mapped[bytes] = mapped_column(LargeBinary)
    # the episode's optional channels (models.episode.CHANNELS), see encode_channels
    channels: Mapped[bytes | None] = mapped_column(LargeBinary, nullable=True)

    def arrays(self) -> dict[str, np.ndarray]:
        return {name: decode_array(getattr(self, name)) for name in SERIES_FIELDS}


class OutcomeRow(Base):
    """An episode's outcome metrics (``models.outcomes``), computed once at upload.

    ``metrics`` / ``flexion`` / ``extension``: ``{name: float | None}``; ``movements``:
    the per-movement table, columnar (``{column: [value per movement]}``, ``None`` where
    a value cannot be computed), deferred so that reads of the metrics never load it.
    A row whose ``outcomes_version`` is older than ``models.outcomes.OUTCOMES_VERSION``
    is recomputed by ``backend.outcomes.service.refresh`` (``exotune serve``, ``exotune db upgrade``).
    """

    __tablename__ = "episode_outcome"

    episode_id: Mapped[int] = mapped_column(
        ForeignKey("episode.id", ondelete="CASCADE"), primary_key=True
    )
    outcomes_version: Mapped[int] = mapped_column(Integer, index=True)
    metrics: Mapped[dict[str, Any]] = mapped_column(JSON)
    flexion: Mapped[dict[str, Any]] = mapped_column(JSON)
    extension: Mapped[dict[str, Any]] = mapped_column(JSON)
    movements: Mapped[dict[str, Any]] = mapped_column(JSON, deferred=True)
    computed_at: Mapped[dt.datetime] = mapped_column(DateTime(timezone=True), default=utcnow)


class RatingRow(Base):
    """A clinician's rating (1 to 5) of an episode or of a threshold pair as a whole.

    Episode ratings carry their episode's task and thresholds as well, so the ratings of
    a pair are one query; a pair rating has no ``episode_id``. Who rated and when is kept.
    """

    __tablename__ = "rating"

    id: Mapped[int] = mapped_column(primary_key=True)
    patient_id: Mapped[PatientRef]
    episode_id: Mapped[int | None] = mapped_column(
        ForeignKey("episode.id", ondelete="CASCADE"), index=True
    )
    task: Mapped[str] = mapped_column(String(64))
    biceps_threshold: Mapped[float] = mapped_column(Float)
    triceps_threshold: Mapped[float] = mapped_column(Float)
    rating: Mapped[int] = mapped_column(Integer)
    note: Mapped[str | None] = mapped_column(Text)
    rated_by: Mapped[str | None] = mapped_column(String(64))  # "user:N", "key:N" or "cli"
    rated_by_name: Mapped[str | None] = mapped_column(String(100))
    created_at: Mapped[dt.datetime] = mapped_column(DateTime(timezone=True), default=utcnow)


class PreferenceRow(Base):
    """What the patient felt: of two threshold pairs of a task, the one that felt better
    (``better`` / ``worse``), or both about the same (``same``: the order then says
    nothing). Each pair was recorded for the task when it was stored; who recorded it
    and when is kept. It enters the task's assessment (ADR 0026)."""

    __tablename__ = "preference"

    id: Mapped[int] = mapped_column(primary_key=True)
    patient_id: Mapped[PatientRef]
    task: Mapped[str] = mapped_column(String(64))
    better_biceps: Mapped[float] = mapped_column(Float)
    better_triceps: Mapped[float] = mapped_column(Float)
    worse_biceps: Mapped[float] = mapped_column(Float)
    worse_triceps: Mapped[float] = mapped_column(Float)
    same: Mapped[bool] = mapped_column(Boolean, default=False)
    note: Mapped[str | None] = mapped_column(Text)
    created_by: Mapped[str | None] = mapped_column(String(64))  # "user:N", "key:N" or "cli"
    created_by_name: Mapped[str | None] = mapped_column(String(100))
    created_at: Mapped[dt.datetime] = mapped_column(DateTime(timezone=True), default=utcnow)


#: pieces in which ``insert_session_file`` writes a file into SQLite
_BLOB_PIECE = 1 << 20


def insert_session_file(db: Session, session_id: int, data: bytes) -> None:
    """Insert an upload's bytes (``SessionFile``) in the session's transaction.

    On SQLite the row is inserted with a zero-filled value of the right length, then
    written in 1 MiB pieces through the blob interface: the driver would otherwise
    hold a whole copy of the file, and SQLite another while it builds the row (two
    more times the file in memory at once).
    """
    conn = db.connection()
    if conn.dialect.name != "sqlite" or not data:
        conn.execute(insert(SessionFileRow).values(session_id=session_id, data=data))
        return
    conn.execute(
        insert(SessionFileRow).values(session_id=session_id, data=func.zeroblob(len(data)))
    )
    raw = conn.connection.driver_connection
    assert isinstance(raw, sqlite3.Connection)
    (rowid,) = raw.execute(
        "SELECT rowid FROM session_file WHERE session_id = ?", (session_id,)
    ).fetchone()
    view = memoryview(data)
    with raw.blobopen("session_file", "data", rowid) as blob:
        for off in range(0, len(view), _BLOB_PIECE):
            blob.write(view[off : off + _BLOB_PIECE])


def encode_array(a: np.ndarray) -> memoryview:
    """The array's bytes as little-endian float64, without a copy when it is already so."""
    return np.ascontiguousarray(a, dtype="<f8").data.cast("B")


def decode_array(b: bytes) -> np.ndarray:
    return np.frombuffer(b, dtype="<f8")


def encode_channels(channels: dict[str, np.ndarray]) -> bytes | None:
    """Extra per-sample arrays in one blob: a JSON list of names, a newline, then the
    arrays as little-endian float64, one after the other (all of one length).
    None when there are none."""
    if not channels:
        return None
    head = json.dumps(list(channels)).encode()
    return b"".join([head, b"\n", *(encode_array(v) for v in channels.values())])


def decode_channels(b: bytes | None) -> dict[str, np.ndarray]:
    if not b:
        return {}
    cut = b.index(b"\n")
    names = json.loads(b[:cut])
    body = np.frombuffer(b, dtype="<f8", offset=cut + 1)
    return dict(zip(names, body.reshape(len(names), -1), strict=True))


# --- training jobs, models, applied settings (the job engine's truth) -----------------------

JOB_STATUSES = ("queued", "running", "succeeded", "failed", "cancelled")
JOB_FINAL = ("succeeded", "failed", "cancelled")


class JobRow(Base):
    """One training request. The row, not the broker, is the truth about a job."""

    __tablename__ = "job"
    __table_args__ = NEVER_REUSED

    id: Mapped[int] = mapped_column(primary_key=True)
    patient_id: Mapped[PatientRef]
    scope: Mapped[str] = mapped_column(String(64))  # a task name, or "combined"
    task: Mapped[str | None] = mapped_column(String(64))  # null for the combined model
    status: Mapped[str] = mapped_column(String(16), default="queued", index=True)
    config: Mapped[dict[str, Any]] = mapped_column(JSON, default=dict)  # overrides as given
    session_ids: Mapped[list[int] | None] = mapped_column(JSON)
    since: Mapped[dt.date | None] = mapped_column(Date)
    requested_by: Mapped[str | None] = mapped_column(String(64))  # "user:N", "key:N" or "cli"
    progress: Mapped[float] = mapped_column(Float, default=0.0)
    steps_done: Mapped[int] = mapped_column(Integer, default=0)
    max_steps: Mapped[int | None] = mapped_column(Integer)
    metrics: Mapped[dict[str, Any]] = mapped_column(JSON, default=dict)  # latest values + series
    error: Mapped[str | None] = mapped_column(Text)
    cancel_requested: Mapped[bool] = mapped_column(default=False)
    attempts: Mapped[int] = mapped_column(Integer, default=0)
    worker: Mapped[str | None] = mapped_column(String(255))
    created_at: Mapped[dt.datetime] = mapped_column(DateTime(timezone=True), default=utcnow)
    enqueued_at: Mapped[dt.datetime | None] = mapped_column(DateTime(timezone=True))
    started_at: Mapped[dt.datetime | None] = mapped_column(DateTime(timezone=True))
    heartbeat_at: Mapped[dt.datetime | None] = mapped_column(DateTime(timezone=True))
    finished_at: Mapped[dt.datetime | None] = mapped_column(DateTime(timezone=True))


class ModelRow(Base):
    """A trained model: artifact bytes (JSON manifest + safetensors) and what it recommends."""

    __tablename__ = "model"
    __table_args__ = NEVER_REUSED

    id: Mapped[int] = mapped_column(primary_key=True)
    patient_id: Mapped[PatientRef]
    # A job makes at most one model; the job's model_id is read from here.
    job_id: Mapped[int | None] = mapped_column(
        ForeignKey("job.id", ondelete="SET NULL"), unique=True
    )
    scope: Mapped[str] = mapped_column(String(64))
    task: Mapped[str | None] = mapped_column(String(64))  # null for the combined model
    tasks: Mapped[list[str]] = mapped_column(JSON, default=list)
    config: Mapped[dict[str, Any]] = mapped_column(JSON)
    reward: Mapped[dict[str, Any]] = mapped_column(JSON)
    dataset: Mapped[dict[str, Any]] = mapped_column(JSON)
    metrics: Mapped[dict[str, Any]] = mapped_column(JSON)
    evaluation: Mapped[dict[str, Any]] = mapped_column(JSON)
    recommendation: Mapped[dict[str, Any]] = mapped_column(JSON)  # per task
    versions: Mapped[dict[str, Any]] = mapped_column(JSON, default=dict)
    artifact: Mapped[bytes] = mapped_column(LargeBinary)
    artifact_sha256: Mapped[str] = mapped_column(String(64))
    created_at: Mapped[dt.datetime] = mapped_column(DateTime(timezone=True), default=utcnow)


class AppliedSettingRow(Base):
    """What the clinician actually set on the device, and whether it came from a recommendation."""

    __tablename__ = "applied_setting"

    id: Mapped[int] = mapped_column(primary_key=True)
    patient_id: Mapped[PatientRef]
    task: Mapped[str] = mapped_column(String(64))
    biceps_threshold: Mapped[float] = mapped_column(Float)
    triceps_threshold: Mapped[float] = mapped_column(Float)
    source: Mapped[str] = mapped_column(String(16))  # "recommendation" | "manual"
    model_id: Mapped[int | None] = mapped_column(ForeignKey("model.id", ondelete="SET NULL"))
    notes: Mapped[str | None] = mapped_column(Text)
    applied_by: Mapped[str | None] = mapped_column(String(64))
    created_at: Mapped[dt.datetime] = mapped_column(DateTime(timezone=True), default=utcnow)


class ObjectiveRow(Base):
    """What "better for the patient" means for one patient and task (``models.objective``).

    ``weights`` null: the preset's; ``bounds`` null: the default threshold range.
    """

    __tablename__ = "objective"
    __table_args__ = (UniqueConstraint("patient_id", "task", name="uq_objective_patient_task"),)

    id: Mapped[int] = mapped_column(primary_key=True)
    patient_id: Mapped[int] = mapped_column(ForeignKey("patient.id", ondelete="CASCADE"))
    task: Mapped[str] = mapped_column(String(64))
    preset: Mapped[str] = mapped_column(String(32))  # a preset name, or "custom"
    weights: Mapped[dict[str, float] | None] = mapped_column(JSON)
    rating_weight: Mapped[float | None] = mapped_column(Float)
    bounds: Mapped[dict[str, list[int]] | None] = mapped_column(JSON)
    updated_at: Mapped[dt.datetime] = mapped_column(
        DateTime(timezone=True), default=utcnow, onupdate=utcnow
    )
    updated_by: Mapped[str | None] = mapped_column(String(64))


# --- users, patient access, API keys, sign-in sessions, audit log (backend/auth) -----------

USER_ROLES = ("admin", "clinician", "viewer")


class UserRow(Base):
    """A person who signs in. ``user`` is a reserved word in PostgreSQL, hence ``app_user``."""

    __tablename__ = "app_user"
    __table_args__ = NEVER_REUSED

    id: Mapped[int] = mapped_column(primary_key=True)
    username: Mapped[str] = mapped_column(String(64), unique=True)  # stored lower-case
    password_hash: Mapped[str] = mapped_column(String(255))  # argon2id, never the password
    role: Mapped[str] = mapped_column(String(16))  # one of USER_ROLES
    disabled: Mapped[bool] = mapped_column(default=False)
    created_at: Mapped[dt.datetime] = mapped_column(DateTime(timezone=True), default=utcnow)
    password_changed_at: Mapped[dt.datetime] = mapped_column(
        DateTime(timezone=True), default=utcnow
    )


class PatientAccessRow(Base):
    """A clinician or viewer may see this patient (granted by an admin, or as its creator)."""

    __tablename__ = "patient_access"

    user_id: Mapped[int] = mapped_column(
        ForeignKey("app_user.id", ondelete="CASCADE"), primary_key=True
    )
    patient_id: Mapped[int] = mapped_column(
        ForeignKey("patient.id", ondelete="CASCADE"), primary_key=True, index=True
    )
    granted_by: Mapped[int | None] = mapped_column(
        ForeignKey("app_user.id", ondelete="SET NULL")
    )  # null: the user created the patient
    created_at: Mapped[dt.datetime] = mapped_column(DateTime(timezone=True), default=utcnow)


class ApiKeyRow(Base):
    """A clinic tool's key: only the SHA-256 digest of the secret is kept."""

    __tablename__ = "api_key"
    __table_args__ = NEVER_REUSED

    id: Mapped[int] = mapped_column(primary_key=True)
    name: Mapped[str] = mapped_column(String(100))
    prefix: Mapped[str] = mapped_column(String(16))  # the secret's first characters
    secret_sha256: Mapped[str] = mapped_column(String(64), unique=True)
    scopes: Mapped[list[str]] = mapped_column(JSON, default=list)
    created_by: Mapped[int | None] = mapped_column(ForeignKey("app_user.id", ondelete="SET NULL"))
    created_at: Mapped[dt.datetime] = mapped_column(DateTime(timezone=True), default=utcnow)
    last_used_at: Mapped[dt.datetime | None] = mapped_column(DateTime(timezone=True))
    revoked_at: Mapped[dt.datetime | None] = mapped_column(DateTime(timezone=True))


class AuthSessionRow(Base):
    """One sign-in. Cookie and bearer token carry the same secret; only its digest is kept."""

    __tablename__ = "auth_session"

    id: Mapped[int] = mapped_column(primary_key=True)
    user_id: Mapped[int] = mapped_column(ForeignKey("app_user.id", ondelete="CASCADE"), index=True)
    token_sha256: Mapped[str] = mapped_column(String(64), unique=True)
    client: Mapped[str | None] = mapped_column(String(64))
    created_at: Mapped[dt.datetime] = mapped_column(DateTime(timezone=True), default=utcnow)
    last_seen_at: Mapped[dt.datetime] = mapped_column(DateTime(timezone=True), default=utcnow)
    expires_at: Mapped[dt.datetime] = mapped_column(DateTime(timezone=True))  # absolute limit
    ended_at: Mapped[dt.datetime | None] = mapped_column(DateTime(timezone=True))
    end_reason: Mapped[str | None] = mapped_column(String(32))  # logout, expired, disabled, ...


class AuditRow(Base):
    """Append-only: who touched what, when, with which outcome.

    Patient id and code are plain columns, not a foreign key, so that the entries
    outlive a deleted patient. Nothing in the API updates or deletes a row, and the
    ORM refuses to (``backend/auth/audit.py``).
    """

    __tablename__ = "audit_entry"

    id: Mapped[int] = mapped_column(primary_key=True)
    at: Mapped[dt.datetime] = mapped_column(DateTime(timezone=True), default=utcnow, index=True)
    request_id: Mapped[str | None] = mapped_column(String(32))
    actor_type: Mapped[str] = mapped_column(String(16))  # user | key | anonymous
    actor_id: Mapped[int | None] = mapped_column(Integer)  # never the secret
    actor_name: Mapped[str | None] = mapped_column(String(100), index=True)
    action: Mapped[str] = mapped_column(String(100))  # the route's name, e.g. get_traces
    method: Mapped[str | None] = mapped_column(String(8))
    path: Mapped[str | None] = mapped_column(String(255))
    resource: Mapped[str | None] = mapped_column(String(100))  # e.g. session:12
    patient_id: Mapped[int | None] = mapped_column(Integer, index=True)
    patient_code: Mapped[str | None] = mapped_column(String(64))
    status: Mapped[int] = mapped_column(Integer)
    outcome: Mapped[str] = mapped_column(String(16))  # success | denied | failure | throttled
    client: Mapped[str | None] = mapped_column(String(64), index=True)


def _utc_columns(mapper: Any) -> tuple[str, ...]:
    return tuple(
        attr.key
        for attr in mapper.column_attrs
        if isinstance(attr.columns[0].type, DateTime) and attr.columns[0].type.timezone
    )


def _as_utc_on_load(target: Any, _context: Any, *_: Any) -> None:
    """SQLite hands back naive datetimes; every stored time is UTC, so say so.

    Without it the API answered times without an offset, which are not RFC 3339
    ``date-time`` values as the OpenAPI schema promises (schemathesis found it).
    """
    from sqlalchemy import inspect as sa_inspect
    from sqlalchemy.orm.attributes import set_committed_value

    state = sa_inspect(target)
    keys = _UTC_KEYS.get(state.mapper.class_)
    if keys is None:
        keys = _UTC_KEYS[state.mapper.class_] = _utc_columns(state.mapper)
    for key in keys:
        value = state.dict.get(key)
        if isinstance(value, dt.datetime) and value.tzinfo is None:
            set_committed_value(target, key, value.replace(tzinfo=dt.UTC))


_UTC_KEYS: dict[type, tuple[str, ...]] = {}
event.listen(Base, "load", _as_utc_on_load, propagate=True)
event.listen(Base, "refresh", _as_utc_on_load, propagate=True)


# --- engine -------------------------------------------------------------------------------


#: SQLite page size of a new database file (SQLite's default is 4096). An upload writes
#: tens of MB of blobs, each a chain of overflow pages: 16 KiB pages halved the time of
#: those writes and of the commit, for about a quarter more per small commit
#: (docs/benchmarks.md, "Upload and limits"; ADR 0001). A file keeps the size it was
#: created with: the pragma does nothing to an existing database.
SQLITE_PAGE_SIZE = 16384


def sqlite_page_size(dbapi_conn: Any, _record: Any = None) -> None:
    """Give a database file that is still empty ``SQLITE_PAGE_SIZE`` pages (connect hook)."""
    dbapi_conn.execute(f"PRAGMA page_size={SQLITE_PAGE_SIZE}")


def _sqlite_pragmas(dbapi_conn: Any, _record: Any) -> None:
    sqlite_page_size(dbapi_conn)  # before WAL: a database in WAL mode keeps its page size
    cur = dbapi_conn.cursor()
    cur.execute("PRAGMA foreign_keys=ON")
    cur.execute("PRAGMA journal_mode=WAL")
    cur.execute("PRAGMA busy_timeout=30000")
    cur.execute("PRAGMA synchronous=NORMAL")
    cur.close()


def _no_autocheckpoint(dbapi_conn: Any, _record: Any) -> None:
    dbapi_conn.execute("PRAGMA wal_autocheckpoint=0")


def make_engine(url: str, *, background_checkpoints: bool = False, **kwargs: Any) -> Engine:
    """An engine for ``url``; SQLite connections enforce foreign keys and use WAL.

    ``background_checkpoints`` (SQLite): commits do not copy the write-ahead log into the
    database file themselves (SQLite's automatic checkpoint, about 1 s for a 60 MB
    upload); a :class:`Checkpointer` thread does it after them (ADR 0001).
    """
    if url.startswith("sqlite"):
        kwargs.setdefault("connect_args", {"check_same_thread": False, "timeout": 30})
        engine = create_engine(url, **kwargs)
        event.listen(engine, "connect", _sqlite_pragmas)
        if background_checkpoints:
            event.listen(engine, "connect", _no_autocheckpoint)
        return engine
    kwargs.setdefault("pool_pre_ping", True)
    return create_engine(url, **kwargs)


class Checkpointer:
    """Copies a SQLite database's write-ahead log into the database file after commits,
    in a thread of its own, so that no request waits for it.

    Each commit of a session of ``sessions`` wakes the thread, which runs a ``PASSIVE``
    checkpoint (it takes no lock: readers and the next writer go on) on a connection of
    its own, and again while a reader keeps frames from being copied. Other processes
    (workers, the CLI) keep SQLite's automatic checkpoints.
    """

    #: seconds between attempts while a reader keeps frames from being copied
    RETRY_S = 0.5

    def __init__(self, path: str, sessions: sessionmaker) -> None:
        self.path = path
        self.done = 0  # checkpoints that copied every frame
        self._wake = threading.Event()
        self._idle = threading.Condition()
        self._stop = False
        event.listen(sessions, "after_commit", self._committed)
        self._thread = threading.Thread(target=self._run, name="sqlite-checkpoint", daemon=True)
        self._thread.start()

    def _committed(self, _session: Session) -> None:
        self._wake.set()

    def _run(self) -> None:
        conn = sqlite3.connect(self.path, timeout=30, check_same_thread=False)
        pending = False
        try:
            while True:
                self._wake.wait(timeout=self.RETRY_S if pending else None)
                if self._stop:
                    return
                self._wake.clear()
                # (busy, frames in the log, frames copied)
                _busy, log, copied = conn.execute("PRAGMA wal_checkpoint(PASSIVE)").fetchone()
                pending = log > copied
                if not pending:
                    with self._idle:
                        self.done += 1
                        self._idle.notify_all()
        finally:
            conn.close()

    def wait(self, done: int, timeout: float) -> bool:
        """Whether ``done`` complete checkpoints have happened (waits up to ``timeout`` s)."""
        with self._idle:
            return self._idle.wait_for(lambda: self.done >= done, timeout)

    def stop(self) -> None:
        self._stop = True
        self._wake.set()
        self._thread.join(timeout=30)


class Database:
    """An engine plus its session factory."""

    def __init__(self, url: str, *, background_checkpoints: bool = False):
        self.url = url
        self.engine = make_engine(url, background_checkpoints=background_checkpoints)
        self.sessionmaker = sessionmaker(self.engine, expire_on_commit=False)
        path = self.engine.url.database
        self.checkpointer = (
            Checkpointer(path, self.sessionmaker)
            if background_checkpoints
            and self.engine.dialect.name == "sqlite"
            and path
            and path != ":memory:"
            else None
        )

    @contextmanager
    def session(self) -> Iterator[Session]:
        """A session that commits on success and rolls back on any error."""
        with self.sessionmaker() as s:
            try:
                yield s
                s.commit()
            except BaseException:
                s.rollback()
                raise

    def dispose(self) -> None:
        if self.checkpointer is not None:
            self.checkpointer.stop()
        self.engine.dispose()
