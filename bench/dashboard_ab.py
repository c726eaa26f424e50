"""The task view's cold loads on two (or more) source trees, alternated load by load.

    .venv/bin/python bench/dashboard_ab.py before=DIR,after=. [--repeat N] [--pairs 4,49]

On a shared machine the load changes from minute to minute, so a before/after comparison
made of two ``bench_dashboard.py`` runs compares two loads as much as two codes. Here each
tree (e.g. ``git archive <commit> | tar -x -C DIR``) gets its own ``exotune serve --demo``,
and every round opens the same address cold (a fresh browser profile) on each in turn,
measuring the milestones of ``bench_dashboard.load`` (heatmap and card visible, traces
interactive) and, for this tree's code, the time to draw the figures below the first when
scrolled to (docs/adr/0028). Prints every load with the 1-minute load average at its start,
then medians; writes bench/out/dashboard_ab.json.
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
import tempfile
from contextlib import ExitStack
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))
import bench.bench_dashboard as bd  # noqa: E402
from bench.common import server  # noqa: E402


def key_for(root: Path, data_dir: Path) -> str:
    cmd = [sys.executable, "-m", "backend.cli", "apikey", "create", "bench-ab"]
    for s in bd.SCOPES:
        cmd += ["--scope", s]
    env = {**os.environ, "EXOTUNE_DATA_DIR": str(data_dir), "PYTHONPATH": str(root)}
    out = subprocess.run(cmd, cwd=root, env=env, capture_output=True, text=True, check=True)
    return next(
        w
        for line in (out.stdout + out.stderr).splitlines()
        for w in line.split()
        if w.startswith("exk_")
    )


def main() -> None:
    ap = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    ap.add_argument("trees", help="label=DIR,label=DIR,...")
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--pairs", default="4,49", help="selections: 4 and/or 49")
    args = ap.parse_args()
    trees = {k: Path(v).resolve() for k, v in (a.split("=", 1) for a in args.trees.split(","))}
    sels = args.pairs.split(",")
    from playwright.sync_api import sync_playwright

    out: dict = {"machine": bd.machine(), "load_average_before": os.getloadavg(), "runs": {}}
    out["runs"] = {k: {s: [] for s in sels} for k in trees}
    with tempfile.TemporaryDirectory() as tmp, ExitStack() as stack, sync_playwright() as pw:
        bases = {}
        for k, root in trees.items():
            data_dir = Path(tmp) / f"data-{k}"
            base, _ = stack.enter_context(
                server(data_dir=data_dir, demo=True, root=root, env={"PYTHONPATH": str(root)})
            )
            bases[k] = (base, key_for(root, data_dir))
        n = [0]

        def context(k: str):
            n[0] += 1
            c = pw.chromium.launch_persistent_context(
                Path(tmp) / f"profile-{n[0]}",
                executable_path=bd.CHROMIUM,
                args=bd.ARGS,
                headless=True,
                viewport={"width": 1280, "height": 800},
                extra_http_headers={"Authorization": f"Bearer {bases[k][1]}"},
            )
            c.add_init_script(bd.MILESTONES_JS)
            return c

        for k in trees:  # one throw-away load per server (its imports and caches)
            c = context(k)
            page = c.new_page()
            bd.load(page, bases[k][0], bd.FOUR)
            page.wait_for_load_state("networkidle", timeout=120_000)
            c.close()
        for r in range(args.repeat):
            for s in sels:
                pairs = bd.FOUR if s == "4" else bd.ALL
                for k in trees:
                    c = context(k)
                    page = c.new_page()
                    la = os.getloadavg()[0]
                    tl, rest = [], []
                    first, dt, _ = bd.load(page, bases[k][0], pairs, tl, None, rest)
                    page.wait_for_load_state("networkidle", timeout=120_000)
                    c.close()
                    run = {"first_s": first, "traces_s": dt, "rest_s": rest[0] if rest else None}
                    out["runs"][k][s].append({**run, "load": la, "timeline_ms": tl[0]})
                    more = f", the rest scrolled to {rest[0]:.2f}" if rest else ""
                    print(
                        f"round {r + 1}, {s} pairs, {k}: heatmap and card {first:.2f} s, "
                        f"traces interactive {dt:.2f} s{more} (load {la:.1f})",
                        flush=True,
                    )
    out["load_average_after"] = os.getloadavg()
    la0, la1 = out["load_average_before"], out["load_average_after"]
    print(f"\nload average (1 min) before {la0[0]:.2f}, after {la1[0]:.2f}; medians:\n")
    print(
        "| selection | tree | heatmap and card, cold (s) | traces interactive, cold (s) | rest, scrolled to (s) |"
    )
    print("| --- | --- | --- | --- | --- |")
    for s in sels:
        for k in trees:
            rr = out["runs"][k][s]
            rest = [x["rest_s"] for x in rr if x["rest_s"] is not None]
            print(
                f"| {s} pairs | {k} | {statistics.median(x['first_s'] for x in rr):.2f} | {statistics.median(x['traces_s'] for x in rr):.2f} "
                f"| {f'{statistics.median(rest):.2f}' if rest else '–'} |"
            )
    dest = ROOT / "bench" / "out"
    dest.mkdir(parents=True, exist_ok=True)
    (dest / "dashboard_ab.json").write_text(json.dumps(out, indent=2))


if __name__ == "__main__":
    main()
