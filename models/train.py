"""High-level entry points: fit a model, iterate its training, use and store it.

Backend / notebook API::

    from models.data import plan_models
    from models.config import MQFConfig
    from models.train import fit, iter_fit, TrainedModel

    cfg = MQFConfig.from_overrides({"hidden_width": 64})
    for plan in plan_models({e.task for e in episodes}):  # one per task + combined (>= 2 tasks)
        model = fit(episodes, cfg, task=plan.task,  # task=None -> combined over all episodes
                    on_progress=lambda step, m: ..., should_stop=lambda: False)
        model.recommend()          # {"recommendations": {task: {...}}, "reward": ..., ...}
        model.pair_values(task)    # estimator=fqe: value of holding each recorded pair, with interval
        model.policy(states)       # states [n, 3] (angle deg, E_b, E_t) -> [n, 2] thresholds
        blob = model.to_bytes()    # JSON manifest + safetensors, one blob
        TrainedModel.from_bytes(blob).policy(states)  # bit-identical

    run = iter_fit(episodes, cfg, task="vertical")  # generator form
    for step, metrics in run:                        # break to stop early / cancel
        ...
    model = run.finish()                             # model from the weights reached

Metrics are namespaced (``losses/td``, ``q/mean``, ``q/target_mean``,
``greedy/biceps_mean``..., ``recommendation/<task>/biceps``, ``converged``,
``progress/step``, ``progress/max_steps``, ``time/updates_per_s``).  The last
item has ``done=True`` and ``stop_reason`` in {converged, max_steps, cancelled}.

Estimators: ``estimator=fqe`` (new models) trains fitted Q evaluation
(:mod:`models.fqe`) beside MQF on every step, recommends the recorded pair of
highest held value and stops when values and TD errors settle (``watch/...``
and ``fqe/...`` metrics); ``estimator=legacy`` is the earlier argmax of the
dynamic Q (``MQFConfig.legacy()``).

Health: a run whose loss diverges stops with :class:`TrainingUnhealthy` (no model):
a non-finite loss or Q value, or a TD loss (``losses/td``, ``fqe/td``) above
``DIVERGED_FACTOR`` times the median of its first ``HEALTH_BASELINE`` logged
values after the first (warm-up); ``finish()`` raises it too for a non-finite
offline evaluation (:func:`check_health`, ADR 0017).

Weights: the stored model, its recommendations and policy use
``config.eval_weights`` (default ``target``: the Polyak-averaged target
weights, the same ones whose recommendation training watched for
convergence; ``online`` is the public code's choice).

Determinism: same seed, same episodes, same ``torch_threads`` on the same
machine give identical weights.  ``torch_threads`` and deterministic mode are
set during training (and while evaluating) and restored afterwards.
"""

from __future__ import annotations

import copy
import platform
from collections.abc import Callable, Iterator
from typing import Any

import numpy as np
import torch

from models import __version__ as MODELS_VERSION
from models.artifact import ArtifactError, pack, plain, unpack
from models.config import ConfigError, MQFConfig
from models.data import (
    Scaling,
    build_transitions,
    dataset_fingerprint,
    make_scaling,
    reward_spec,
    select_episodes,
    split_episodes,
)
from models.episode import Episode
from models.evaluation import bellman_check, offline_evaluation
from models.fqe import FittedQEvaluation
from models.guard import decide, not_valued
from models.mqf import (
    MQFLearner,
    iter_train,
    make_train_data,
    seed_everything,
    torch_runtime,
)
from models.networks import MQFNet
from models.objective import Objective
from models.ope import OPEError, objective_table, phase_table
from models.q_readout import (
    Recommendation,
    grid_values,
    policy_thresholds,
    recommend_from_pair_values,
    recommend_from_values,
    threshold_grid,
)
from models.rewards import RewardSpec
from models.stats import spearman

FORMAT = "exotune-mqf"
FORMAT_VERSION = 1

ProgressFn = Callable[[int, dict[str, Any]], None]

#: A TD loss this many times its early level means the run diverged (ADR 0017: healthy runs
#: measured here peak at 9-13x it with the shipped settings and ~100x with hard target
#: updates at gamma 0.999; diverged ones pass 10^4x within a few hundred steps).
DIVERGED_FACTOR = 1000.0
#: Logged values after the first (warm-up: the untrained network) whose median is the early level.
HEALTH_BASELINE = 5
#: Losses watched, and the Q values that must stay finite.
HEALTH_LOSSES = ("losses/td", "fqe/td")
HEALTH_FINITE = ("losses/td", "fqe/td", "q/mean", "q/target_mean")


