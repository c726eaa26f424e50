"""The recording digest (ADR 0018): its share of ingesting a 1,000,000-row canonical file,
and migration 0009's fill of the stored sessions' digests.

Run: ``.venv/bin/python bench/bench_recording_digest.py [--rows N] [--sessions K] [--repeat R]``.
Prints a markdown table and writes ``bench/out/recording_digest.json``.
"""

from __future__ import annotations

import argparse
import json
import statistics
import sys
import tempfile
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))
from bench.bench_serve import canonical_csv  # noqa: E402
from bench.common import machine  # noqa: E402


def main() -> None:
    from backend import migrate, sessions
    from backend.db import Database, PatientRow
    from backend.ingest import UploadMeta, ingest
    from backend.ingest.recording import recording_sha256

    ap = argparse.ArgumentParser()
    ap.add_argument("--rows", type=int, default=1_000_000)
    ap.add_argument("--sessions", type=int, default=3, help="sessions stored for the fill")
    ap.add_argument("--repeat", type=int, default=5)
    args = ap.parse_args()
    data = canonical_csv(args.rows)
    meta = UploadMeta(task="vertical")
    ingest_s, digest_s = [], []
    for _ in range(args.repeat):
        t0 = time.perf_counter()
        result = ingest(data, meta)
        ingest_s.append(time.perf_counter() - t0)
        t0 = time.perf_counter()
        recording_sha256(result.episodes)
        digest_s.append(time.perf_counter() - t0)
    with tempfile.TemporaryDirectory() as tmp:
        url = f"sqlite:///{Path(tmp) / 'x.db'}"
        migrate.upgrade(url)
        db = Database(url)
        with db.session() as s:
            for i in range(args.sessions):
                p = PatientRow(code=f"P{i}")
                s.add(p)
                s.flush()
                sessions.import_session(p, "f.csv", data, meta, db=s)
        db.dispose()
        fill_s = []
        for _ in range(args.repeat):
            migrate.downgrade(url, "0008")
            t0 = time.perf_counter()
            migrate.upgrade(url, "0009")
            fill_s.append(time.perf_counter() - t0)
    med = statistics.median
    out = {
        "machine": machine(),
        "rows": args.rows,
        "bytes": len(data),
        "episodes": len(result.episodes),
        "ingest_s": ingest_s,
        "digest_s": digest_s,
        "sessions": args.sessions,
        "migration_0009_s": fill_s,
    }
    Path(__file__).parent.joinpath("out").mkdir(exist_ok=True)
    Path(__file__).parent.joinpath("out", "recording_digest.json").write_text(
        json.dumps(out, indent=1)
    )
    print(f"machine: {out['machine']}\n")
    print("| measure | best | median |\n|---|---|---|")
    print(
        f"| `ingest()` of {args.rows:,} rows ({len(data) / 2**20:.0f} MiB, "
        f"{len(result.episodes)} episodes), digest included | {min(ingest_s):.2f} s | "
        f"{med(ingest_s):.2f} s |"
    )
    print(
        f"| of which `recording_sha256` of its episodes | {min(digest_s) * 1000:.0f} ms | "
        f"{med(digest_s) * 1000:.0f} ms |"
    )
    print(
        f"| migration 0009 (column, unique index, fill) over {args.sessions} such sessions | "
        f"{min(fill_s):.2f} s | {med(fill_s):.2f} s |"
    )


if __name__ == "__main__":
    main()
