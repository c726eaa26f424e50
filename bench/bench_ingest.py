"""Ingestion benchmark: ingest() against a plain pandas.read_csv of the same bytes.

    .venv/bin/python bench/bench_ingest.py [--rows 1000000] [--repeat 5]

Prints a markdown table and writes bench/out/ingest.json. Measured in the same
run: a generated canonical CSV (default 1,000,000 rows, ~1000 episodes through
the threshold columns), parsed by ``pandas.read_csv`` alone and by
``ingest()``; the peak memory of each (``ru_maxrss`` of a fresh subprocess,
so one measurement cannot inflate the other); and ingest() of a 5,000-row
research "model data" file (IMU columns, hand group) and a 5,000-row raw log.
"""

from __future__ import annotations

import argparse
import io
import json
import platform
import resource
import statistics
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pandas as pd

ROOT = Path(__file__).resolve().parents[1]
OUT = ROOT / "bench" / "out"
sys.path.insert(0, str(ROOT))

from backend.ingest import UploadMeta, ingest  # noqa: E402
from backend.ingest.writers import to_model_data_csv, to_raw_log  # noqa: E402

META = UploadMeta(task="vertical")
GRID = np.arange(20, 55, 5)


def canonical_csv(rows: int, per_episode: int = 1000, seed: int = 0) -> bytes:
    """Device-like canonical file: 20 Hz with jitter, integer efforts, 1-decimal angles."""
    rng = np.random.default_rng(seed)
    k = np.arange(rows) % per_episode
    ep = np.arange(rows) // per_episode
    t = np.round(k * 0.05 + rng.uniform(-0.004, 0.004, rows) * (k > 0), 3)
    ang = np.clip(
        np.round(67.5 + 60 * np.sin(np.arange(rows) / 40.0) + rng.normal(0, 1, rows), 1), 0, 135
    )
    df = pd.DataFrame(
        {
            "time_s": t,
            "angle_deg": ang,
            "biceps_effort": rng.integers(0, 100, rows),
            "triceps_effort": rng.integers(0, 100, rows),
            "biceps_threshold": GRID[ep % 7],
            "triceps_threshold": GRID[(ep // 7) % 7],
        }
    )
    buf = io.StringIO()
    df.to_csv(buf, index=False, lineterminator="\n")
    return buf.getvalue().encode()


class _Ep:
    def __init__(self, task, b, t, time_s, angle, bi, tri):
        self.task, self.biceps_threshold, self.triceps_threshold = task, b, t
        self.time_s, self.angle_deg, self.biceps_effort, self.triceps_effort = (
            time_s,
            angle,
            bi,
            tri,
        )
        self.biceps_gain = self.triceps_gain = None


def small_episodes(rows: int = 5000, per_episode: int = 250, seed: int = 1) -> list[_Ep]:
    rng = np.random.default_rng(seed)
    eps = []
    for i in range(rows // per_episode):
        t = np.cumsum(np.r_[0.0, rng.uniform(0.045, 0.055, per_episode - 1)])
        ang = np.round(np.clip(67 + 50 * np.sin(t), 0, 135), 1)
        eps.append(
            _Ep(
                "vertical",
                float(GRID[i % 7]),
                float(GRID[(i // 7) % 7]),
                t,
                ang,
                rng.integers(0, 100, per_episode).astype(float),
                rng.integers(0, 100, per_episode).astype(float),
            )
        )
    return eps


def timeit(fn, repeat: int) -> list[float]:
    out = []
    for _ in range(repeat):
        t0 = time.perf_counter()
        fn()
        out.append(time.perf_counter() - t0)
    return out


def _peak_kb() -> int:
    """Peak RSS of this process since exec (VmHWM; ru_maxrss of a forked child
    would also count the parent's pages at fork time)."""
    try:
        for line in Path("/proc/self/status").read_text().splitlines():
            if line.startswith("VmHWM:"):
                return int(line.split()[1])
    except OSError:
        pass
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss


def child(mode: str, path: str) -> None:
    data = Path(path).read_bytes()
    base = _peak_kb()
    if mode == "read_csv":
        df = pd.read_csv(io.BytesIO(data))
        n = len(df)
    elif mode == "ingest":
        r = ingest(data, META)
        n = sum(e.samples for e in r.episodes)
    else:
        n = 0
    peak = _peak_kb()
    print(json.dumps({"mode": mode, "rows": n, "base_kb": base, "peak_kb": peak}))


def peak_memory(mode: str, path: Path) -> dict:
    out = subprocess.run(
        [sys.executable, __file__, "--child", mode, str(path)],
        capture_output=True,
        text=True,
        check=True,
    )
    return json.loads(out.stdout.strip().splitlines()[-1])


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--rows", type=int, default=1_000_000)
    ap.add_argument("--repeat", type=int, default=5)
    ap.add_argument("--child", nargs=2, metavar=("MODE", "PATH"))
    a = ap.parse_args()
    if a.child:
        child(*a.child)
        return

    OUT.mkdir(parents=True, exist_ok=True)
    data = canonical_csv(a.rows)
    path = OUT / "canonical_bench.csv"
    path.write_bytes(data)

    # warm up both, then interleave the runs so drift hits both alike
    pd.read_csv(io.BytesIO(data))
    r = ingest(data, META)
    t_pd, t_in = [], []
    for _ in range(a.repeat):
        t_pd += timeit(lambda: pd.read_csv(io.BytesIO(data)), 1)
        t_in += timeit(lambda: ingest(data, META), 1)
    ratio_median = statistics.median(t_in) / statistics.median(t_pd)
    ratio_min = min(t_in) / min(t_pd)

    mem = {m: peak_memory(m, path) for m in ("baseline", "read_csv", "ingest")}

    model = to_model_data_csv(small_episodes(), seed=3)
    raw = to_raw_log(small_episodes(), gains=(10.0, 10.0), seed=3)
    rm, rr = ingest(model, META), ingest(raw, META)
    t_model = timeit(lambda: ingest(model, META), a.repeat)
    t_raw = timeit(lambda: ingest(raw, META), a.repeat)

    res = {
        "python": platform.python_version(),
        "pandas": pd.__version__,
        "numpy": np.__version__,
        "canonical": {
            "rows": a.rows,
            "bytes": len(data),
            "episodes": len(r.episodes),
            "read_csv_s": t_pd,
            "ingest_s": t_in,
            "ratio_median": ratio_median,
            "ratio_min": ratio_min,
            "peak_rss_mb": {m: v["peak_kb"] / 1024 for m, v in mem.items()},
        },
        "model_data": {
            "rows": 5000,
            "bytes": len(model),
            "episodes": len(rm.episodes),
            "ingest_s": t_model,
        },
        "raw": {"rows": 5000, "bytes": len(raw), "episodes": len(rr.episodes), "ingest_s": t_raw},
    }
    (OUT / "ingest.json").write_text(json.dumps(res, indent=2))

    med = statistics.median
    pk = res["canonical"]["peak_rss_mb"]
    print("| case | rows | MB | episodes | median s | min s | peak RSS MB |")
    print("| --- | ---: | ---: | ---: | ---: | ---: | ---: |")
    print(
        f"| pandas.read_csv (canonical) | {a.rows:,} | {len(data) / 1e6:.1f} | - | {med(t_pd):.3f} | {min(t_pd):.3f} | {pk['read_csv']:.0f} |"
    )
    print(
        f"| ingest() (canonical) | {a.rows:,} | {len(data) / 1e6:.1f} | {len(r.episodes)} | {med(t_in):.3f} | {min(t_in):.3f} | {pk['ingest']:.0f} |"
    )
    print(
        f"| ingest() model data (IMU + hand group) | 5,000 | {len(model) / 1e6:.2f} | {len(rm.episodes)} | {med(t_model):.4f} | {min(t_model):.4f} | - |"
    )
    print(
        f"| ingest() raw log (E/H interleaved) | 5,000 | {len(raw) / 1e6:.2f} | {len(rr.episodes)} | {med(t_raw):.4f} | {min(t_raw):.4f} | - |"
    )
    print()
    print(
        f"ratio ingest / read_csv: median {ratio_median:.2f}x, best-of {ratio_min:.2f}x "
        f"(limit 2.0x, stretch 1.5x); peak RSS of a fresh process with the bytes loaded and "
        f"nothing parsed: {pk['baseline']:.0f} MB"
    )
    print(f"wrote {OUT / 'ingest.json'}")


if __name__ == "__main__":
    main()
