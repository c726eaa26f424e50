"""Episodes -> joint transitions ``(s, a, r, s')`` for offline MQF.

Input: a list of :class:`Episode` (device units: angle in degrees,
efforts and thresholds 0-100), one per recorded episode.  Output: a
:class:`TransitionSet` of float32 arrays.

* State ``s = (angle/135, E_b/100, E_t/100)`` (+ task one-hot for a combined
  model when ``task_onehot``).
* Action: the episode's pair scaled per muscle to [-1, 1] from the span of
  values present in the data (the *trained range*).  Fewer than two distinct
  values of a threshold raises :class:`InsufficientThresholdsError`.
* Transition ``t -> t+k`` for every ``t`` with ``t+k`` inside the episode
  (``k = decision_interval``).  The end of a recording is a *time-out*: every
  transition bootstraps; the last ``k`` samples of an episode are not sources
  because they have no successor.  ``timeouts`` marks each episode's last
  transition (information only, never used to cut bootstrapping).
* Rewards come from :mod:`models.rewards` as functions of ``(s, a, s')``: the
  source sample, the action and the successor (with each episode's resting
  bands and low-drive flags from :mod:`models.outcomes`, which the clinical reward needs).
* Train/validation splits are by episode, stratified by recorded pair.
"""

from __future__ import annotations

import hashlib
import json
from collections.abc import Iterable, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from models.config import MQFConfig
from models.episode import Episode
from models.outcomes import low_drive, resting_bands
from models.rewards import RewardSpec, Samples


class InsufficientThresholdsError(ValueError):
    """The data holds fewer than two distinct values of a threshold."""


class EmptyDatasetError(ValueError):
    """No episode has at least two samples (nothing to learn from)."""


@dataclass(frozen=True)
class Scaling:
    """State and action scaling; stored in every model's manifest."""

    angle_scale: float
    effort_scale: float
    biceps_range: tuple[float, float]  # trained range (min, max present in the data)
    triceps_range: tuple[float, float]
    tasks: tuple[str, ...] = ()  # one-hot order when task_onehot, else ()

    @property
    def state_dim(self) -> int:
        return 3 + len(self.tasks)

    def scale_states(
        self, angle: np.ndarray, e_b: np.ndarray, e_t: np.ndarray, task: str | None = None
    ) -> np.ndarray:
        cols = [
            np.asarray(angle, np.float64) / self.angle_scale,
            np.asarray(e_b, np.float64) / self.effort_scale,
            np.asarray(e_t, np.float64) / self.effort_scale,
        ]
        n = len(cols[0])
        if self.tasks:
            onehot = np.zeros((n, len(self.tasks)))
            if task is not None:
                if task not in self.tasks:
                    raise ValueError(
                        f"task {task!r} not among the model's tasks {list(self.tasks)}"
                    )
                onehot[:, self.tasks.index(task)] = 1.0
            cols.extend(onehot.T)
        return np.stack(cols, axis=1).astype(np.float32)

    def scale_actions(self, th_b: np.ndarray | float, th_t: np.ndarray | float) -> np.ndarray:
        (lb, hb), (lt, ht) = self.biceps_range, self.triceps_range
        ab = 2.0 * (np.asarray(th_b, np.float64) - lb) / (hb - lb) - 1.0
        at = 2.0 * (np.asarray(th_t, np.float64) - lt) / (ht - lt) - 1.0
        return np.stack(np.broadcast_arrays(ab, at), axis=-1).astype(np.float32)

    def unscale_action(self, a: np.ndarray, muscle: int) -> np.ndarray:
        lo, hi = (self.biceps_range, self.triceps_range)[muscle]
        return lo + (np.asarray(a, np.float64) + 1.0) * 0.5 * (hi - lo)

    def to_dict(self) -> dict[str, Any]:
        return {
            "angle_scale": float(self.angle_scale),
            "effort_scale": float(self.effort_scale),
            "biceps_range": [float(x) for x in self.biceps_range],
            "triceps_range": [float(x) for x in self.triceps_range],
            "tasks": list(self.tasks),
        }

    @classmethod
    def from_dict(cls, d: dict[str, Any]) -> Scaling:
        return cls(
            float(d["angle_scale"]),
            float(d["effort_scale"]),
            tuple(map(float, d["biceps_range"])),  # type: ignore[arg-type]
            tuple(map(float, d["triceps_range"])),  # type: ignore[arg-type]
            tuple(str(t) for t in d.get("tasks", ())),
        )  # type: ignore[arg-type]