class TrainingUnhealthy(ValueError):
    """Training diverged (or its evaluation is not finite): no model; the message says why."""

    def __init__(self, message: str, step: int, metrics: dict[str, Any]) -> None:
        super().__init__(message)
        self.step, self.metrics = step, metrics


def _num(x: float) -> str:
    return f"{x:,.3g}" if abs(x) < 1000 else f"{x:,.0f}"


class HealthCheck:
    """Watches the logged metrics of one run (see the module doc); ``check`` raises on divergence."""

    def __init__(self) -> None:
        self.early: dict[str, list[float]] = {k: [] for k in HEALTH_LOSSES}

    def check(self, step: int, metrics: dict[str, Any]) -> None:
        for key in HEALTH_FINITE:
            v = metrics.get(key)
            if v is not None and not np.isfinite(v):
                raise TrainingUnhealthy(
                    f"training diverged: {key} became {v} at step {step:,}", step, metrics
                )
        for key in HEALTH_LOSSES:
            v = metrics.get(key)
            if v is None:
                continue
            early = self.early[key]
            if len(early) <= HEALTH_BASELINE:  # the first is the warm-up, then the baseline
                early.append(float(v))
                continue
            base = float(np.median(early[1:]))
            if v > DIVERGED_FACTOR * base:
                raise TrainingUnhealthy(
                    f"training diverged: the loss rose from {_num(base)} to {_num(v)} "
                    f"({key} at step {step:,}, more than {DIVERGED_FACTOR:g}x its early level, "
                    f"the median of logged values 2-{HEALTH_BASELINE + 1}); lower lr or "
                    f"gamma, or set grad_clip",
                    step,
                    metrics,
                )


def check_evaluation(evaluation: dict[str, Any], step: int) -> None:
    """The offline evaluation's numbers must be finite (a None is "could not be computed")."""
    bad = [
        k
        for k in ("td_error", "average_value")
        if evaluation.get(k) is not None and not np.isfinite(evaluation[k])
    ]
    values = [v["mean"] for vals in evaluation.get("pair_values", {}).values() for v in vals]
    if any(not np.isfinite(v) for v in values):
        bad.append("pair_values")
    if bad:
        raise TrainingUnhealthy(
            f"training diverged: the offline evaluation's {', '.join(bad)} is not finite",
            step,
            {},
        )


#: Fewest recorded pairs of a task for the check against the recordings (a rank needs some).
DATA_CHECK_MIN_PAIRS = 5
#: Fewest episodes a pair (the median over pairs) for the check: one episode's mean reward
#: is too noisy a yardstick to fail a run on.
DATA_CHECK_MIN_EPISODES = 2
#: Lowest rank correlation, across a task's recorded pairs, between the evaluator's values
#: and the recordings' own mean rewards (ADR 0027: healthy runs measured 0.6 and above).
DATA_MIN_RANK = 0.0


def check_against_data(
    pair_values: dict[str, list[dict[str, Any]]],
    observed: dict[str, dict[tuple[float, float], float]],
    step: int,
) -> dict[str, float | None]:
    """The evaluator must order each task's recorded pairs at least as the recordings do:
    its values' rank correlation with the pairs' observed mean rewards must not fall below
    ``DATA_MIN_RANK`` (an evaluation worse than the data's own averages is not a model).
    Returns the correlation per task (None: too few pairs, or episodes a pair, to check)."""
    out: dict[str, float | None] = {}
    for task, vals in pair_values.items():
        per_pair = np.median([v["episodes"] for v in vals]) if vals else 0
        if len(vals) < DATA_CHECK_MIN_PAIRS or per_pair < DATA_CHECK_MIN_EPISODES:
            out[task] = None
            continue
        est = np.array([v["mean"] for v in vals])
        obs = np.array(
            [observed[task][(v["biceps_threshold"], v["triceps_threshold"])] for v in vals]
        )
        rho = spearman(est, obs)
        out[task] = rho
        if rho is not None and rho < DATA_MIN_RANK:
            raise TrainingUnhealthy(
                f"training failed its check against the recordings: the values it gives the "
                f"{len(vals)} recorded pairs of {task!r} order them against what the recordings "
                f"themselves show (rank correlation {rho:.2f} with each pair's observed mean "
                f"reward, below {DATA_MIN_RANK:g}), so its evaluation is worse than the data's own "
                f"averages and no model is stored; train again with more steps or the shipped "
                f"settings",
                step,
                {},
            )
    return out


