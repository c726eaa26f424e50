"""Stored outcomes: their cost at upload, and the outcomes answer's server time.

    .venv/bin/python bench/bench_outcomes_store.py [--rows 1000000] [--repeat 5]

(a) Upload cost. The canonical CSV of ``bench/bench_outcomes.py`` (simulated
episodes of 1000 samples). Measured alternately in one run, ``--repeat`` times:
``pandas.read_csv`` of the bytes; and what the upload adds for outcomes,
``backend.outcomes.store.store`` (``outcomes_many`` over every episode of the file, the
JSON rows with the columnar movement table, one INSERT into ``episode_outcome``
on SQLite, rolled back). Also, for the choice of representation, the same
movements inserted as one row per movement into a scratch table.

(b) The outcomes answer: the demo's shape (49 pairs x 10 episodes x 800 samples,
one task) stored through ``sessions.store_session``; ``GET
/api/v1/patients/{id}/outcomes`` in process, the app's own ``Server-Timing``
(``app;dur=``) median over ``--serve-repeat`` requests.

Writes bench/out/outcomes_store.json and prints markdown tables.
"""

from __future__ import annotations

import argparse
import io
import json
import os
import statistics
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
import pandas as pd

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from bench.bench_outcomes import canonical_bytes, episode_starts  # noqa: E402


def _episodes(df: pd.DataFrame, starts: np.ndarray) -> list:
    from models.episode import Episode

    cols = {c: df[c].to_numpy(dtype=np.float64) for c in df.columns}
    bounds = [*starts.tolist(), len(df)]
    out = []
    for i in range(len(starts)):
        lo, hi = bounds[i], bounds[i + 1]
        out.append(
            Episode(
                "vertical",
                cols["biceps_threshold"][lo],
                cols["triceps_threshold"][lo],
                cols["time_s"][lo:hi] - cols["time_s"][lo],
                cols["angle_deg"][lo:hi],
                cols["biceps_effort"][lo:hi],
                cols["triceps_effort"][lo:hi],
                index=i,
            )
        )
    return out


def _stored_db(tmp: Path, episodes: list):
    """A migrated SQLite database holding ``episodes`` (their outcomes removed again)."""
    from backend import migrate, patients, sessions
    from backend.db import Database, OutcomeRow
    from backend.ingest.types import IngestResult

    url = f"sqlite:///{tmp / 'upload.db'}"
    migrate.upgrade(url)
    db = Database(url)
    with db.session() as s:
        p = patients.create_patient("BENCH-UP", db=s)
        sess = sessions.store_session(
            p, IngestResult("canonical", "cd" * 32, 1, episodes), b"x", db=s, task="vertical"
        )
        ids = [e.id for e in sess.episodes]
        s.query(OutcomeRow).delete()
    return db, ids


def upload_cost(rows: int, repeat: int, tmp: Path) -> dict:
    import sqlalchemy as sa

    from backend.outcomes import store
    from models import outcomes as om

    data = canonical_bytes(rows)
    df = pd.read_csv(io.BytesIO(data))
    starts = episode_starts(df)
    episodes = _episodes(df, starts)
    db, ids = _stored_db(tmp, episodes)
    scratch = sa.Table(
        "bench_movement",
        sa.MetaData(),
        sa.Column("episode_id", sa.Integer),
        *(
            sa.Column(c, sa.String if c in ("direction", "driving_muscle") else sa.Float)
            for c in om.MOVEMENT_COLUMNS
        ),
    )
    scratch.create(db.engine)

    def store_json() -> None:
        with db.sessionmaker() as s:
            store.store(ids, episodes, db=s)
            s.flush()
            s.rollback()

    def store_rows() -> None:
        res = store.compute(episodes)
        rows = []
        for ep_id, table in zip(ids, om.movement_tables(res), strict=True):
            n = len(table["start_s"])
            rows += [{"episode_id": ep_id, **{c: table[c][k] for c in table}} for k in range(n)]
        with db.engine.begin() as conn:
            conn.execute(scratch.insert(), rows)
            conn.execute(scratch.delete())

    store_json()  # warm-up
    parse, as_json, as_rows = [], [], []
    for _ in range(repeat):
        t = time.perf_counter()
        pd.read_csv(io.BytesIO(data))
        parse.append(time.perf_counter() - t)
        t = time.perf_counter()
        store_json()
        as_json.append(time.perf_counter() - t)
        t = time.perf_counter()
        store_rows()
        as_rows.append(time.perf_counter() - t)
    movements = sum(o.movement_count for o in store.compute(episodes))
    db.dispose()
    p, j, r = (statistics.median(x) for x in (parse, as_json, as_rows))
    return {
        "rows": len(df),
        "megabytes": len(data) / 1e6,
        "episodes": len(episodes),
        "movements": movements,
        "read_csv_median_s": p,
        "store_json_median_s": j,
        "store_rows_median_s": r,
        "read_csv_min_s": min(parse),
        "store_json_min_s": min(as_json),
        "store_rows_min_s": min(as_rows),
        "ratio_median": j / p,
        "ratio_best": min(as_json) / min(parse),
    }