def threshold_ranges(episodes: Sequence[Episode]) -> dict[str, tuple[float, float]]:
    """Each muscle's (min, max) threshold present: the rule for data a model can learn from.

    Raises :class:`EmptyDatasetError` without episodes and
    :class:`InsufficientThresholdsError` with fewer than two distinct values of a threshold.
    """
    if not episodes:
        raise EmptyDatasetError(
            "no episodes given: record at least two episodes with different thresholds"
        )
    rng = {}
    for name, values in (
        ("biceps", [e.biceps_threshold for e in episodes]),
        ("triceps", [e.triceps_threshold for e in episodes]),
    ):
        distinct = sorted(set(values))
        if len(distinct) < 2:
            got = f"only {distinct[0]:g}" if distinct else "none"
            raise InsufficientThresholdsError(
                f"the data holds fewer than two distinct {name} thresholds ({got}); record episodes at "
                f"two or more {name} threshold values (e.g. 20 and 50) so the model has a range to learn over"
            )
        rng[name] = (float(distinct[0]), float(distinct[-1]))
    return rng


def make_scaling(
    episodes: list[Episode], config: MQFConfig, tasks: tuple[str, ...] = ()
) -> Scaling:
    """Trained range = span of the thresholds present; clear error if degenerate."""
    rng = threshold_ranges(episodes)
    return Scaling(
        config.angle_scale,
        config.effort_scale,
        rng["biceps"],
        rng["triceps"],
        tasks if config.task_onehot else (),
    )


@dataclass
class TransitionSet:
    """Joint transitions, float32, aligned by index (row i of every array is one transition)."""

    states: np.ndarray  # [n, S]
    actions: np.ndarray  # [n, 2] scaled to [-1, 1]
    rewards: np.ndarray  # [n, 2] per-agent rewards (biceps, triceps); they sum to the team reward
    next_states: np.ndarray  # [n, S]
    episode_index: np.ndarray  # [n] int64 index into `episodes`
    timeouts: np.ndarray  # [n] bool, last transition of its episode (bootstrapping still applies)
    episodes: list[Episode] = field(default_factory=list)

    def __len__(self) -> int:
        return len(self.actions)

    def subset(self, episode_positions: np.ndarray) -> TransitionSet:
        keep = np.isin(self.episode_index, episode_positions)
        return TransitionSet(
            self.states[keep],
            self.actions[keep],
            self.rewards[keep],
            self.next_states[keep],
            self.episode_index[keep],
            self.timeouts[keep],
            self.episodes,
        )


def reward_spec(config: MQFConfig) -> RewardSpec:
    return RewardSpec.make(config.reward, c=config.reward_c)


def episode_samples(ep: Episode, idx: np.ndarray) -> Samples:
    """The samples ``idx`` of one episode, with its resting bands and low-drive flags (for the
    rewards)."""
    rest_b, high_b = resting_bands(ep.biceps_effort)
    rest_t, high_t = resting_bands(ep.triceps_effort)
    return Samples(
        ep.angle_deg[idx],
        ep.biceps_effort[idx],
        ep.triceps_effort[idx],
        ep.time_s[idx],
        rest_b[idx],
        rest_t[idx],
        high_b[idx],
        high_t[idx],
        low_drive(ep.biceps_effort)[idx],
        low_drive(ep.triceps_effort)[idx],
    )


def build_transitions(
    episodes: list[Episode], scaling: Scaling, config: MQFConfig
) -> TransitionSet:
    """All joint transitions of ``episodes`` (see the module docstring for the rules)."""
    k = config.decision_interval
    spec = reward_spec(config)
    parts: dict[str, list[np.ndarray]] = {n: [] for n in ("s", "a", "r", "s2", "ep", "to")}
    for pos, ep in enumerate(episodes):
        n = len(ep)
        if n <= k:
            continue
        task = ep.task if scaling.tasks else None
        s_all = scaling.scale_states(ep.angle_deg, ep.biceps_effort, ep.triceps_effort, task)
        src = np.arange(0, n - k)
        r_b, r_t = spec.agent_rewards(
            episode_samples(ep, src),
            ep.biceps_threshold,
            ep.triceps_threshold,
            episode_samples(ep, src + k),
        )
        parts["s"].append(s_all[src])
        parts["s2"].append(s_all[src + k])
        parts["a"].append(
            np.repeat(
                scaling.scale_actions(ep.biceps_threshold, ep.triceps_threshold)[None], len(src), 0
            )
        )
        parts["r"].append(np.stack([r_b, r_t], 1).astype(np.float32))
        parts["ep"].append(np.full(len(src), pos, np.int64))
        to = np.zeros(len(src), bool)
        to[-1] = True
        parts["to"].append(to)
    if not parts["s"]:
        raise EmptyDatasetError(f"no episode has more than decision_interval={k} samples")
    cat = {n: np.concatenate(v) for n, v in parts.items()}
    return TransitionSet(
        cat["s"], cat["a"], cat["r"], cat["s2"], cat["ep"], cat["to"], list(episodes)
    )


