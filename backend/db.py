"""Tables (SQLAlchemy 2 ORM), engine and sessions.

Names are singular snake_case; constraints follow one naming convention so
that Alembic's batch mode on SQLite can find them again.
"""

from __future__ import annotations

import datetime as dt
from collections.abc import Iterator
from contextlib import contextmanager
from typing import Any

import numpy as np
from sqlalchemy import (
    JSON,
    Date,
    DateTime,
    Float,
    ForeignKey,
    Integer,
    LargeBinary,
    MetaData,
    String,
    Text,
    UniqueConstraint,
    create_engine,
    event,
)
from sqlalchemy.engine import Engine
from sqlalchemy.orm import (
    DeclarativeBase,
    Mapped,
    Session,
    mapped_column,
    relationship,
    sessionmaker,
)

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


class Patient(Base):
    __tablename__ = "patient"

    id: Mapped[int] = mapped_column(primary_key=True)
    code: Mapped[str] = mapped_column(String(64), unique=True)  # pseudonymous, never a name
    notes: Mapped[str | None] = mapped_column(Text)
    created_at: Mapped[dt.datetime] = mapped_column(DateTime(timezone=True), default=utcnow)
    updated_at: Mapped[dt.datetime] = mapped_column(
        DateTime(timezone=True), default=utcnow, onupdate=utcnow
    )

    sessions: Mapped[list[SessionRecord]] = relationship(
        back_populates="patient", cascade="all, delete-orphan", passive_deletes=True
    )


class SessionRecord(Base):
    """One uploaded session file and what was parsed from it."""

    __tablename__ = "session"
    __table_args__ = (UniqueConstraint("patient_id", "sha256", name="uq_session_patient_sha256"),)

    id: Mapped[int] = mapped_column(primary_key=True)
    patient_id: Mapped[int] = mapped_column(
        ForeignKey("patient.id", ondelete="CASCADE"), index=True
    )
    task: Mapped[str | None] = mapped_column(
        String(64)
    )  # the upload's task; episodes carry their own
    recorded_at: Mapped[dt.date | None] = mapped_column(Date)
    device_side: Mapped[str | None] = mapped_column(String(8))
    file_name: Mapped[str | None] = mapped_column(String(255))  # patient data: may carry a name
    file_size: Mapped[int] = mapped_column(Integer)
    sha256: Mapped[str] = mapped_column(String(64))
    format: Mapped[str] = mapped_column(String(16))
    warnings: Mapped[list[dict[str, Any]]] = mapped_column(JSON, default=list)
    notes: Mapped[str | None] = mapped_column(Text)
    created_at: Mapped[dt.datetime] = mapped_column(DateTime(timezone=True), default=utcnow)

    patient: Mapped[Patient] = relationship(back_populates="sessions")
    episodes: Mapped[list[Episode]] = relationship(
        back_populates="session",
        cascade="all, delete-orphan",
        passive_deletes=True,
        order_by="Episode.index",
    )
    file: Mapped[SessionFile] = relationship(cascade="all, delete-orphan", passive_deletes=True)


class SessionFile(Base):
    """The uploaded bytes, kept so every number can be traced back to them."""

    __tablename__ = "session_file"

    session_id: Mapped[int] = mapped_column(
        ForeignKey("session.id", ondelete="CASCADE"), primary_key=True
    )
    data: Mapped[bytes] = mapped_column(LargeBinary)


class Episode(Base):
    __tablename__ = "episode"
    __table_args__ = (UniqueConstraint("session_id", "index", name="uq_episode_session_index"),)

    id: Mapped[int] = mapped_column(primary_key=True)
    session_id: Mapped[int] = mapped_column(
        ForeignKey("session.id", ondelete="CASCADE"), index=True
    )
    patient_id: Mapped[int] = mapped_column(
        ForeignKey("patient.id", ondelete="CASCADE"), index=True
    )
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

    session: Mapped[SessionRecord] = relationship(back_populates="episodes")
    series: Mapped[EpisodeSeries] = relationship(cascade="all, delete-orphan", passive_deletes=True)


SERIES_FIELDS = ("time_s", "angle_deg", "biceps_effort", "triceps_effort")


class EpisodeSeries(Base):
    """An episode's time series as whole little-endian float64 arrays (ADR 0002)."""

    __tablename__ = "episode_series"

    episode_id: Mapped[int] = mapped_column(
        ForeignKey("episode.id", ondelete="CASCADE"), primary_key=True
    )
    time_s: Mapped[bytes] = mapped_column(LargeBinary)
    angle_deg: Mapped[bytes] = mapped_column(LargeBinary)
    biceps_effort: Mapped[bytes] = mapped_column(LargeBinary)
    triceps_effort: Mapped[bytes] = mapped_column(LargeBinary)

    def arrays(self) -> dict[str, np.ndarray]:
        return {name: decode_array(getattr(self, name)) for name in SERIES_FIELDS}


def encode_array(a: np.ndarray) -> bytes:
    return np.ascontiguousarray(a, dtype="<f8").tobytes()


def decode_array(b: bytes) -> np.ndarray:
    return np.frombuffer(b, dtype="<f8")


# --- engine -------------------------------------------------------------------------------


def _sqlite_pragmas(dbapi_conn: Any, _record: Any) -> None:
    cur = dbapi_conn.cursor()
    cur.execute("PRAGMA foreign_keys=ON")
    cur.execute("PRAGMA journal_mode=WAL")
    cur.execute("PRAGMA busy_timeout=30000")
    cur.execute("PRAGMA synchronous=NORMAL")
    cur.close()


def make_engine(url: str, **kwargs: Any) -> Engine:
    """An engine for ``url``; SQLite connections enforce foreign keys and use WAL."""
    if url.startswith("sqlite"):
        kwargs.setdefault("connect_args", {"check_same_thread": False, "timeout": 30})
        engine = create_engine(url, **kwargs)
        event.listen(engine, "connect", _sqlite_pragmas)
        return engine
    kwargs.setdefault("pool_pre_ping", True)
    return create_engine(url, **kwargs)


class Database:
    """An engine plus its session factory."""

    def __init__(self, url: str):
        self.url = url
        self.engine = make_engine(url)
        self.sessionmaker = sessionmaker(self.engine, expire_on_commit=False)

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
        self.engine.dispose()
