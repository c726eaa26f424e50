"""Proposals on a large patient (issue 27, finding 6): what ``POST
/api/v1/patients/{id}/proposals`` costs a real server whose patient holds many episodes,
and what a caller sending several at once gets.

Run: ``.venv/bin/python bench/bench_proposals_load.py [--before DIR] [--rounds 2]
[--per-pair 408] [--duration 3] [--files 10]``

The patient: the paper grid (7 x 7 pairs, 20..50 step 5), ``--per-pair`` simulated
episodes per pair (``models.simulator.simulate_episodes``, ``--duration`` seconds at
20 Hz each: short, so that 20,000 episodes upload in minutes), task ``vertical``,
written by ``backend.ingest.writers.to_canonical_csv`` in ``--files`` files (the same
bytes for every tree, kept in ``bench/out/proposals_load/``) and uploaded once per tree
into a data directory per tree kept there too (each run starts a fresh server on it: empty
in-process caches). Per run, with count 10:

(a) the first request (seed 0: cold, the process's first fit), (b) the same request
again, (c) six at once by one API key (seeds 1..6, none cached: each one's status and
time), (d) six at once by six API keys (seeds 11..16), (e) the web process's peak
resident memory (``VmHWM``) over the run. The keys hold only ``patients:read`` and
``recommendations:read`` (read scopes only, like the probe's key; such a key cannot make
keys: the six are issued by the admin). ``--before DIR``: another source tree (e.g. ``git
worktree add /tmp/before 24013fd``) run by this venv's Python with ``PYTHONPATH=DIR``
from ``DIR``, alternated with this tree (or ``--after DIR``) ``--rounds`` times; the
module each server imports is checked (``backend.__file__`` under the same environment)
and printed. Load averages are
printed per run: the machine may be shared. Prints a markdown table and writes
``bench/out/proposals_load.json``.

``--profile DATA_DIR`` (a data directory a run made for this tree): one cold
``backend.proposals.proposals_for`` on its patient in this process, its stages timed
(reading the outcomes, the evidence, the assessment), then another seed under cProfile.
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import time
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path
from typing import Any

import httpx

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))
from bench.common import ADMIN_PASSWORD, ROOT, machine, peak_rss_mib, rss_mib, server  # noqa: E402

OUT = ROOT / "bench" / "out" / "proposals_load"
TASK = "vertical"
CODE = "BENCH-LOAD"
READ_SCOPES = ["patients:read", "recommendations:read"]
PARALLEL = 6


def files(per_pair: int, duration: float, n_files: int) -> list[Path]:
    """The patient's upload files (written once; the same bytes for every tree)."""
    from backend.ingest.writers import to_canonical_csv
    from models.simulator import paper_grid, simulate_episodes

    d = OUT / f"csv-{per_pair}x{duration:g}s-{n_files}"
    paths = [d / f"part{i:02d}.csv" for i in range(n_files)]
    if all(p.exists() for p in paths):
        return paths
    d.mkdir(parents=True, exist_ok=True)
    eps = simulate_episodes(
        TASK, paper_grid(), episodes_per_pair=per_pair, duration_s=duration, seed=27
    )
    for i, p in enumerate(paths):
        part = eps[i::n_files]
        for j, e in enumerate(part):
            e.index = j
        p.write_bytes(to_canonical_csv(part))
    return paths


def _loadavg() -> str:
    return " ".join(Path("/proc/loadavg").read_text().split()[:3])


def _imports(source: Path, env: dict[str, str]) -> str:
    """Where ``backend`` comes from for a server run with ``env`` from ``source``."""
    return subprocess.run(
        [sys.executable, "-c", "import backend; print(backend.__file__)"],
        cwd=source,
        env={**os.environ, **env},
        capture_output=True,
        text=True,
        check=True,
    ).stdout.strip()


def _admin(c: httpx.Client) -> None:
    r = c.post("/api/v1/auth/login", json={"username": "admin", "password": ADMIN_PASSWORD})
    c.headers["Authorization"] = f"Bearer {r.raise_for_status().json()['access_token']}"


