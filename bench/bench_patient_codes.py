"""Patient codes: the look-alike check's cost, indexed skeleton against a scan (ADR 0016).

    .venv/bin/python bench/bench_patient_codes.py [--patients 20000] [--repeat 200]

On a migrated SQLite file with ``--patients`` patients (codes ``P-000001``...), times
in one run, alternately, ``--repeat`` times each:

- ``patients._refuse_taken_code`` for a free code: the skeleton of the new code
  (ICU) and one indexed query on ``patient.code_skeleton`` (what create and rename do);
- the scan it replaces: every code read and its skeleton computed in Python.

Also the first skeleton in a fresh process (ICU's import) and one skeleton warm.
Prints a markdown table and writes ``bench/out/patient_codes.json``.
"""

from __future__ import annotations

import argparse
import json
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from bench.common import machine  # noqa: E402


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--patients", type=int, default=20_000)
    ap.add_argument("--repeat", type=int, default=200)
    args = ap.parse_args()

    import datetime as dt

    from sqlalchemy import insert, select

    from backend import labels, migrate, patients
    from backend.db import Database, PatientRow

    first = subprocess.run(
        [
            sys.executable,
            "-c",
            "import time; t = time.perf_counter(); from backend.labels import code_skeleton; "
            "code_skeleton('P-000001'); print(time.perf_counter() - t)",
        ],
        cwd=ROOT,
        capture_output=True,
        text=True,
        check=True,
    )
    first_s = float(first.stdout)
    t = time.perf_counter()
    for i in range(1000):
        labels.code_skeleton(f"P-{i:06d}")
    one_us = (time.perf_counter() - t) / 1000 * 1e6

    with tempfile.TemporaryDirectory() as tmp:
        url = f"sqlite:///{Path(tmp) / 'codes.db'}"
        migrate.upgrade(url)
        db = Database(url)
        now = dt.datetime.now(dt.UTC)
        codes = [f"P-{i:06d}" for i in range(args.patients)]
        with db.session() as s:
            s.execute(
                insert(PatientRow),
                [
                    {"code": c, "code_skeleton": labels.code_skeleton(c), "created_at": now,
                     "updated_at": now}
                    for c in codes
                ],
            )  # fmt: skip
        indexed, scanned = [], []
        with db.session() as s:
            for k in range(args.repeat):
                new = f"Q-{k:06d}"
                t = time.perf_counter()
                patients._refuse_taken_code(new, db=s)
                indexed.append(time.perf_counter() - t)
                t = time.perf_counter()
                key = labels.code_skeleton(new)
                hit = any(
                    labels.code_skeleton(c) == key for c in s.scalars(select(PatientRow.code))
                )
                scanned.append(time.perf_counter() - t)
                assert not hit
        db.dispose()

    rows = {
        "first skeleton in a fresh process (ICU import), s": first_s,
        "one skeleton, warm, us": one_us,
        f"check a free code against {args.patients:,} patients, indexed, ms (median)": (
            statistics.median(indexed) * 1e3
        ),
        "same, scanning every code's skeleton, ms (median)": statistics.median(scanned) * 1e3,
    }
    print(f"Machine: {machine()}; {args.repeat} checks each, alternating\n")
    print("| measure | value |")
    print("| --- | ---: |")
    for name, v in rows.items():
        print(f"| {name} | {v:,.3f} |")
    out = ROOT / "bench" / "out"
    out.mkdir(exist_ok=True)
    (out / "patient_codes.json").write_text(
        json.dumps({"machine": machine(), "patients": args.patients, "results": rows}, indent=2)
    )
    return 0


if __name__ == "__main__":
    sys.exit(main())
