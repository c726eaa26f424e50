"""Service benchmarks: (a) HTTP upload of a 1,000,000-row canonical CSV against
``pandas.read_csv`` of the same bytes, with the server's RSS growth, and of the same
file ending in an empty line (an editor's or a spreadsheet's ending); (b) traces
for one task of the demo patient (49 pairs x 10 episodes x 800 samples); (c) one
200 MB upload, the web process's peak RSS.

Run: ``.venv/bin/python bench/bench_serve.py [--rows N] [--repeat K] [--big-mb M] [--no-traces]``.
Prints a markdown table and writes ``bench/out/serve.json``.
"""

from __future__ import annotations

import argparse
import io
import json
import statistics
import sys
import time
from pathlib import Path

import httpx
import numpy as np
import pandas as pd

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))
from bench.common import api_key, machine, peak_rss_mib, rss_mib, server  # noqa: E402


def canonical_csv(rows: int, episode_len: int = 1000, seed: int = 0) -> bytes:
    """A canonical file with thresholds changing every ``episode_len`` rows."""
    rng = np.random.default_rng(seed)
    n_ep = -(-rows // episode_len)
    step = np.arange(rows) % episode_len
    ep = np.arange(rows) // episode_len
    grid = np.arange(20, 55, 5)
    th_b = grid[ep % 7][:rows]
    th_t = grid[(ep // 7) % 7][:rows]
    df = pd.DataFrame(
        {
            "time_s": np.round(step * 0.05 + rng.uniform(-0.002, 0.002, rows), 4).clip(0)
            + step * 1e-6,
            "angle_deg": np.round(60 + 50 * np.sin(step / 40.0) + rng.normal(0, 1, rows), 1).clip(
                0, 135
            ),
            "biceps_effort": rng.integers(0, 90, rows),
            "triceps_effort": rng.integers(0, 90, rows),
            "biceps_threshold": th_b,
            "triceps_threshold": th_t,
        }
    )
    del n_ep
    return df.to_csv(index=False).encode()


def time_it(fn, repeat: int) -> list[float]:
    out = []
    for _ in range(repeat):
        t0 = time.perf_counter()
        fn()
        out.append(time.perf_counter() - t0)
    return out


#: the upload variants of (a): what follows the plain file's last line
TAILS = {"plain": b"", "one empty line": b"\n"}


def bench_upload(rows: int, repeat: int, tail: bytes = b"") -> dict:
    """(a) on a server of its own (its peak RSS is its own), the file followed by ``tail``."""
    data = canonical_csv(rows) + tail
    parse = time_it(lambda: pd.read_csv(io.BytesIO(data)), repeat)
    uploads, statuses = [], []
    with server() as (base, proc), httpx.Client(base_url=base, timeout=600) as c:
        c.headers["X-API-Key"] = api_key(base)
        rss_start = rss_mib(proc.pid)
        for i in range(repeat):
            pid = c.post("/api/v1/patients", json={"code": f"BENCH-{i}"}).json()["id"]
            t0 = time.perf_counter()
            r = c.post(
                f"/api/v1/patients/{pid}/sessions",
                files={"file": ("big.csv", data, "text/csv")},
                data={"task": "vertical"},
            )
            uploads.append(time.perf_counter() - t0)
            statuses.append(r.status_code)
            episodes = len(r.json()["episodes"]) if r.status_code == 201 else None
        rss = peak_rss_mib(proc.pid)
    best_parse, best_up = min(parse), min(uploads)
    growth = rss - rss_start
    return {
        "rows": rows,
        "bytes": len(data),
        "episodes": episodes,
        "statuses": statuses,
        "read_csv_s": parse,
        "upload_s": uploads,
        "ratio_best": best_up / best_parse,
        "ratio_median": statistics.median(uploads) / statistics.median(parse),
        "server_peak_rss_mib": rss,
        "server_rss_before_mib": rss_start,
        "server_rss_growth_mib": growth,
        "growth_per_file_size": growth / (len(data) / 2**20),
    }


def bench_big_upload(mb: int) -> dict:
    """One upload of a canonical file of about ``mb`` MB (the default limit is 200 MB):
    the web process's peak RSS while it is stored."""
    rows = int(mb * 1e6 / 28.3)  # canonical_csv writes ~28.3 bytes a row
    data = canonical_csv(rows)
    with server() as (base, proc), httpx.Client(base_url=base, timeout=1200) as c:
        c.headers["X-API-Key"] = api_key(base)
        pid = c.post("/api/v1/patients", json={"code": "BIG"}).json()["id"]
        before = rss_mib(proc.pid)
        t0 = time.perf_counter()
        r = c.post(
            f"/api/v1/patients/{pid}/sessions",
            files={"file": ("big.csv", data, "text/csv")},
            data={"task": "vertical"},
        )
        took = time.perf_counter() - t0
        peak = peak_rss_mib(proc.pid)
    return {
        "rows": rows,
        "bytes": len(data),
        "status": r.status_code,
        "seconds": took,
        "server_rss_before_mib": before,
        "server_peak_rss_mib": peak,
    }


def bench_traces(repeat: int) -> dict:
    """Server time (``Server-Timing``) of the 49-pair traces answer, at full resolution and
    binned to 200 points per pair (the dashboard's small panels): the first request computes
    it, the next ``repeat`` are answered from the kept answer (same data, same key)."""
    with server(demo=True) as (base, _proc), httpx.Client(base_url=base, timeout=120) as c:
        c.headers["X-API-Key"] = api_key(base)
        pid = c.get("/api/v1/patients", params={"q": "DEMO"}).json()["items"][0]["id"]

        def timed(params: dict) -> tuple[list[float], int]:
            ms, size = [], 0
            for _ in range(repeat + 1):
                r = c.get(
                    f"/api/v1/patients/{pid}/traces",
                    params={"task": "vertical", **params},
                    headers={"Accept-Encoding": "gzip"},
                )
                assert r.status_code == 200, r.text
                ms.append(float(r.headers["server-timing"].split("dur=")[1]))
                size = r.num_bytes_downloaded
            assert len(r.json()["pairs"]) == (4 if "pairs" in params else 49)
            return ms, size

        full_ms, full_bytes = timed({})
        binned_ms, binned_bytes = timed({"points": 200})
        four_ms, _ = timed({"pairs": "20-20,20-25,30-30,50-50"})
        auth = auth_cost(c, pid, repeat=200)
    return {
        "auth": auth,
        "pairs": 49,
        "full_first_ms": full_ms[0],
        "full_kept_ms": full_ms[1:],
        "full_json_bytes": full_bytes,
        "binned_first_ms": binned_ms[0],
        "binned_kept_ms": binned_ms[1:],
        "binned_json_bytes": binned_bytes,
        "four_pairs_first_ms": four_ms[0],
        "four_pairs_kept_ms": four_ms[1:],
    }


def auth_cost(c: httpx.Client, pid: int, repeat: int) -> dict:
    """Median wall time of a tiny call without credentials (health) and with an API key
    (guard, key digest lookup, patient check, audit entry), interleaved in one loop."""
    times: dict[str, list[float]] = {"health (no credentials)": [], "tasks (API key)": []}
    for _ in range(repeat):
        for name, path in (
            ("health (no credentials)", "/api/v1/health"),
            ("tasks (API key)", f"/api/v1/patients/{pid}/tasks"),
        ):
            t0 = time.perf_counter()
            r = c.get(path)
            times[name].append(time.perf_counter() - t0)
            assert r.status_code == 200, r.text
    return {k: statistics.median(v) * 1000 for k, v in times.items()}


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--rows", type=int, default=1_000_000)
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--big-mb", type=int, default=200, help="one upload of this size (0: skip)")
    ap.add_argument("--no-traces", action="store_true", help="skip (b)")
    args = ap.parse_args()
    ups = {name: bench_upload(args.rows, args.repeat, tail) for name, tail in TAILS.items()}
    up = ups["plain"]
    big = bench_big_upload(args.big_mb) if args.big_mb else None
    tr = None if args.no_traces else bench_traces(max(args.repeat, 5))
    out = {"machine": machine(), "upload": up, "uploads": ups, "big_upload": big, "traces": tr}
    Path(__file__).parent.joinpath("out").mkdir(exist_ok=True)
    Path(__file__).parent.joinpath("out", "serve.json").write_text(json.dumps(out, indent=1))
    print(f"machine: {out['machine']}\n")
    print("| benchmark | result | target |\n|---|---|---|")
    print(
        f"| (a) `pandas.read_csv`, {up['rows']:,} rows ({up['bytes'] / 2**20:.0f} MiB) | "
        f"best {min(up['read_csv_s']):.2f} s, median {statistics.median(up['read_csv_s']):.2f} s | |"
    )
    print(
        f"| (a) HTTP upload of the same file ({up['episodes']} episodes, status {up['statuses'][0]}) | "
        f"best {min(up['upload_s']):.2f} s, median {statistics.median(up['upload_s']):.2f} s | |"
    )
    print(
        f"| (a) ratio upload / parse | best {up['ratio_best']:.2f}x, median {up['ratio_median']:.2f}x | "
        f"5-6x (the file validated before the 201; 2.0x retired) |"
    )
    print(
        f"| (a) server RSS before the first upload / peak | {up['server_rss_before_mib']:.0f} / "
        f"{up['server_peak_rss_mib']:.0f} MiB | |"
    )
    print(
        f"| (a) server RSS growth during upload | {up['server_rss_growth_mib']:.0f} MiB = "
        f"{up['growth_per_file_size']:.1f}x the file | <= 4x |"
    )
    for name, u in ups.items():
        if name == "plain":
            continue
        print(
            f"| (a) the same file + {name}: upload (status {u['statuses'][0]}) / RSS growth | "
            f"best {min(u['upload_s']):.2f} s, median {statistics.median(u['upload_s']):.2f} s / "
            f"{u['server_rss_growth_mib']:.0f} MiB = {u['growth_per_file_size']:.1f}x the file | "
            "as the plain file |"
        )
    if big:
        print(
            f"| (c) one {big['bytes'] / 1e6:.0f} MB upload ({big['rows']:,} rows, status "
            f"{big['status']}, {big['seconds']:.1f} s): web process peak RSS | "
            f"{big['server_peak_rss_mib']:.0f} MiB (before: {big['server_rss_before_mib']:.0f}) | "
            "< 1536 MiB |"
        )
    if tr is None:
        return
    med = statistics.median
    print(
        f"| (b) traces, one demo task, 49 pairs: server time, computed / kept | "
        f"{tr['full_first_ms']:.0f} ms / median {med(tr['full_kept_ms']):.0f} ms | < 100 ms |"
    )
    print(
        f"| (b) the same binned to 200 points per pair, computed / kept | "
        f"{tr['binned_first_ms']:.0f} ms / median {med(tr['binned_kept_ms']):.0f} ms | |"
    )
    print(
        f"| (b) 4 pairs, computed / kept | {tr['four_pairs_first_ms']:.0f} ms / "
        f"median {med(tr['four_pairs_kept_ms']):.0f} ms | |"
    )
    print(
        f"| (b) answer size (gzip), full / binned | {tr['full_json_bytes'] / 2**20:.2f} / "
        f"{tr['binned_json_bytes'] / 2**20:.2f} MiB | |"
    )
    for name, ms in tr["auth"].items():
        print(f"| auth cost: median wall time of {name} | {ms:.1f} ms | |")


if __name__ == "__main__":
    main()