def _key(c: httpx.Client, name: str, scopes: list[str]) -> str:
    r = c.post("/api/v1/api-keys", json={"name": name, "scopes": scopes})
    return r.raise_for_status().json()["key"]


def _patient(c: httpx.Client, parts: list[Path]) -> tuple[int, float | None]:
    """The patient's id, uploading its files first if this data directory lacks them."""
    found = [
        p
        for p in c.get("/api/v1/patients", params={"q": CODE}).json()["items"]
        if p["code"] == CODE
    ]
    if found:
        return found[0]["id"], None
    pid = c.post("/api/v1/patients", json={"code": CODE}).raise_for_status().json()["id"]
    t = time.perf_counter()
    for p in parts:
        c.post(
            f"/api/v1/patients/{pid}/sessions",
            files={"file": (p.name, p.read_bytes(), "text/csv")},
            data={"task": TASK},
        ).raise_for_status()
    return pid, time.perf_counter() - t


def _ask(base: str, key: str, pid: int, seed: int) -> dict[str, Any]:
    t = time.perf_counter()
    with httpx.Client(base_url=base, timeout=3600, headers={"X-API-Key": key}) as c:
        r = c.post(
            f"/api/v1/patients/{pid}/proposals", json={"task": TASK, "count": 10, "seed": seed}
        )
    out: dict[str, Any] = {"status": r.status_code, "seconds": time.perf_counter() - t}
    if r.status_code == 200:
        body = r.json()
        out["episodes"] = body["episodes_recorded"]
        out["confirmation_field"] = "confirmation" in body  # only the tree after the change
    else:
        out["retry_after"] = r.headers.get("retry-after")
    return out


def _parallel(base: str, keys: list[str], pid: int, seeds: list[int]) -> dict[str, Any]:
    load = _loadavg()
    with ThreadPoolExecutor(len(seeds)) as pool:
        answers = list(
            pool.map(lambda ks: _ask(base, ks[0], pid, ks[1]), zip(keys, seeds, strict=True))
        )
    return {"load_before": load, "answers": answers}


def run(source: Path, label: str, parts: list[Path]) -> dict[str, Any]:
    env = {} if source == ROOT else {"PYTHONPATH": str(source)}
    data = OUT / f"data-{source.name}-{parts[0].parent.name}"  # one per tree
    res: dict[str, Any] = {"label": label, "source": str(source), "imports": _imports(source, env)}
    with server(env=env, data_dir=data, root=source) as (base, proc):
        with httpx.Client(base_url=base, timeout=3600) as c:
            _admin(c)
            pid, upload_s = _patient(c, parts)
            keys = [_key(c, f"probe-{i}", READ_SCOPES) for i in range(PARALLEL)]
        res["upload_s"] = upload_s
        res["rss_start_mib"] = rss_mib(proc.pid)
        Path(f"/proc/{proc.pid}/clear_refs").write_text("5")  # VmHWM from here
        res["load_start"] = _loadavg()
        res["cold"] = _ask(base, keys[0], pid, 0)
        res["again"] = _ask(base, keys[0], pid, 0)
        res["one_key"] = _parallel(base, [keys[0]] * PARALLEL, pid, list(range(1, 7)))
        res["six_keys"] = _parallel(base, keys, pid, list(range(11, 17)))
        res["rss_peak_mib"] = peak_rss_mib(proc.pid)
        res["rss_end_mib"] = rss_mib(proc.pid)
        res["load_end"] = _loadavg()
    return res


def _cell(a: dict[str, Any]) -> str:
    return f"{a['status']} {a['seconds']:.1f} s"


def _many(p: dict[str, Any]) -> str:
    ans = sorted(p["answers"], key=lambda a: (a["status"], a["seconds"]))
    return ", ".join(_cell(a) for a in ans)


