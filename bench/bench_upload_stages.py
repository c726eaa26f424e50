"""Where an upload's time goes: the stages of a 1,000,000-row HTTP upload, on a real
server, against ``pandas.read_csv`` of the same bytes in the same run.

The server is ``exotune serve`` with the upload's stages wrapped to log their wall-clock
start and end (``python -m bench.bench_upload_stages serve ...``; the log's path is in
``EXOTUNE_STAGES_LOG``); the client uploads the file ``--repeat`` times and prints, per
upload, when each stage began and ended after the request was sent, in seconds and in
multiples of the run's best ``read_csv``. The stages: reading the multipart body
(``read_multipart``: the transfer, the line bound, the digest), ``ingest()``, the raw
file's insert, the outcome metrics (``serialised_rows``, in a helper thread while the
series are inserted), the whole store, the answer (``session_answer``), then the commit
and the response until the client has it.

Run: ``.venv/bin/python bench/bench_upload_stages.py [--rows N] [--repeat K]``.
"""

from __future__ import annotations

import argparse
import io
import os
import statistics
import sys
import tempfile
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

#: (module, function) of every stage timed, in the order an upload runs them
STAGES = (
    ("backend.api.upload", "read_multipart"),
    ("backend.sessions.service", "ingest"),
    ("backend.sessions.service", "insert_session_file"),
    ("backend.outcomes.store", "serialised_rows"),
    ("backend.sessions.service", "store_session"),
    ("backend.sessions", "session_answer"),
)


def _serve_instrumented() -> None:
    """``exotune serve`` with each of ``STAGES`` logging ``name start end`` (time.time)."""
    import functools
    import importlib
    import inspect
    import threading

    log = open(os.environ["EXOTUNE_STAGES_LOG"], "a", buffering=1)  # noqa: SIM115
    lock = threading.Lock()

    def write(name: str, t0: float) -> None:
        with lock:
            log.write(f"{name} {t0:.6f} {time.time():.6f}\n")

    for mod_name, name in STAGES:
        mod = importlib.import_module(mod_name)
        f = getattr(mod, name)
        if inspect.iscoroutinefunction(f):

            @functools.wraps(f)
            async def g(*a, _f=f, _n=name, **k):  # noqa: ANN001, ANN002, ANN003, ANN202
                t0 = time.time()
                try:
                    return await _f(*a, **k)
                finally:
                    write(_n, t0)
        else:

            @functools.wraps(f)
            def g(*a, _f=f, _n=name, **k):  # noqa: ANN001, ANN002, ANN003, ANN202
                t0 = time.time()
                try:
                    return _f(*a, **k)
                finally:
                    write(_n, t0)

        setattr(mod, name, g)
    # the route imported read_multipart by name
    import backend.api.sessions as sessions_api
    import backend.api.upload as upload_api

    sessions_api.read_multipart = upload_api.read_multipart
    from backend.cli import main

    main(sys.argv[1:])


def bench(rows: int, repeat: int) -> dict:
    import httpx
    import pandas as pd

    from bench.bench_serve import canonical_csv, time_it
    from bench.common import api_key, server

    data = canonical_csv(rows)
    parse = min(time_it(lambda: pd.read_csv(io.BytesIO(data)), max(repeat, 5)))
    uploads = []
    with tempfile.TemporaryDirectory() as tmp:
        log = Path(tmp) / "stages.log"
        env = {"EXOTUNE_STAGES_LOG": str(log)}
        with (
            server(env=env, module="bench.bench_upload_stages") as (base, _proc),
            httpx.Client(base_url=base, timeout=600) as c,
        ):
            c.headers["X-API-Key"] = api_key(base)
            for i in range(repeat):
                pid = c.post("/api/v1/patients", json={"code": f"STAGES-{i}"}).json()["id"]
                log.write_text("")
                t0 = time.time()
                r = c.post(
                    f"/api/v1/patients/{pid}/sessions",
                    files={"file": ("big.csv", data, "text/csv")},
                    data={"task": "vertical"},
                )
                t1 = time.time()
                if r.status_code != 201:
                    raise RuntimeError(f"upload answered {r.status_code}: {r.text[:300]}")
                stages = {}
                for line in log.read_text().splitlines():
                    name, a, b = line.split()
                    stages[name] = (float(a) - t0, float(b) - t0)
                stages["response"] = (stages["session_answer"][1], t1 - t0)
                uploads.append({"total_s": t1 - t0, "stages": stages})
                time.sleep(2)  # the background checkpoint of the last upload
    return {"rows": rows, "bytes": len(data), "read_csv_s": parse, "uploads": uploads}


def main() -> None:
    if sys.argv[1:2] == ["serve"]:
        _serve_instrumented()
        return
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--rows", type=int, default=1_000_000)
    ap.add_argument("--repeat", type=int, default=4)
    args = ap.parse_args()
    from bench.common import machine

    out = bench(args.rows, args.repeat)
    base = out["read_csv_s"]
    print(f"machine: {machine()}")
    print(f"read_csv best {base:.3f} s; load average {os.getloadavg()[0]:.1f}\n")
    names = [n for _, n in STAGES] + ["response"]
    print("| stage | " + " | ".join(f"upload {i + 1}" for i in range(len(out["uploads"]))) + " |")
    print("|---" * (len(out["uploads"]) + 1) + "|")
    for n in names:
        cells = []
        for u in out["uploads"]:
            a, b = u["stages"][n]
            cells.append(f"{a:.2f}-{b:.2f} s ({(b - a) / base:.1f}x)")
        print(f"| {n} | " + " | ".join(cells) + " |")
    totals = [u["total_s"] for u in out["uploads"]]
    print("| whole upload | " + " | ".join(f"{t:.2f} s ({t / base:.1f}x)" for t in totals) + " |")
    print(
        f"\nmedian upload {statistics.median(totals):.3f} s = {statistics.median(totals) / base:.2f}x"
    )


if __name__ == "__main__":
    main()
