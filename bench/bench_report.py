"""Report benchmark: the fitting report (PDF, HTML) and the FHIR export of the demo patient.

    .venv/bin/python bench/bench_report.py [--repeat N] [--keep DIR]

Prepares a data directory in this process: the demo patient (2 tasks x 49 pairs x 10
episodes x 800 samples, through the upload path), a small model per task trained with
the real trainer (tiny config: the report's cost does not depend on the model's size),
and an applied setting per task. Then starts ``exotune serve`` on it and times, over
HTTP with an API key, each answer from request to last byte: the PDF of both tasks
(two pages), the HTML page, the FHIR bundle without and with traces. The first call
of each is "cold" (a fresh server process: imports, caches empty), the median of the
next ``--repeat`` is "warm". Target: the report within 5 s. Prints a markdown table and
writes ``bench/out/report.json``. ``--keep DIR`` keeps the prepared data directory
(the screenshots in docs/screenshots were made from one).
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import sys
import tempfile
import time
from pathlib import Path

import httpx

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))
from bench.common import ADMIN_PASSWORD, api_key, machine, server  # noqa: E402

TARGET_S = 5.0
TINY = {
    "hidden_width": 16,
    "hidden_layers": 1,
    "batch_size": 64,
    "n_action_samples": 32,
    "max_steps": 60,
    "eval_interval": 20,
    "log_interval": 10,
    "replicates": 2,
    "eval_max_states": 256,
}


def prepare(data_dir: Path) -> int:
    """Demo patient, a model per task, an applied setting per task; returns the patient id."""
    from backend import migrate, patients
    from backend.auth import service as auth
    from backend.db import Database
    from backend.demo import DEMO_CODE, seed_demo
    from backend.recommendations import applied
    from backend.settings import Settings
    from backend.training import runner
    from backend.training import service as jobs

    for key in [k for k in os.environ if k.startswith("EXOTUNE_")]:
        del os.environ[key]
    settings = Settings(data_dir=data_dir, env="test", _env_file=None)
    settings.ensure_data_dir()
    migrate.upgrade(settings.database_url)
    db = Database(settings.database_url)
    with db.session() as s:
        admin = auth.create_user("admin", ADMIN_PASSWORD, "admin", db=s)
        admin_id = admin.id
    seed_demo(db, data_dir)
    with db.session() as s:
        patient = patients.get_patient_by_code(DEMO_CODE, db=s)
        assert patient is not None
        pid = patient.id
        job_ids = [j.id for j in jobs.create_jobs(patient, "all", TINY, db=s)]
    for job_id in job_ids:
        status = runner.run_job(db, settings, job_id)
        assert status == "succeeded", (job_id, status)
    with db.session() as s:
        patient = patients.get_patient(pid, db=s)
        for task, pair in (("vertical", (30.0, 30.0)), ("horizontal", (42.0, 27.0))):
            applied.record_applied(
                patient,
                db=s,
                task=task,
                biceps_threshold=pair[0],
                triceps_threshold=pair[1],
                source="manual",
                applied_by=f"user:{admin_id}",
            )
    db.dispose()
    return pid


def answers(pid: int) -> dict[str, str]:
    """The answers timed: name -> path."""
    return {
        "report PDF (2 tasks, 2 pages)": f"/api/v1/patients/{pid}/report",
        "report PDF (1 task)": f"/api/v1/patients/{pid}/report?task=vertical",
        "report HTML (2 tasks)": f"/api/v1/patients/{pid}/report?format=html",
        "FHIR bundle": f"/api/v1/patients/{pid}/fhir",
        "FHIR bundle with traces": f"/api/v1/patients/{pid}/fhir?traces=true",
    }


def timed(client: httpx.Client, path: str) -> tuple[float, int, int]:
    t0 = time.perf_counter()
    r = client.get(path)
    body = r.content
    return time.perf_counter() - t0, r.status_code, len(body)


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeat", type=int, default=5)
    ap.add_argument("--keep", type=Path, default=None, help="keep the data directory here")
    args = ap.parse_args()
    with tempfile.TemporaryDirectory() as tmp:
        data_dir = (args.keep or Path(tmp) / "data").resolve()
        t0 = time.perf_counter()
        pid = prepare(data_dir)
        prep_s = time.perf_counter() - t0
        cases = answers(pid)
        results = {}
        with (
            server(data_dir=data_dir) as (base, _proc),
            httpx.Client(base_url=base, timeout=120) as c,
        ):
            c.headers["X-API-Key"] = api_key(base)
            for name, path in cases.items():
                cold, status, size = timed(c, path)
                assert status == 200, (name, status)
                warm = [timed(c, path)[0] for _ in range(args.repeat)]
                results[name] = {
                    "cold_s": cold,
                    "warm_median_s": statistics.median(warm),
                    "warm_max_s": max(warm),
                    "bytes": size,
                }
    print(f"Machine: {machine()}; data prepared in {prep_s:.0f} s\n")
    print("| answer | cold (s) | warm median (s) | warm max (s) | size (KB) | target |")
    print("| --- | ---: | ---: | ---: | ---: | --- |")
    ok = True
    for name, r in results.items():
        is_report = name.startswith("report")
        met = max(r["cold_s"], r["warm_max_s"]) <= TARGET_S
        ok = ok and (met or not is_report)
        target = ("<= 5 s: " + ("met" if met else "MISSED")) if is_report else ""
        print(
            f"| {name} | {r['cold_s']:.2f} | {r['warm_median_s']:.2f} | {r['warm_max_s']:.2f} "
            f"| {r['bytes'] / 1024:.0f} | {target} |"
        )
    out = ROOT / "bench" / "out"
    out.mkdir(exist_ok=True)
    (out / "report.json").write_text(
        json.dumps({"machine": machine(), "repeat": args.repeat, "results": results}, indent=2)
    )
    return 0 if ok else 1


if __name__ == "__main__":
    sys.exit(main())
