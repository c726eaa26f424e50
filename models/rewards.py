"""Reward functions: named, pluggable functions of ``(s, a, s')``.

The paper (``shared/seed``, "Reward function design") rewards a threshold by how
close it sits to the effort difference the user actually produced::

    dE = |E_b - E_t|                  dominant minus opposing effort
    dominant = biceps if E_b >= E_t   (a tie counts as biceps-dominant)
    d  = |dE - th_dominant|
    r  = exp(-d / c)

``c`` is not given in the paper; it is a parameter (default 10 effort units)
recorded with every model.  The team reward is split so that the agents'
rewards sum to it: the dominant muscle's agent gets ``r``, the other 0.

Every function here works on numpy arrays in *device units* (angle in degrees,
efforts and thresholds 0-100) and broadcasts, so the backend's summary, the
dataset builder and the evaluators all call the same code.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import numpy as np

DEFAULT_C = 10.0


def paper_agent_rewards(
    biceps_effort: np.ndarray,
    triceps_effort: np.ndarray,
    biceps_threshold: np.ndarray | float,
    triceps_threshold: np.ndarray | float,
    *,
    c: float = DEFAULT_C,
) -> tuple[np.ndarray, np.ndarray]:
    """Per-agent rewards ``(r_biceps, r_triceps)``; they sum to the team reward."""
    if not c > 0:
        raise ValueError(f"reward constant c must be positive, got {c!r}")
    e_b = np.asarray(biceps_effort, dtype=np.float64)
    e_t = np.asarray(triceps_effort, dtype=np.float64)
    th_b = np.asarray(biceps_threshold, dtype=np.float64)
    th_t = np.asarray(triceps_threshold, dtype=np.float64)
    biceps_dominant = e_b >= e_t
    d_e = np.abs(e_b - e_t)
    th_dom = np.where(biceps_dominant, th_b, th_t)
    r = np.exp(-np.abs(d_e - th_dom) / c)
    zero = np.zeros_like(r)
    return np.where(biceps_dominant, r, zero), np.where(biceps_dominant, zero, r)


def paper_reward(
    biceps_effort: np.ndarray,
    triceps_effort: np.ndarray,
    biceps_threshold: np.ndarray | float,
    triceps_threshold: np.ndarray | float,
    *,
    c: float = DEFAULT_C,
) -> np.ndarray:
    """Team reward ``exp(-|dE - th_dominant| / c)`` in [0, 1]."""
    r_b, r_t = paper_agent_rewards(
        biceps_effort, triceps_effort, biceps_threshold, triceps_threshold, c=c
    )
    return r_b + r_t


AgentRewardFn = Callable[..., tuple[np.ndarray, np.ndarray]]


@dataclass(frozen=True)
class RewardSpec:
    """A named reward with its parameters, as recorded in a model's manifest."""

    name: str = "paper"
    params: dict[str, Any] = field(default_factory=lambda: {"c": DEFAULT_C})

    def agent_rewards(
        self,
        angle_deg: np.ndarray,
        biceps_effort: np.ndarray,
        triceps_effort: np.ndarray,
        biceps_threshold: np.ndarray | float,
        triceps_threshold: np.ndarray | float,
    ) -> tuple[np.ndarray, np.ndarray]:
        """Per-agent rewards computed on the current sample and the action."""
        fn = REWARDS.get(self.name)
        if fn is None:
            raise ValueError(f"unknown reward {self.name!r}; known: {sorted(REWARDS)}")
        return fn(
            angle_deg,
            biceps_effort,
            triceps_effort,
            biceps_threshold,
            triceps_threshold,
            **self.params,
        )

    def team_reward(self, *args: Any) -> np.ndarray:
        r_b, r_t = self.agent_rewards(*args)
        return r_b + r_t


def _paper(angle_deg, biceps_effort, triceps_effort, th_b, th_t, *, c: float = DEFAULT_C):  # noqa: ANN001
    # The paper's reward ignores the angle; it is a function of (s, a) only.
    return paper_agent_rewards(biceps_effort, triceps_effort, th_b, th_t, c=c)


#: Registry of reward functions by name: ``fn(angle, E_b, E_t, th_b, th_t, **params)``.
REWARDS: dict[str, AgentRewardFn] = {"paper": _paper}
