"""Demo and simulated data: simulator episodes written as real files and imported like uploads.

The demo patient follows the paper's design: two tasks, thresholds 20 to 50 in
steps of 5 for both muscles, 10 episodes per pair, 40 s per episode at 20 Hz.
Each file holds one biceps threshold's row of the grid (7 pairs, 70 episodes),
as a clinic would record it over several days. The simulator's ground truth is
written beside the data (``demo-truth.json``), never into the files.
"""

from __future__ import annotations

import datetime as dt
import json
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from backend import patients, sessions
from backend.db import Database
from backend.ingest import UploadMeta
from backend.ingest.writers import (
    to_annotated_lab_csv,
    to_canonical_csv,
    to_model_data_csv,
    to_raw_log,
)
from models.episode import Episode
from models.simulator import SimulatedEpisode, paper_grid, simulate_episodes

DEMO_CODE = "DEMO-001"
DEMO_TASKS = ("vertical", "horizontal")
FORMATS = ("canonical", "model-data", "raw")
#: Formats ``exotune simulate`` also writes on request (not in "all": they need annotations).
ANNOTATED_FORMAT = "annotated"

Progress = Callable[[int, int, str], None]


def write_format(episodes: Sequence[Episode], fmt: str, *, seed: int = 0) -> bytes:
    """Simulated episodes as the bytes of one file in ``fmt``."""
    if fmt == "canonical":
        return to_canonical_csv(episodes)
    if fmt == "model-data":
        return to_model_data_csv(episodes, seed=seed)
    if fmt == "raw":
        gains = (episodes[0].biceps_gain or 1.0, episodes[0].triceps_gain or 1.0)
        return to_raw_log(episodes, gains=gains, seed=seed)
    if fmt == ANNOTATED_FORMAT:
        return to_annotated_lab_csv(episodes)
    raise ValueError(
        f"unknown format {fmt!r}; choose one of {', '.join((*FORMATS, ANNOTATED_FORMAT))}"
    )


def truth_summary(episodes: Sequence[SimulatedEpisode]) -> list[dict[str, Any]]:
    """The per-episode scalar ground truth (JSON-able), for validating recommendations."""
    out = []
    for e in episodes:
        scalars = {
            k: (v if isinstance(v, str) else float(v))  # type: ignore[arg-type]  # numpy scalars
            for k, v in e.truth.items()
            if np.isscalar(v)
        }
        out.append(
            {
                "task": e.task,
                "biceps_threshold": e.biceps_threshold,
                "triceps_threshold": e.triceps_threshold,
                **scalars,
            }
        )
    return out


def pair_files(
    episodes: Sequence[SimulatedEpisode],
    pairs: Sequence[tuple[float, float]],
    *,
    task: str,
    fmt: str,
    prefix: str,
    seed: int = 0,
) -> list[tuple[str, bytes, int]]:
    """One file per pair of ``task``'s ``episodes``, what a fitting round records (``exotune
    simulate --pairs``): ``[(file name, bytes, episodes)]``, named ``<prefix>-<task>-B-T-<fmt>``."""
    ext = "log" if fmt == "raw" else "csv"
    out = []
    for b, t in pairs:
        group = [e for e in episodes if e.task == task and e.pair == (float(b), float(t))]
        name = f"{prefix}-{task}-{b:g}-{t:g}-{fmt}.{ext}"
        out.append((name, write_format(group, fmt, seed=seed), len(group)))
    return out


def demo_files(
    *,
    profile: str = "typical",
    seed: int = 7,
    episodes_per_pair: int = 10,
    duration_s: float = 40.0,
) -> tuple[list[tuple[str, str, bytes]], list[dict[str, Any]]]:
    """``[(task, file name, bytes)]`` for the demo patient, and the ground truth."""
    grid = paper_grid()
    episodes = simulate_episodes(
        DEMO_TASKS,
        grid,
        profile=profile,
        episodes_per_pair=episodes_per_pair,
        duration_s=duration_s,
        seed=seed,
    )
    files = []
    for task in DEMO_TASKS:
        for th_b in sorted({b for b, _ in grid}):
            eps = [e for e in episodes if e.task == task and e.biceps_threshold == th_b]
            files.append((task, f"{task}-biceps{th_b:g}.csv", to_canonical_csv(eps)))
    return files, truth_summary(episodes)


def seed_demo(
    db: Database, data_dir: Path, *, progress: Progress | None = None, **kwargs: Any
) -> bool:
    """Create the demo patient with its sessions unless it exists; True when created.

    Every file goes through ``sessions.import_session``, the upload path.
    """
    with db.session() as s:
        if patients.get_patient_by_code(DEMO_CODE, db=s) is not None:
            return False
    files, truth = demo_files(**kwargs)
    start = dt.date(2026, 1, 5)
    with db.session() as s:
        patient = patients.create_patient(
            DEMO_CODE,
            "Simulated patient (profile 'typical'): the paper's 7x7 threshold grid for two tasks.",
            db=s,
        )
        for i, (task, name, data) in enumerate(files):
            sessions.import_session(
                patient,
                name,
                data,
                UploadMeta(task=task),
                db=s,
                recorded_at=start + dt.timedelta(days=i),
                device_side="right",
                notes="simulated",
            )
            if progress:
                progress(i + 1, len(files), name)
    data_dir.mkdir(parents=True, exist_ok=True)
    (data_dir / "demo-truth.json").write_text(json.dumps(truth))
    return True
