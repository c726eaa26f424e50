"""What the fitting view's rounds cost (``GET /patients/{id}/rounds``), against the card's
proposals in the same run (``docs/benchmarks.md``, "A fitting's rounds").

A real ``exotune serve`` records a fitting round by round over the API (the typical
profile, seeds 200+, 4 pairs of 2 episodes a round, until the stop rule fires or
``--rounds``; a short ``EXOTUNE_ROUND_GAP_S`` and a pause as long between rounds), then is
restarted on the same data, so every cache is empty, and times, ``--repeat`` times:

* ``card cold``: the card's ``POST .../proposals`` (count 4, seed 0) after a restart;
* ``rounds after the card``: the rounds right after it, as the fitting view asks (the
  newest round is the card's answer, kept; the earlier ones are computed);
* ``rounds warm``: the same rounds again;
* ``rounds cold``: the rounds after a restart, without the card first (every round).

``python bench/bench_rounds.py [--repeat 3] [--rounds 8]``
"""

from __future__ import annotations

import argparse
import statistics
import sys
import tempfile
import time
from pathlib import Path

import httpx

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))
from bench.common import api_key, machine, server  # noqa: E402
from bench.fitting_screenshots import round_files  # noqa: E402

TASK = "vertical"
GAP_S = 1.0


def record(base: str, headers: dict[str, str], max_rounds: int) -> tuple[int, int]:
    """A patient fitted over the API until the stop rule fires; (patient id, rounds)."""
    c = httpx.Client(base_url=f"{base}/api/v1", headers=headers, timeout=300)
    pid = c.post("/patients", json={"code": "BENCH-ROUNDS"}).raise_for_status().json()["id"]
    for rnd in range(max_rounds):
        answer = c.post(f"/patients/{pid}/proposals", json={"task": TASK}).raise_for_status()
        if answer.json()["stop"]:
            return pid, rnd
        pairs = [
            (p["biceps_threshold"], p["triceps_threshold"]) for p in answer.json()["proposals"]
        ]
        time.sleep(GAP_S + 0.5)  # the recording between rounds
        for f in round_files(pairs, rnd):
            c.post(
                f"/patients/{pid}/sessions",
                files={"file": (f["name"], f["buffer"], "text/csv")},
                data={"task": TASK},
            ).raise_for_status()
    return pid, max_rounds


def timed(c: httpx.Client, method: str, path: str, **kw) -> float:  # noqa: ANN003
    t0 = time.perf_counter()
    c.request(method, path, **kw).raise_for_status()
    return time.perf_counter() - t0


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--rounds", type=int, default=8)
    args = ap.parse_args()
    env = {"EXOTUNE_ROUND_GAP_S": str(GAP_S)}
    times: dict[str, list[float]] = {
        k: [] for k in ("card cold", "rounds after the card", "rounds warm", "rounds cold")
    }
    with tempfile.TemporaryDirectory() as tmp:
        data = Path(tmp) / "data"
        with server(env=env, data_dir=data) as (base, _):
            key = api_key(base)
            headers = {"X-API-Key": key}
            pid, rounds = record(base, headers, args.rounds)
        card = {"json": {"task": TASK}}
        for _ in range(args.repeat):
            with server(env=env, data_dir=data) as (base, _):
                c = httpx.Client(base_url=f"{base}/api/v1", headers=headers, timeout=300)
                times["card cold"].append(timed(c, "POST", f"/patients/{pid}/proposals", **card))
                q = {"params": {"task": TASK}}
                times["rounds after the card"].append(
                    timed(c, "GET", f"/patients/{pid}/rounds", **q)
                )
                times["rounds warm"].append(timed(c, "GET", f"/patients/{pid}/rounds", **q))
                got = c.get(f"/patients/{pid}/rounds", **q).json()["rounds"]
                assert len(got) == rounds and got[-1]["stop"], (len(got), rounds)
            with server(env=env, data_dir=data) as (base, _):
                c = httpx.Client(base_url=f"{base}/api/v1", headers=headers, timeout=300)
                q = {"params": {"task": TASK}}
                times["rounds cold"].append(timed(c, "GET", f"/patients/{pid}/rounds", **q))
    print(f"machine: {machine()}")
    print(f"{rounds} rounds, {rounds * 8} episodes; median (min-max) of {args.repeat} runs, s")
    for k, v in times.items():
        print(f"  {k:24s} {statistics.median(v):6.2f}  ({min(v):.2f}-{max(v):.2f})")


if __name__ == "__main__":
    main()