def library_versions() -> dict[str, str]:
    import safetensors

    return {
        "exotune_models": MODELS_VERSION,
        "torch": torch.__version__,
        "numpy": np.__version__,
        "safetensors": safetensors.__version__,
        "python": platform.python_version(),
    }


class TrainedModel:
    """A trained (ensemble of replicate) MQF model with its manifest."""

    def __init__(
        self, config: MQFConfig, scaling: Scaling, net: MQFNet, manifest: dict[str, Any]
    ) -> None:
        self.config = config
        self.scaling = scaling
        self.net = copy.deepcopy(net).requires_grad_(False)
        #: the weights by their stored names (what ``to_bytes`` writes)
        self.params = self.net.named_weights()
        self.basis = self.net.basis
        self.manifest = manifest

    # --- use -------------------------------------------------------------
    def _states(self, states: np.ndarray, task: str | None) -> torch.Tensor:
        s = np.asarray(states, dtype=np.float64)
        if s.ndim != 2 or s.shape[1] != 3:
            raise ValueError(
                f"states must be [n, 3] (angle_deg, biceps_effort, triceps_effort), got {s.shape}"
            )
        if self.scaling.tasks and task is None:
            raise ValueError(
                f"this combined model uses a task one-hot: pass task= one of {list(self.scaling.tasks)}"
            )
        return torch.from_numpy(self.scaling.scale_states(s[:, 0], s[:, 1], s[:, 2], task))

    def policy(self, states: np.ndarray, task: str | None = None) -> np.ndarray:
        """Dynamic thresholds ``[n, 2]`` (biceps, triceps; device units, inside the trained range)."""
        with torch_runtime(self.config.torch_threads, self.config.deterministic):
            return policy_thresholds(self.net, self.scaling, self._states(states, task))

    def q_total(
        self, states: np.ndarray, thresholds: np.ndarray, task: str | None = None
    ) -> np.ndarray:
        """Replicate-averaged ``Q_total(s, (th_b, th_t))`` for rows of states ``[n, 3]`` and thresholds ``[n, 2]``."""
        s = self._states(states, task)
        th = np.asarray(thresholds, dtype=np.float64)
        a = torch.from_numpy(self.scaling.scale_actions(th[:, 0], th[:, 1]))
        r = self.config.replicates
        with torch_runtime(self.config.torch_threads, self.config.deterministic), torch.no_grad():
            q = self.net(s[None].expand(r, *s.shape), a[None].expand(r, *a.shape))
        return q.mean(0).double().numpy()

    def recommend(self, task: str | None = None) -> dict[str, Any]:
        """The stored static recommendation(s) with reward, trained range and evaluation (plain JSON)."""
        m = self.manifest
        recs = m["recommendations"]
        out = {
            "recommendations": recs if task is None else {task: recs[task]},
            "reward": m["reward"],
            "trained_range": m["trained_range"],
            "model": {
                "kind": m["kind"],
                "task": m["task"],
                "tasks": m["tasks"],
                "config": m["config"],
                "dataset_sha256": m["dataset"]["sha256"],
            },
            "training": m["training"],
            "evaluation": m["evaluation"],
        }
        if task is not None and task not in recs:
            raise KeyError(f"no recommendation for task {task!r}; model has {sorted(recs)}")
        return plain(out)

    def pair_values(self, task: str | None = None) -> list[dict[str, Any]]:
        """The value of holding each recorded pair (fitted Q evaluation, :mod:`models.fqe`).

        ``[{biceps_threshold, triceps_threshold, mean, ci_low, ci_high, episodes, ...}]``
        for ``task`` (optional for a one-task model).  Empty for a legacy model
        (``estimator=legacy`` values no pair on its own).
        """
        stored = self.manifest.get("evaluation", {}).get("pair_values")
        if not stored:
            return []
        if task is None:
            if len(stored) != 1:
                raise ValueError(
                    f"this model has several tasks: pass task= one of {sorted(stored)}"
                )
            (task,) = stored
        if task not in stored:
            raise KeyError(f"no pair values for task {task!r}; model has {sorted(stored)}")
        return [dict(v) for v in stored[task]]

    def recommendations(self) -> list[Recommendation]:
        """The stored static recommendations, typed, one per task."""
        m = self.manifest
        return [
            Recommendation.from_stored(t, rec, m["evaluation"])
            for t, rec in m["recommendations"].items()
        ]

    # --- storage -------------------------------------------------------------
    def to_bytes(self) -> bytes:
        return pack(self.manifest, self.params)

    @classmethod
    def from_bytes(cls, blob: bytes) -> TrainedModel:
        manifest, tensors = unpack(blob)
        manifest.pop("tensors_sha256", None)  # container-level check, done by unpack
        if manifest.get("format") != FORMAT or manifest.get("format_version") != FORMAT_VERSION:
            raise ArtifactError(f"not a {FORMAT} v{FORMAT_VERSION} manifest")
        try:
            config = MQFConfig.from_dict(manifest["config"])
            scaling = Scaling.from_dict(manifest["scaling"])
        except (KeyError, TypeError, ValueError, ConfigError) as e:
            raise ArtifactError(f"invalid manifest: {e}") from None
        return cls(config, scaling, MQFNet.load(config, scaling.state_dim, tensors), manifest)


