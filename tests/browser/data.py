"""Session files for the browser tests, made here so the tests need nothing else."""

from __future__ import annotations

import math
import random


def good_csv(
    pairs=(
        (20, 20),
        (20, 35),
        (20, 50),
        (35, 20),
        (35, 35),
        (35, 50),
        (50, 20),
        (50, 35),
        (50, 50),
    ),
    episodes: int = 3,
    seconds: float = 10.0,
    hz: float = 20.0,
    seed: int = 7,
) -> bytes:
    """A canonical file: ``episodes`` episodes per threshold pair, thresholds in the file."""
    rng = random.Random(seed)
    lines = [
        "time_s,angle_deg,biceps_effort,triceps_effort,biceps_threshold,triceps_threshold,task,episode"
    ]
    n = int(seconds * hz)
    ep = 0
    for b, t in pairs:
        for _ in range(episodes):
            ep += 1
            phase = rng.uniform(0, 1)
            for i in range(n):
                x = i / hz
                angle = 70 + 55 * math.sin(2 * math.pi * (x / 5 + phase)) + rng.gauss(0, 2)
                bi = max(0.0, min(100.0, 25 + b * 0.4 + 15 * math.sin(x) + rng.gauss(0, 4)))
                tr = max(0.0, min(100.0, 20 + t * 0.3 + 12 * math.cos(x) + rng.gauss(0, 4)))
                lines.append(
                    f"{x:.2f},{max(0, min(135, angle)):.1f},{bi:.1f},{tr:.1f},{b},{t},vertical,{ep}"
                )
    return ("\n".join(lines) + "\n").encode()


def bad_csv() -> bytes:
    """A file with a word where a number belongs (line 4) and an effort out of range (line 7)."""
    rows = ["time_s,angle_deg,biceps_effort,triceps_effort,biceps_threshold,triceps_threshold"]
    for i in range(10):
        bi = "lots" if i == 2 else "12.5"
        tr = "250" if i == 5 else "8.0"
        rows.append(f"{i * 0.05:.2f},{30 + i},{bi},{tr},25,30")
    return ("\n".join(rows) + "\n").encode()
