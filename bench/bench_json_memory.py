"""Server memory under oversized JSON bodies (the security probe's finding): N requests at
once, each declaring and sending a large body without credentials to ``POST
/api/v1/patients`` and to ``POST /api/v1/auth/login``; the server's RSS before, its
peak during, and after; each answer's status and how much of its body went out first.

Run: ``.venv/bin/python bench/bench_json_memory.py [--mb 150] [--n 5] [--source DIR]``
(``--source``: the source tree whose server is measured, e.g. an export of an older
commit, ``git archive <commit> | tar -x -C DIR``). Prints a markdown table and writes
``bench/out/json_memory.json``.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))
from bench.bench_limits import post_raw, repeat_bytes  # noqa: E402
from bench.common import ROOT, machine, peak_rss_mib, rss_mib, server  # noqa: E402


def _reset_peak(pid: int) -> None:
    """VmHWM back to the current RSS (Linux: ``echo 5 > /proc/PID/clear_refs``)."""
    Path(f"/proc/{pid}/clear_refs").write_text("5")


def bench(mb: int, n: int, source: Path) -> dict:
    size = mb * 2**20
    body = b'{"code": "' + b"x" * 64
    out: dict[str, dict] = {}
    with server(root=source) as (base, proc):
        for path in ("/api/v1/patients", "/api/v1/auth/login"):
            time.sleep(1.0)
            before = rss_mib(proc.pid)
            _reset_peak(proc.pid)

            def one(_: int, path: str = path) -> dict:
                chunks = repeat_bytes(b"x", size, first=body)
                return post_raw(base, path, {}, size, chunks, content_type="application/json")

            with ThreadPoolExecutor(n) as pool:
                answers = list(pool.map(one, range(n)))
            peak = peak_rss_mib(proc.pid)
            time.sleep(1.0)
            out[f"{n} x {mb} MiB to {path}"] = {
                "statuses": sorted({a["status"] for a in answers}, key=str),
                "sent_mib_max": max(a["sent"] for a in answers) / 2**20,
                "seconds_max": max(a["seconds"] for a in answers),
                "rss_before_mib": before,
                "rss_peak_mib": peak,
                "rss_after_mib": rss_mib(proc.pid),
            }
    return out


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--mb", type=int, default=150)
    ap.add_argument("--n", type=int, default=5)
    ap.add_argument("--source", type=Path, default=ROOT)
    args = ap.parse_args()
    res = bench(args.mb, args.n, args.source.resolve())
    Path(__file__).parent.joinpath("out").mkdir(exist_ok=True)
    Path(__file__).parent.joinpath("out", "json_memory.json").write_text(
        json.dumps({"machine": machine(), "source": str(args.source), **res}, indent=1)
    )
    print(f"machine: {machine()}; source: {args.source}\n")
    print(
        "| case | answers | most sent before the answer | slowest answer | RSS before / peak / after |"
    )
    print("|---|---|---|---|---|")
    for name, r in res.items():
        print(
            f"| {name} | {', '.join(map(str, r['statuses']))} | {r['sent_mib_max']:.1f} MiB "
            f"| {r['seconds_max']:.2f} s | {r['rss_before_mib']:.0f} / {r['rss_peak_mib']:.0f}"
            f" / {r['rss_after_mib']:.0f} MiB |"
        )


if __name__ == "__main__":
    main()