def split_episodes(
    episodes: list[Episode], val_fraction: float, rng: np.random.Generator
) -> tuple[np.ndarray, np.ndarray]:
    """Episode positions (train, val), stratified by recorded pair.

    Each pair with n episodes gives round(val_fraction * n) to validation but
    always keeps at least one in training, so no recorded pair is lost.
    """
    by_pair: dict[tuple[float, float], list[int]] = {}
    for i, ep in enumerate(episodes):
        by_pair.setdefault(ep.pair, []).append(i)
    train, val = [], []
    for pair in sorted(by_pair):
        idx = np.array(by_pair[pair])
        idx = idx[rng.permutation(len(idx))]
        n_val = min(int(round(val_fraction * len(idx))), len(idx) - 1)
        val.extend(idx[:n_val].tolist())
        train.extend(idx[n_val:].tolist())
    return np.array(sorted(train), np.int64), np.array(sorted(val), np.int64)


def episode_key(ep: Episode) -> str | int:
    """How a model's manifest names an episode: its id (int ids stay ints), else its index."""
    if ep.id is None:
        return ep.index
    return ep.id if isinstance(ep.id, int) else str(ep.id)


def dataset_fingerprint(
    episodes: list[Episode],
    train_pos: np.ndarray | None = None,
    val_pos: np.ndarray | None = None,
) -> dict[str, Any]:
    """Which episodes a model saw: ids, content hashes, split, and one overall hash."""
    items = [
        {
            "episode_id": episode_key(ep),
            "task": str(ep.task),
            "pair": [ep.biceps_threshold, ep.triceps_threshold],
            "n_samples": int(len(ep)),
            "sha256": ep.content_hash(),
        }
        for ep in episodes
    ]
    overall = hashlib.sha256(
        json.dumps([[i["episode_id"], i["sha256"]] for i in items]).encode()
    ).hexdigest()
    out: dict[str, Any] = {"sha256": overall, "n_episodes": len(items), "episodes": items}
    if train_pos is not None:
        out["train_episode_ids"] = [items[i]["episode_id"] for i in train_pos]
    if val_pos is not None:
        out["val_episode_ids"] = [items[i]["episode_id"] for i in val_pos]
    return out


COMBINED = "combined"
ALL = "all"


class ScopeError(ValueError):
    """A requested scope that the tasks present cannot train."""


@dataclass(frozen=True)
class ModelPlan:
    """One model to train: a task's model (task=str) or the combined one (task=None)."""

    task: str | None
    tasks: tuple[str, ...]

    @property
    def name(self) -> str:
        return self.task if self.task is not None else COMBINED


def plan_models(tasks: Iterable[str], scope: str = ALL) -> list[ModelPlan]:
    """The models a scope trains over the tasks present.

    ``"all"``: one per task, plus a combined model over all tasks when there are
    two or more; ``"combined"``: that one (two or more tasks needed); a task name:
    that task's model. :class:`EmptyDatasetError` without tasks,
    :class:`ScopeError` for a scope the tasks cannot train.
    """
    names = sorted({str(t) for t in tasks})
    if not names:
        raise EmptyDatasetError("no tasks: record episodes first")
    combined = ModelPlan(None, tuple(names))
    if scope == ALL:
        return [ModelPlan(t, (t,)) for t in names] + ([combined] if len(names) >= 2 else [])
    if scope == COMBINED:
        if len(names) < 2:
            raise ScopeError(
                f"a combined model needs two or more tasks; the data has only {names[0]!r}: "
                f"train scope {names[0]!r}"
            )
        return [combined]
    if scope not in names:
        raise ScopeError(
            f"unknown scope {scope!r}: use one of {', '.join(names)}, {COMBINED!r} or {ALL!r}"
        )
    return [ModelPlan(scope, (scope,))]


def select_episodes(episodes: list[Episode], task: str | None) -> list[Episode]:
    return list(episodes) if task is None else [e for e in episodes if str(e.task) == task]