def serve_cost(repeat: int, tmp: Path) -> dict:
    from fastapi.testclient import TestClient

    from backend import patients, sessions
    from backend.app import create_app
    from backend.auth import service
    from backend.db import Database
    from backend.ingest.types import IngestResult
    from backend.migrate import upgrade
    from backend.settings import Settings
    from models.simulator import paper_grid, simulate_episodes

    settings = Settings(data_dir=tmp / "serve", env="test", _env_file=None)
    settings.ensure_data_dir()
    upgrade(settings.database_url)
    db = Database(settings.database_url)
    eps = simulate_episodes("vertical", paper_grid(), episodes_per_pair=10, duration_s=40.0)
    with db.session() as s:
        p = patients.create_patient("BENCH-SERVE", db=s)
        sessions.store_session(
            p, IngestResult("canonical", "ef" * 32, 1, eps), b"x", db=s, task="vertical"
        )
        pid = p.id
        secret, _ = service.create_key("bench", ["sessions:read"], db=s)
    app = create_app(settings, db)
    times, base, sizes = [], [], []

    def server_ms(r) -> float:  # noqa: ANN001
        r.raise_for_status()
        return float(r.headers["server-timing"].split("dur=")[1])

    with TestClient(app) as c:
        c.headers["X-API-Key"] = secret
        for _ in range(repeat + 2):
            # alternately: the outcomes answer, and the smallest guarded patient read
            # (GET /patients/{id}/ratings, none stored: guard, audit entry, two queries)
            r = c.get(f"/api/v1/patients/{pid}/outcomes", params={"task": "vertical"})
            times.append(server_ms(r))
            sizes.append(len(r.content))
            body = r.json()
            base.append(server_ms(c.get(f"/api/v1/patients/{pid}/ratings")))
    db.dispose()
    times, base = times[2:], base[2:]  # the first requests warm caches and imports
    return {
        "pairs": len(body["pairs"]),
        "episodes": sum(p["episodes"] for p in body["pairs"]),
        "server_ms_median": statistics.median(times),
        "server_ms_min": min(times),
        "server_ms_max": max(times),
        "baseline_ms_median": statistics.median(base),
        "baseline_ms_min": min(base),
        "bytes": sizes[-1],
    }


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--rows", type=int, default=1_000_000)
    ap.add_argument("--repeat", type=int, default=5)
    ap.add_argument("--serve-repeat", type=int, default=20)
    args = ap.parse_args()
    with tempfile.TemporaryDirectory() as d:
        up = upload_cost(args.rows, args.repeat, Path(d))
        sv = serve_cost(args.serve_repeat, Path(d))
    result = {"upload": up, "serve": sv, "load_average_1min": os.getloadavg()[0]}
    out = ROOT / "bench" / "out"
    out.mkdir(parents=True, exist_ok=True)
    (out / "outcomes_store.json").write_text(json.dumps(result, indent=2))
    print(
        f"{up['rows']:,} rows ({up['megabytes']:.1f} MB), {up['episodes']} episodes, "
        f"{up['movements']} movements; load {result['load_average_1min']:.1f}"
    )
    print("| case | median s | min s |")
    print("| --- | ---: | ---: |")
    print(f"| pandas.read_csv | {up['read_csv_median_s']:.3f} | {up['read_csv_min_s']:.3f} |")
    print(
        f"| outcomes at upload (compute + JSON rows + INSERT) | {up['store_json_median_s']:.3f} "
        f"| {up['store_json_min_s']:.3f} |"
    )
    print(
        f"| same, movements as one row each | {up['store_rows_median_s']:.3f} "
        f"| {up['store_rows_min_s']:.3f} |"
    )
    print(f"ratio: median {up['ratio_median']:.2f}x, best {up['ratio_best']:.2f}x")
    print(
        f"outcomes answer, {sv['pairs']} pairs x {sv['episodes']} episodes: server "
        f"median {sv['server_ms_median']:.1f} ms (min {sv['server_ms_min']:.1f}, max "
        f"{sv['server_ms_max']:.1f}), {sv['bytes']:,} bytes; the smallest guarded read "
        f"(GET /patients/{{id}}/ratings) median {sv['baseline_ms_median']:.1f} ms "
        f"(min {sv['baseline_ms_min']:.1f})"
    )


if __name__ == "__main__":
    main()
