"""Report A/B: two checkouts' report answers, their servers side by side, called in turns.

    .venv/bin/python bench/bench_report_ab.py --base-root DIR --base-data DIR --data DIR [--calls N]

Each data directory is one ``bench_report.py --keep DIR`` prepared with its own
checkout (``--base-root``: e.g. ``git archive main | tar -x -C DIR``; ``--data``: this
checkout's). Both servers start, each answer is called once on each (the warm-up: the
assessment cache filled), then ``--calls`` times on each in turns (the order swapped
every round), so the machine's load falls on both alike. Prints the warm medians.
"""

from __future__ import annotations

import argparse
import statistics
import sys
import time
from pathlib import Path

import httpx

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))
from bench.bench_report import answers  # noqa: E402
from bench.common import api_key, server  # noqa: E402

#: The answers compared (the bundle with traces is left out: its code is not the report's).
COMPARED = (
    "report PDF (2 tasks, 2 pages)",
    "report PDF (1 task)",
    "report HTML (2 tasks)",
    "FHIR bundle",
)


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--base-root", type=Path, required=True, help="the other checkout")
    ap.add_argument("--base-data", type=Path, required=True, help="its prepared data directory")
    ap.add_argument("--data", type=Path, required=True, help="this checkout's data directory")
    ap.add_argument("--calls", type=int, default=7)
    args = ap.parse_args()
    cases = {n: p for n, p in answers(1).items() if n in COMPARED}  # the demo patient is 1
    with (
        server(data_dir=args.base_data.resolve(), root=args.base_root.resolve()) as (a, _pa),
        server(data_dir=args.data.resolve()) as (b, _pb),
        httpx.Client(base_url=a, timeout=120) as ca,
        httpx.Client(base_url=b, timeout=120) as cb,
    ):
        ca.headers["X-API-Key"] = api_key(a)
        cb.headers["X-API-Key"] = api_key(b)
        clients = {"base": ca, "this": cb}
        times: dict[tuple[str, str], list[float]] = {(n, k): [] for n in cases for k in clients}
        for path in cases.values():
            for c in clients.values():
                assert c.get(path).status_code == 200, path
        for i in range(args.calls):
            order = ("base", "this") if i % 2 == 0 else ("this", "base")
            for name, path in cases.items():
                for k in order:
                    t0 = time.perf_counter()
                    r = clients[k].get(path)
                    assert r.status_code == 200 and r.content, (k, path)
                    times[(name, k)].append(time.perf_counter() - t0)
    print("| answer | base warm median (s) | this checkout (s) | ratio |")
    print("| --- | ---: | ---: | ---: |")
    for name in cases:
        base, this = (statistics.median(times[(name, k)]) for k in ("base", "this"))
        print(f"| {name} | {base:.2f} | {this:.2f} | {this / base:.2f} |")
    return 0


if __name__ == "__main__":
    sys.exit(main())
