"""The report's embedded fonts: PDF render time and size before and after (ADR 0016).

    .venv/bin/python bench/bench_report_fonts.py [--repeat 7] [--before REV]

Prepares, in a temporary SQLite database, a patient with two tasks on the paper's
7 x 7 grid (3 episodes per pair, 8 s each, through ``sessions.import_session``) and
collects its report once. Then renders the same ``Report`` alternately with the
report code of revision ``--before`` (Helvetica, read with ``git show`` and loaded
under other module names) and with today's (DejaVu Sans embedded), ``--repeat``
times each, for an ASCII code and for ``患者-测试-001`` with Cyrillic and Arabic task
labels. Also the cost of reading the fonts once per process (a fresh interpreter).
Prints a markdown table and writes ``bench/out/report_fonts.json``.
"""

from __future__ import annotations

import argparse
import json
import statistics
import subprocess
import sys
import tempfile
import time
import types
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from bench.common import machine  # noqa: E402

BEFORE = "24013fd"  # the last revision with Helvetica


def _load(rev: str, name: str, alias: str, replace: dict[str, str]) -> types.ModuleType:
    src = subprocess.run(
        ["git", "show", f"{rev}:backend/report/{name}.py"],
        cwd=ROOT,
        capture_output=True,
        text=True,
        check=True,
    ).stdout
    for a, b in replace.items():
        assert a in src, (name, a)
        src = src.replace(a, b)
    mod = types.ModuleType(alias)
    sys.modules[alias] = mod
    exec(compile(src, f"{rev}:{name}.py", "exec"), mod.__dict__)  # noqa: S102
    return mod


def old_pdf(rev: str) -> types.ModuleType:
    """Revision ``rev``'s ``pdf.py`` with its own ``figures.py`` and ``content.py``."""
    _load(rev, "figures", "bench_old_figures", {})
    _load(
        rev,
        "content",
        "bench_old_content",
        {"from backend.report.figures import": "from bench_old_figures import"},
    )
    return _load(
        rev,
        "pdf",
        "bench_old_pdf",
        {
            "from backend.report import content, figures": (
                "import bench_old_content as content, bench_old_figures as figures"
            )
        },
    )


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeat", type=int, default=7)
    ap.add_argument("--before", default=BEFORE)
    args = ap.parse_args()

    from backend import migrate, patients, sessions
    from backend.db import Database
    from backend.ingest import UploadMeta
    from backend.ingest.writers import to_canonical_csv
    from backend.report import collect
    from backend.report import pdf as new_pdf
    from models.simulator import simulate_episodes

    first = subprocess.run(
        [
            sys.executable,
            "-c",
            "import time; from reportlab.pdfbase import pdfmetrics; t = time.perf_counter(); "
            "from backend.report import fonts; fonts.register(); a = time.perf_counter() - t; "
            "t = time.perf_counter(); fonts.runs('患'); print(a, time.perf_counter() - t)",
        ],
        cwd=ROOT,
        capture_output=True,
        text=True,
        check=True,
    )
    latin_s, cjk_s = map(float, first.stdout.split())
    before = old_pdf(args.before)
    grid = [(b, t) for b in range(20, 51, 5) for t in range(20, 51, 5)]
    cases = {"ASCII code and labels": ("P-BENCH", "vertical", "horizontal"),
             "患者-测试-001, Cyrillic and Arabic labels": ("患者-测试-001", "подъём руки",
                                                        "رفع الذراع")}  # fmt: skip
    results: dict[str, dict[str, float]] = {}
    with tempfile.TemporaryDirectory() as tmp:
        url = f"sqlite:///{Path(tmp) / 'fonts.db'}"
        migrate.upgrade(url)
        db = Database(url)
        for name, (code, *tasks) in cases.items():
            with db.session() as s:
                p = patients.create_patient(code, db=s)
                for seed, task in enumerate(tasks, 1):
                    eps = simulate_episodes(
                        [task], grid, episodes_per_pair=3, duration_s=8.0, seed=seed
                    )
                    meta = UploadMeta(task=task)
                    sessions.import_session(p, f"{seed}.csv", to_canonical_csv(eps), meta, db=s)
            with db.session() as s:
                report = collect.collect(patients.get_patient(p.id, db=s), db=s)
            timings: dict[str, list[float]] = {"before": [], "after": []}
            sizes = {}
            for mod, key in ((before, "before"), (new_pdf, "after")):
                sizes[key] = len(mod.render(report))  # warm-up: imports, font files read
            for _ in range(args.repeat):
                for mod, key in ((before, "before"), (new_pdf, "after")):
                    t = time.perf_counter()
                    mod.render(report)
                    timings[key].append(time.perf_counter() - t)
            results[name] = {
                "before_median_s": statistics.median(timings["before"]),
                "after_median_s": statistics.median(timings["after"]),
                "before_kb": sizes["before"] / 1024,
                "after_kb": sizes["after"] / 1024,
            }
        db.dispose()

    print(
        f"Machine: {machine()}; {args.repeat} renders each, alternating; before = {args.before}\n"
    )
    print("| report (2 tasks, 2 pages) | before: Helvetica (s) | after: embedded (s) "
          "| before (KB) | after (KB) |")  # fmt: skip
    print("| --- | ---: | ---: | ---: | ---: |")
    for name, r in results.items():
        print(
            f"| {name} | {r['before_median_s']:.3f} | {r['after_median_s']:.3f} "
            f"| {r['before_kb']:.0f} | {r['after_kb']:.0f} |"
        )
    print(f"\nReading the fonts once per process: DejaVu Sans and Bold {latin_s:.2f} s "
          f"(ReportLab imported before), the CJK font on its first character {cjk_s:.2f} s")  # fmt: skip
    out = ROOT / "bench" / "out"
    out.mkdir(exist_ok=True)
    (out / "report_fonts.json").write_text(
        json.dumps(
            {
                "machine": machine(),
                "repeat": args.repeat,
                "results": results,
                "fonts_s": {"latin": latin_s, "cjk": cjk_s},
            },
            indent=2,
        )  # fmt: skip
    )
    return 0


if __name__ == "__main__":
    sys.exit(main())
