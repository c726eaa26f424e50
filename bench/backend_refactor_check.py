"""Before/after check of a refactor of backend/ (and the surrogate): the same answers.

    (cd OLD_CHECKOUT && python /path/to/bench/backend_refactor_check.py save before.pkl)
    python bench/backend_refactor_check.py save after.pkl
    python bench/backend_refactor_check.py compare before.pkl after.pkl

``save`` runs the code of the current directory, each part on a fresh temporary data
directory: ingestion of every test and design sample file and six mutations of each
(problems, warnings, episodes' digests, under three upload settings); the OpenAPI
schema (key order included); the tables' DDL for SQLite and PostgreSQL; traces and
summary of simulated episodes; the demo patient's report at a fixed time (the PDF's
pages as pixels at 60 dpi and as text, the HTML page, the FHIR bundle with traces, its ``authoredOn`` times left out:
when the demo was loaded);
and the pair surrogate's fit on six simulated data sets.  ``compare`` wants every part
equal, bit for bit (docs/benchmarks.md, "backend/: one piece of code per idea").
"""
# ruff: noqa: E402, I001

import sys

sys.path.insert(0, ".")

import datetime as dt
import glob
import hashlib
import json
import os
import pickle
import re
import subprocess
import tempfile
from pathlib import Path

import numpy as np


def _ingest() -> list:
    from backend.ingest import ingest
    from backend.ingest.types import IngestError, UploadMeta

    files = sorted(
        glob.glob("tests/backend/ingest/corpus/*")
        + glob.glob("tests/backend/ingest/samples/*")
        + glob.glob("docs/design/samples/*")
    )
    metas = (
        UploadMeta(),
        UploadMeta(task="reach", biceps_threshold=30, triceps_threshold=30),
        UploadMeta(on_bad_rows="skip"),
    )
    out = []
    for f in files:
        b = Path(f).read_bytes()
        variants = [
            b,
            b.replace(b",", b",x", 3),
            b.replace(b"1", b"inf", 5),
            b.replace(b"2", b"-300", 7),
            b.replace(b"\n", b"\n,,\n", 4),
            b.replace(b"3", b"", 9),
            b.replace(b"0", b"nan", 6),
        ]
        for i, v in enumerate(variants):
            for meta in metas:
                try:
                    r = ingest(v, meta)
                    got = [w.as_dict() for w in r.warnings] + [
                        (
                            e.task,
                            e.biceps_threshold,
                            e.triceps_threshold,
                            e.biceps_gain,
                            hashlib.sha256(np.asarray(e.angle_deg).tobytes()).hexdigest(),
                        )
                        for e in r.episodes
                    ]
                except IngestError as exc:
                    got = ["refused", exc.status] + [p.as_dict() for p in exc.problems]
                out.append((f, i, repr(meta), got))
    return out


def _openapi_and_ddl() -> dict:
    from sqlalchemy.dialects import postgresql, sqlite
    from sqlalchemy.schema import CreateIndex, CreateTable

    from backend.app import create_app
    from backend.db import Base

    ddl = []
    for d in (sqlite.dialect(), postgresql.dialect()):
        for t in Base.metadata.sorted_tables:
            ddl.append(str(CreateTable(t).compile(dialect=d)))
            ddl += [
                str(CreateIndex(i).compile(dialect=d))
                for i in sorted(t.indexes, key=lambda i: i.name or "")
            ]
    return {"openapi": json.dumps(create_app().openapi()), "ddl": ddl}


def _analysis() -> dict:
    from backend import analysis
    from models.simulator import simulate_episodes

    eps = simulate_episodes(
        ["vertical"], [(20.0, 30.0), (40.0, 25.0)], episodes_per_pair=3, duration_s=10.0, seed=4
    )
    for i, e in enumerate(eps):
        e.id = i  # type: ignore[misc]
    return {
        "traces": repr(analysis.traces(eps)) + repr(analysis.traces(eps, "normalized", points=20)),
        "summary": repr(analysis.summary(eps)),
    }


def _report(tmp: Path) -> dict:
    from backend import demo, patients
    from backend.db import Database
    from backend.report import collect, fhir, html, pdf
    from backend.settings import get_settings

    st = get_settings()
    db = Database(st.database_url)
    demo.seed_demo(db, st.data_dir)
    with db.session() as s:
        p = patients.get_patient_by_code(demo.DEMO_CODE, db=s)
        rep = collect.collect(p, db=s, now=dt.datetime(2026, 6, 1, tzinfo=dt.UTC))
        (tmp / "r.pdf").write_bytes(pdf.render(rep))
        page = html.render(rep, pdf_url="x", back_url="y", font_url=lambda n: n)
        # the one time a fresh database changes: when the stored recommendation was made
        bundle = re.sub(
            r'"authoredOn": "[^"]*"', '"authoredOn": "-"', json.dumps(fhir.bundle(rep, traces=True))
        )
    subprocess.run(
        ["pdftoppm", "-r", "60", "-png", str(tmp / "r.pdf"), str(tmp / "page")], check=True
    )
    subprocess.run(["pdftotext", "-layout", str(tmp / "r.pdf"), str(tmp / "r.txt")], check=True)
    pages = [hashlib.sha256(f.read_bytes()).hexdigest() for f in sorted(tmp.glob("page*.png"))]
    return {
        "pdf pages": pages,
        "pdf text": (tmp / "r.txt").read_text(),
        "html": page,
        "fhir": bundle,
    }


def _surrogate() -> list:
    from models.surrogate import fit_surrogate

    out = []
    for seed, n in enumerate([1, 3, 12, 40, 90, 200]):
        rng = np.random.default_rng(seed)
        pairs = rng.integers(10, 66, (n, 2)).astype(float)
        f = fit_surrogate(pairs, rng.normal(size=n) + pairs[:, 0] / 30, ((10, 65), (10, 65)))
        m, sd = f.posterior([[20, 20], [30, 45], [60, 15]])
        out.append((repr(f.hyper), m.tobytes(), sd.tobytes()))
    return out


def save(path: str) -> None:
    out = {"ingest": _ingest(), "analysis": _analysis(), "surrogate": _surrogate()}
    with tempfile.TemporaryDirectory() as d:
        os.environ["EXOTUNE_DATA_DIR"] = str(Path(d) / "data")
        subprocess.run(
            [sys.executable, "-m", "backend.cli", "db", "upgrade"], check=True, capture_output=True
        )
        out.update(_openapi_and_ddl())
        out.update(_report(Path(d)))
    Path(path).write_bytes(pickle.dumps(out))
    print(f"saved {path}: ingest {len(out['ingest'])} cases, {len(out['pdf pages'])} PDF pages")


def compare(a: str, b: str) -> None:
    before, after = pickle.loads(Path(a).read_bytes()), pickle.loads(Path(b).read_bytes())
    bad = [k for k in before if before[k] != after.get(k)]
    for k in before:
        print(f"{k:12s} {'differs' if k in bad else 'equal'}")
    sys.exit(1 if bad else 0)


if __name__ == "__main__":
    {"save": save, "compare": compare}[sys.argv[1]](*sys.argv[2:])
