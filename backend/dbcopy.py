"""``exotune db copy --to URL``: move every table from one database to another and verify."""

from __future__ import annotations

from collections.abc import Callable

from sqlalchemy import func, insert, select, text

from backend import migrate
from backend.db import Base, make_engine

CHUNK = 500


class CopyError(Exception):
    pass


def copy_database(
    source_url: str, target_url: str, progress: Callable[[str, int, int], None] | None = None
) -> dict[str, int]:
    """Copy all rows (artifacts included) into an empty, migrated target; returns row counts."""
    if source_url == target_url:
        raise CopyError("source and target are the same database")
    migrate.upgrade(source_url)
    migrate.upgrade(target_url)
    src, dst = make_engine(source_url), make_engine(target_url)
    tables = Base.metadata.sorted_tables  # parents before children
    counts: dict[str, int] = {}
    try:
        with src.connect() as sc, dst.begin() as dc:
            for t in tables:
                if dc.scalar(select(func.count()).select_from(t)):
                    raise CopyError(f"target table {t.name} is not empty; copy into a new database")
            for t in tables:
                total = sc.scalar(select(func.count()).select_from(t)) or 0
                done = 0
                result = sc.execution_options(yield_per=CHUNK).execute(select(t))
                for part in result.partitions(CHUNK):
                    dc.execute(insert(t), [dict(r._mapping) for r in part])
                    done += len(part)
                    if progress:
                        progress(t.name, done, total)
                counts[t.name] = total
            if dc.dialect.name == "postgresql":
                for t in tables:
                    pk = list(t.primary_key.columns)
                    if (
                        len(pk) == 1
                        and pk[0].autoincrement is not False
                        and pk[0].type.python_type is int
                        and not pk[0].foreign_keys
                    ):
                        dc.execute(
                            text(
                                f"SELECT setval(pg_get_serial_sequence('{t.name}', '{pk[0].name}'), "
                                f"COALESCE((SELECT MAX({pk[0].name}) FROM {t.name}), 0) + 1, false)"
                            )
                        )
        with dst.connect() as dc:
            for t in tables:
                got = dc.scalar(select(func.count()).select_from(t)) or 0
                if got != counts[t.name]:
                    raise CopyError(
                        f"table {t.name}: copied {counts[t.name]} rows but target has {got}"
                    )
    finally:
        src.dispose()
        dst.dispose()
    return counts