def table(results: list[dict[str, Any]]) -> str:
    lines = [
        "| run | load at start / end | (a) first | (b) again | (c) 6 at once, one key "
        "| (d) 6 at once, six keys | (e) peak RSS |",
        "|---|---|---|---|---|---|---|",
    ]
    for r in results:
        lines.append(
            f"| {r['label']} | {r['load_start']} / {r['load_end']} | {_cell(r['cold'])} "
            f"| {_cell(r['again'])} | {_many(r['one_key'])} | {_many(r['six_keys'])} "
            f"| {r['rss_peak_mib']:.0f} MiB (start {r['rss_start_mib']:.0f}) |"
        )
    return "\n".join(lines)


def profile(data: Path, top: int) -> None:
    """One cold ``proposals_for`` on ``data``'s patient (this tree), its stages timed, then
    the same under cProfile (a fresh process's caches are empty: both are cold fits)."""
    import cProfile
    import pstats

    os.environ["EXOTUNE_DATA_DIR"] = str(data)
    import torch

    from backend import proposals
    from backend.cli.common import database
    from backend.outcomes.queries import episode_outcomes_of
    from backend.patients import get_all_patients
    from backend.recommendations import assessment, evidence

    torch.set_num_threads(1)  # as a request gets (backend/app.py)
    _, db = database()
    with db.sessionmaker() as s:
        (patient,), _ = get_all_patients(db=s, limit=1, offset=0, q=CODE)
        stages: dict[str, float] = {}

        def timed(name: str, fn: Any) -> Any:  # noqa: ANN401
            t = time.perf_counter()
            out = fn()
            stages[name] = time.perf_counter() - t
            return out

        timed("episode_outcomes_of", lambda: episode_outcomes_of(patient, TASK, db=s))
        ev = timed("load_evidence", lambda: evidence.load_evidence(patient, TASK, db=s))
        timed("assess_task (fit + assess)", lambda: assessment.assess_task(ev, seed=99))
        timed(
            "proposals_for (assessment cached)",
            lambda: proposals.proposals_for(patient, TASK, db=s, count=10, seed=99),
        )
        for k, v in stages.items():
            print(f"{k}: {v:.2f} s")
        prof = cProfile.Profile()
        prof.enable()
        proposals.proposals_for(patient, TASK, db=s, count=10, seed=98)
        prof.disable()
        pstats.Stats(prof).sort_stats("cumulative").print_stats(top)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--before", type=Path, help="the source tree before the change")
    ap.add_argument("--after", type=Path, default=ROOT, help="the tree after (default: this)")
    ap.add_argument("--rounds", type=int, default=1)
    ap.add_argument("--per-pair", type=int, default=408)  # 49 x 408 = 19,992 episodes
    ap.add_argument("--duration", type=float, default=3.0)
    ap.add_argument("--files", type=int, default=10)
    ap.add_argument("--profile", type=Path, help="profile one cold request on this data dir")
    args = ap.parse_args()
    if args.profile is not None:
        profile(args.profile.resolve(), 40)
        return
    t = time.perf_counter()
    parts = files(args.per_pair, args.duration, args.files)
    print(f"files: {len(parts)} in {time.perf_counter() - t:.0f} s", flush=True)
    order: list[tuple[Path, str]] = []
    for i in range(args.rounds):
        if args.before is not None:
            order.append((args.before.resolve(), f"before #{i + 1}"))
        order.append((args.after.resolve(), f"after #{i + 1}"))
    results = []
    for source, label in order:
        r = run(source, label, parts)
        print(
            f"{label}: imports {r['imports']}; upload {r['upload_s']}; "
            f"episodes {r['cold'].get('episodes')}",
            flush=True,
        )
        results.append(r)
        print(table([r]).splitlines()[-1], flush=True)
    OUT.parent.joinpath("proposals_load.json").write_text(
        json.dumps(
            {
                "machine": machine(),
                "args": {k: str(v) for k, v in vars(args).items()},
                "runs": results,
            },
            indent=1,
        )
    )
    print(f"\nmachine: {machine()}\n")
    print(table(results))


if __name__ == "__main__":
    main()