class TrainingRun:
    """Iterable training run: ``for step, metrics in run``; then ``run.finish()`` -> TrainedModel."""

    def __init__(
        self,
        episodes: list[Episode],
        config: MQFConfig,
        *,
        task: str | None = None,
        should_stop: Callable[[], bool] | None = None,
    ) -> None:
        self.config, self.task, self.should_stop = config, task, should_stop
        eps = select_episodes(episodes, task)
        if task is not None and not eps:
            raise ValueError(f"no episodes for task {task!r}")
        self.episodes = eps
        self.tasks = tuple(sorted({str(e.task) for e in eps}))
        with torch_runtime(config.torch_threads, config.deterministic):
            np_rng, gen = seed_everything(config.seed)
            self.scaling = make_scaling(eps, config, self.tasks)
            self.ts = build_transitions(eps, self.scaling, config)
            self.train_pos, self.val_pos = split_episodes(eps, config.val_fraction, np_rng)
            self.data = make_train_data(self.ts, self.train_pos, config, np_rng)
            self.learner = MQFLearner(config, self.scaling.state_dim, gen)
            self.eval_states = {t: self._task_states(t, np_rng) for t in self.tasks}
            self.fqe: FittedQEvaluation | None = None
            if config.estimator == "fqe":
                self.fqe = FittedQEvaluation(
                    self.ts, self.train_pos, self.val_pos, self.scaling, config, self.tasks
                )
                self.fqe_batch = self.fqe.batch  # the same held-out rows watch the dynamic model
        self.grid_b = threshold_grid(*self.scaling.biceps_range, config.grid_step)
        self.grid_t = threshold_grid(*self.scaling.triceps_range, config.grid_step)
        self.last_metrics: dict[str, Any] = {}
        self._model: TrainedModel | None = None

    def _task_states(self, t: str, rng: np.random.Generator) -> torch.Tensor:
        """All recorded states of the task's episodes (train and held-out), subsampled to eval_max_states."""
        eps = [e for e in self.episodes if str(e.task) == t]
        s = np.concatenate(
            [
                self.scaling.scale_states(
                    e.angle_deg,
                    e.biceps_effort,
                    e.triceps_effort,
                    t if self.scaling.tasks else None,
                )
                for e in eps
            ]
        )
        if len(s) > self.config.eval_max_states:
            s = s[np.sort(rng.choice(len(s), self.config.eval_max_states, replace=False))]
        return torch.from_numpy(s)

    def _values(self, net: MQFNet, t: str) -> np.ndarray:
        return grid_values(
            net,
            self.eval_states[t],
            self.scaling,
            self.grid_b,
            self.grid_t,
        )

    def _current_recommendation(self, net: MQFNet) -> dict[str, tuple[float, float]]:
        out = {}
        for t in self.tasks:
            ens = self._values(net, t).mean(0)
            ib, it = np.unravel_index(int(np.argmax(ens)), ens.shape)
            out[t] = (float(self.grid_b[ib]), float(self.grid_t[it]))
        return out

    def _fqe_evaluation(self, _net: MQFNet) -> dict[str, tuple[float, float]]:
        """Every eval_interval (estimator=fqe): the pairs' values now, and each task's best pair."""
        assert self.fqe is not None
        self._fqe_values = {t: self.fqe.pair_values(t) for t in self.tasks}
        out = {}
        for t, vals in self._fqe_values.items():
            top = max(vals, key=lambda v: v["mean"])
            out[t] = (top["biceps_threshold"], top["triceps_threshold"])
        return out

    def _watch(self) -> dict[str, float]:
        """What the new convergence rule watches: value and validation TD error of both learners."""
        assert self.fqe is not None
        fqe = self.fqe.validation()
        mqf = bellman_check(self.config, self.learner.eval_net(), self.fqe_batch, hold=False)
        return {
            "fqe_value": float(
                np.mean([v["mean"] for vals in self._fqe_values.values() for v in vals])
            ),
            "fqe_td": fqe["td_error"],
            "mqf_value": mqf["value_mean"],
            "mqf_td": mqf["td_error"],
        }

    def __iter__(self) -> Iterator[tuple[int, dict[str, Any]]]:
        c = self.config
        if self.fqe is None:  # legacy: the argmax of the dynamic Q, watched until it stops moving
            loop = iter_train(
                self.learner,
                self.data,
                self.scaling,
                self._current_recommendation,
                self.should_stop,
            )
        else:  # new models: FQE trains beside MQF; the values and TD errors must settle
            tol_v, tol_td = c.value_tolerance, c.td_tolerance
            loop = iter_train(
                self.learner,
                self.data,
                self.scaling,
                self._fqe_evaluation,
                self.should_stop,
                companion=self.fqe.step,
                watch=self._watch,
                tolerances={
                    "fqe_value": tol_v,
                    "fqe_td": tol_td,
                    "mqf_value": tol_v,
                    "mqf_td": tol_td,
                },
            )
        health = HealthCheck()
        with torch_runtime(c.torch_threads, c.deterministic):
            for step, metrics in loop:
                self.last_metrics = metrics
                out = plain(metrics)
                health.check(step, out)
                yield step, out

    def finish(self) -> TrainedModel:
        """Build the model (recommendations, evaluation, manifest) from the current weights."""
        if self._model is not None:
            return self._model
        c = self.config
        metrics = dict(self.last_metrics)
        if not metrics.get("done"):
            metrics["stop_reason"] = "stopped_by_caller"
        with torch_runtime(c.torch_threads, c.deterministic):
            net = self.learner.eval_net()  # the weights whose recommendation was watched
            recs, pair_values = self._recommendations(net)
            evaluation = self._evaluation(net, pair_values)
        if self.fqe is not None:
            self._dynamic(recs)
        manifest = self._manifest(metrics, recs, evaluation)
        self._model = TrainedModel(c, self.scaling, net, plain(manifest))
        return self._model

    def _recommendations(
        self, net: MQFNet
    ) -> tuple[dict[str, dict[str, Any]], dict[str, list[dict[str, Any]]]]:
        """Each task's recommendation, and (estimator=fqe) the values of its recorded pairs."""
        c = self.config
        recs: dict[str, dict[str, Any]] = {}
        pair_values: dict[str, list[dict[str, Any]]] = {}
        for t in self.tasks:
            task_eps = [e for e in self.episodes if str(e.task) == t]
            if self.fqe is None:
                recs[t] = recommend_from_values(
                    self._values(net, t), self.grid_b, self.grid_t, c, task_eps
                )
                continue
            pair_values[t] = self.fqe.pair_values(t)
            recs[t] = recommend_from_pair_values(
                pair_values[t], c, task_eps, self.fqe.replicate_best(t)
            )
        return recs, pair_values

    def _observed(self) -> dict[str, dict[tuple[float, float], float]]:
        """Per task and recorded pair, the mean team reward of its episodes' transitions."""
        team = self.ts.rewards.sum(-1).astype(np.float64)
        sums: dict[str, dict[tuple[float, float], list[float]]] = {}
        for pos in np.unique(self.ts.episode_index):
            ep = self.ts.episodes[int(pos)]
            r = team[self.ts.episode_index == pos]
            acc = sums.setdefault(str(ep.task), {}).setdefault(ep.pair, [0.0, 0.0])
            acc[0] += float(r.sum())
            acc[1] += len(r)
        return {t: {p: a[0] / a[1] for p, a in d.items()} for t, d in sums.items()}

    def _dynamic(self, recs: dict[str, dict[str, Any]]) -> None:
        """Each task's guard decision (``models.guard.decide``): whether changing thresholds
        during the task beats holding its recommended pair, stored as ``dynamic``."""
        spec = RewardSpec.make("clinical")  # the guard values on the clinical reward
        objective = Objective.make()  # and on the default objective (the runner: the task's)
        for t, rec in recs.items():
            held = (float(rec["biceps_threshold"]), float(rec["triceps_threshold"]))
            task_eps = [e for e in self.episodes if str(e.task) == t]
            try:
                rec["dynamic"] = decide(
                    phase_table(task_eps, spec),
                    held,
                    objective=objective_table(task_eps, objective),
                )
            except OPEError as exc:
                rec["dynamic"] = not_valued(held, str(exc))

    def _evaluation(
        self, net: MQFNet, pair_values: dict[str, list[dict[str, Any]]]
    ) -> dict[str, Any]:
        """The offline evaluation on held-out (else training) episodes, with the evaluator's
        pair values and summary for estimator=fqe."""
        held_out = len(self.val_pos) > 0
        evaluation = offline_evaluation(
            self.config,
            net,
            self.ts,
            self.val_pos if held_out else self.train_pos,
            held_out,
            fqe=self.fqe is not None,
        )
        if self.fqe is not None:
            evaluation["pair_values"] = pair_values
        check_evaluation(evaluation, int(self.learner.step))
        if self.fqe is not None:
            evaluation["data_rank_correlation"] = check_against_data(
                pair_values, self._observed(), int(self.learner.step)
            )
            evaluation["fqe"] = self.fqe.summary()
        return evaluation

    def _training_record(self, metrics: dict[str, Any]) -> dict[str, Any]:
        """How training went: steps, why it stopped, the rule, the watched histories."""
        c = self.config
        history = metrics.pop("recommendation/history", [])
        watch_history = metrics.pop("watch/history", None)
        record = {
            "steps": int(self.learner.step),
            "stop_reason": metrics.get("stop_reason", "max_steps"),
            "converged": bool(metrics.get("converged", False)),
            "elapsed_s": metrics.get("time/elapsed_s"),
            "recommendation_history": history,
            "estimator": c.estimator,
            "convergence_rule": (
                "legacy: the argmax pair stayed within converge_tolerance for converge_window evaluations"
                if self.fqe is None
                else "values and validation TD errors of the evaluator and the dynamic model changed "
                "by at most value_tolerance / td_tolerance (relative) over converge_window evaluations"
            ),
            "n_transitions": int(len(self.ts)),
            "n_train_transitions": int(self.data.pool_sizes[0]),
        }
        if watch_history is not None:
            record["watch_history"] = watch_history
        return record

    def _manifest(
        self,
        metrics: dict[str, Any],
        recs: dict[str, dict[str, Any]],
        evaluation: dict[str, Any],
    ) -> dict[str, Any]:
        """The manifest stored with the weights (``metrics`` loses its histories to ``training``)."""
        c = self.config
        training = self._training_record(metrics)
        return {
            "format": FORMAT,
            "format_version": FORMAT_VERSION,
            "kind": "task" if self.task is not None else "combined",
            "task": self.task,
            "tasks": list(self.tasks),
            "config": c.to_dict(),
            "seed": c.seed,
            "scaling": self.scaling.to_dict(),
            "trained_range": {
                "biceps": list(self.scaling.biceps_range),
                "triceps": list(self.scaling.triceps_range),
            },
            "reward": reward_spec(c).as_dict(),
            "dataset": dataset_fingerprint(self.episodes, self.train_pos, self.val_pos),
            "training": training,
            "metrics": metrics,
            "recommendations": recs,
            "evaluation": evaluation,
            "versions": library_versions(),
        }


def iter_fit(
    episodes: list[Episode],
    config: MQFConfig,
    *,
    task: str | None = None,
    should_stop: Callable[[], bool] | None = None,
) -> TrainingRun:
    """Generator form: iterate for ``(step, metrics)``; call ``.finish()`` for the model."""
    return TrainingRun(episodes, config, task=task, should_stop=should_stop)


def fit(
    episodes: list[Episode],
    config: MQFConfig | None = None,
    *,
    task: str | None = None,
    on_progress: ProgressFn | None = None,
    should_stop: Callable[[], bool] | None = None,
) -> TrainedModel:
    """Train one model (``task`` = a task name, or None for the combined model over all episodes)."""
    run = TrainingRun(episodes, config or MQFConfig(), task=task, should_stop=should_stop)
    for step, metrics in run:
        if on_progress is not None:
            on_progress(step, metrics)
    return run.finish()


__all__ = [
    "ArtifactError",
    "TrainedModel",
    "TrainingRun",
    "TrainingUnhealthy",
    "check_against_data",
    "fit",
    "iter_fit",
    "library_versions",
]
