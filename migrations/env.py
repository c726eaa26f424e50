"""Alembic environment: runs on SQLite (batch mode, foreign keys off) and PostgreSQL."""

from __future__ import annotations

from pathlib import Path

from alembic import context
from sqlalchemy import create_engine, event, pool

from backend.db import Base, sqlite_page_size

config = context.config
target_metadata = Base.metadata


def _url() -> str:
    url = config.get_main_option("sqlalchemy.url")
    if url:
        return url
    from backend.settings import get_settings

    return get_settings().database_url


def run_migrations_offline() -> None:
    context.configure(
        url=_url(), target_metadata=target_metadata, literal_binds=True, render_as_batch=True
    )
    with context.begin_transaction():
        context.run_migrations()


def run_migrations_online() -> None:
    url = _url()
    connection = config.attributes.get("connection")
    if connection is not None:
        _run(connection)
        return
    engine = create_engine(url, poolclass=pool.NullPool)
    if engine.dialect.name == "sqlite":
        # the first migration creates the file: it gets the product's page size (ADR 0001)
        event.listen(engine, "connect", sqlite_page_size)
        if engine.url.database not in (None, "", ":memory:"):
            Path(engine.url.database).parent.mkdir(parents=True, exist_ok=True)
    with engine.connect() as conn:
        if conn.dialect.name == "sqlite":
            # Batch mode recreates tables; with foreign keys on, the DROP of the old
            # table would cascade and wipe child rows. Runtime connections turn them on.
            conn.exec_driver_sql("PRAGMA foreign_keys=OFF")
            conn.commit()
        _run(conn)
    engine.dispose()


def _run(conn) -> None:  # noqa: ANN001
    context.configure(
        connection=conn, target_metadata=target_metadata, render_as_batch=True, compare_type=True
    )
    with context.begin_transaction():
        context.run_migrations()


if context.is_offline_mode():
    run_migrations_offline()
else:
    run_migrations_online()
