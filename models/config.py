"""Every hyperparameter of the offline Mixed Q-Functionals learner, in one frozen dataclass.

Each field carries its help (``metadata["help"]``: what it means and where its
default comes from, for the API schema and the CLI help): **paper** (the seed paper / MQF paper), **public code** (the authors'
unlicensed MQF code; behaviour re-implemented, nothing copied) or **ours**.

Build a config from overrides (REST API, CLI ``--set key=value``)::

    cfg = MQFConfig.from_overrides({"gamma": 0.9, "basis": "legendre"})
    cfg = MQFConfig.from_overrides(parse_set_args(["hidden_width=64", "mixer=qmix"]))

Unknown keys and out-of-range values raise :class:`ConfigError` whose message
names the key.  String values (the CLI) are coerced by the field's type with
:func:`coerce_value`.

Bounds live in each field's metadata too (``ge``/``gt``/``le``/``lt``: where a value
stops making sense; ``cap``: the most one training job may ask of the 2-core, 24 GiB
machine, ADR 0017); ``config_schema`` states them as ``minimum``/``maximum`` and
``config_bounds`` in words.  A config built from overrides must also keep its
:func:`estimated_work` under :data:`WORK_MAX` (:func:`check_limits`); a stored
model's config (:meth:`MQFConfig.from_dict`) is not held to the caps.

Shipped defaults and the public code
------------------------------------
The defaults are what the product ships with.  :data:`PUBLIC_CODE` lists
the six that differ from the authors' public code (five of them also from the
spec's "defaults" paragraph, which is the public code's MQF runs); and
``MQFConfig.public_code()`` (or ``MQFConfig.from_overrides(PUBLIC_CODE)``)
restores every public-code value.
Why (measured with ``bench/bench_mqf.py``, whose tables belong in
docs/benchmarks.md; demo patient: 49 pairs x 10 episodes x 800 samples, task
vertical, 5 replicates):

* ``eval_weights="target"`` (public code: online).  The recommendation that
  the convergence rule watches, and that is reported and stored, is read from
  the Polyak-averaged target weights, an exponential moving average of the
  online weights over about ``1/tau`` steps.  On the online weights SGD noise
  moves the argmax along the nearly flat axis (the triceps threshold of a
  biceps-dominant task) by 5-15 units between evaluations and the 1-unit
  rule rarely holds; on the target weights it moves smoothly.
* ``tau=0.02`` (public code, paper: 0.005).  Bootstrapped values propagate
  on a time scale of about ``1 / (tau * (1 - gamma))`` updates (20,000 at
  0.005, 5,000 at 0.02), and while they do the recommendation drifts steadily,
  so at 0.005 it has not settled within 10,000 updates.  0.05 made the
  target noisy again (it averages only ~20 updates) and did not settle.
* ``hidden_width=64``, ``batch_size=256`` (public code: 256, 512): about
  1/30 of the FLOPs per update, several times the updates per second on this
  2-core machine; needed to reach a converged recommendation in about a minute.
* ``max_method="exact"`` (paper, public code: sampled): the exact maximum on
  [-1, 1] for polynomial/Legendre bases, no sampling noise in the target and
  cheaper than N = 1000 samples.  A Fourier basis needs
  ``max_method=sampled`` or ``in_support``.

New models and the legacy path
------------------------------
New models use ``reward="clinical"`` (the balanced objective per transition,
:mod:`models.rewards`) and ``estimator="fqe"`` (the static pair valued by
fitted Q evaluation of holding it, :mod:`models.fqe`; MQF still learns the
dynamic policy), and stop when the values and validation TD errors settle
(``value_tolerance``, ``td_tolerance``) or at ``max_steps``: 3,000 shipped, so
that one task of 49 pairs x 10 episodes gets its recommendation with its
interval within the 60 s target on one torch thread (``bench/bench_mqf.py
--fqe``; docs/benchmarks.md).  On the demo patient the FQE pair reached the
true best pair at 2,000 steps with ``fqe_tau=0.05`` and stayed there to
10,000 (at ``fqe_tau=0.02`` it took 5,000: too slow for the budget).  :data:`LEGACY` (``MQFConfig.legacy()``) restores
the earlier product: paper reward, argmax of the dynamic Q, the argmax rule,
20,000 steps and 5 replicates, bit for bit.  New models train 2 MQF replicates
(the dynamic policy's average) beside ``fqe_replicates=5`` evaluators (the
interval): the joint update costs about what 5 MQF replicates alone did.

``loss`` stays ``squared`` (the paper's equation; the public code's Huber is
in :data:`PUBLIC_CODE`).  Everything else equals the public code.
"""

from __future__ import annotations

import dataclasses
import math
import typing
from collections.abc import Iterable, Mapping
from dataclasses import dataclass
from typing import Any


class ConfigError(ValueError):
    """An override names an unknown key or a value outside its allowed range."""

    def __init__(self, key: str, message: str) -> None:
        super().__init__(f"{key}: {message}")
        self.key = key


BASES = ("polynomial", "legendre", "fourier")
MIXERS = ("vdn", "qmix")
MAX_METHODS = ("sampled", "exact", "in_support")
LOSSES = ("squared", "huber")
REPLICATE_MODES = ("seed", "bootstrap")
ESTIMATORS = ("fqe", "legacy")
FQE_STARTS = ("all", "own")
EVAL_WEIGHTS = ("target", "online")


def _setting(
    default: Any,
    help: str,  # noqa: A002 - the metadata key is "help"
    *,
    ge: float | None = None,
    gt: float | None = None,
    le: float | None = None,
    lt: float | None = None,
    cap: float | None = None,
) -> Any:
    """A config field: its default, its help (what it means, where the default comes from)
    and its bounds: ``ge``/``gt``/``le``/``lt`` where a value stops making sense, ``cap``
    the most this product trains with (:data:`LIMITS_DOC`; checked for new configs, not
    for a stored model's)."""
    bounds = {
        k: v
        for k, v in (("ge", ge), ("gt", gt), ("le", le), ("lt", lt), ("cap", cap))
        if v is not None
    }
    return dataclasses.field(default=default, metadata={"help": help, **bounds})


@dataclass(frozen=True)
class MQFConfig:
    """Offline MQF (Findik et al. 2024) for the two-agent threshold problem.

    Loss (paper eq. e_TD, mean instead of sum over the batch)::

        y      = r_b + r_t + gamma * max_a' Q_total(s', a'; w_target)
        L_TD   = mean_batch (Q_total(s, a; w) - y)^2          (loss="squared", paper)
               | mean_batch huber(Q_total(s, a; w) - y)        (loss="huber", public code)
        L_cons = alpha * sum_i mean_batch [logsumexp_a Q_i(s, a) - log N - Q_i(s, a_data)]
        Q_i(s, a) = C_i(s)^T Phi(a)     (Q-functional, one per agent)
    """

    # --- Q-functional ------------------------------------------------------
    basis: str = _setting(
        "polynomial",
        "basis family over the action: polynomial | legendre | fourier (public code MQF runs: polynomial)",
    )
    order: int = _setting(
        2,
        "basis order O; K = O+1 (polynomial/legendre, D=1) or 2O+1 (fourier) (public code)",
        ge=1,
        le=12,
    )
    coefficient_scaling: bool = _setting(
        True,
        "divide coefficient j by the squared norm of its exponent/frequency (1 for the constant) (public code)",
    )
    hidden_layers: int = _setting(
        3,
        "hidden layers of each agent's coefficient network (public code)",
        ge=1,
        cap=6,
    )
    hidden_width: int = _setting(
        64, "units per hidden layer (shipped: 64; public code: 256)", ge=1, cap=512
    )
    activation: str = _setting("tanh", "hidden activation: tanh | relu (public code: tanh)")

    # --- mixer -------------------------------------------------------------
    mixer: str = _setting(
        "vdn", "vdn (sum; paper found it sufficient) | qmix (monotonic hypernetwork mixer) (paper)"
    )
    qmix_embed_dim: int = _setting(
        32, "QMIX mixing-layer width (QMIX paper default)", ge=1, cap=256
    )
    qmix_hyper_width: int = _setting(
        64, "QMIX hypernetwork hidden width (QMIX paper default)", ge=1, cap=256
    )

    # --- update ------------------------------------------------------------
    gamma: float = _setting(0.99, "discount per transition (public code)", ge=0.0, lt=1.0)
    lr: float = _setting(0.001, "Adam learning rate (public code)", gt=0.0, le=1.0)
    batch_size: int = _setting(
        256,
        "joint transitions per gradient step, same indices for both agents (shipped: 256; public code: 512)",
        ge=1,
        cap=1024,
    )
    tau: float = _setting(
        0.02,
        "soft target update after every gradient step (shipped: 0.02; paper, public code: 0.005)",
        gt=0.0,
        le=1.0,
    )
    loss: str = _setting("squared", "squared (paper equation) | huber (public code)")
    huber_delta: float = _setting(
        1.0,
        "Huber transition point (PyTorch smooth_l1 default, public code)",
        gt=0.0,
    )
    max_method: str = _setting(
        "exact",
        "max over a': sampled (paper, public code) | exact (poly/legendre only; shipped) | in_support (ours)",
    )
    n_action_samples: int = _setting(
        1000,
        "N uniform actions for the sampled max and the conservative term (public code)",
        ge=2,
        cap=5000,
    )
    conservative_alpha: float = _setting(
        0.0,
        "weight of the CQL-style term; 0 = off (ours, targets the paper's stated weakness)",
        ge=0.0,
    )
    grad_clip: float = _setting(0.0, "max global grad norm per replicate; 0 = off (ours)", ge=0.0)
    eval_weights: str = _setting(
        "target",
        "weights the recommendation (watched for convergence), policy and stored model use: target (Polyak average) | online (public code) (ours)",
    )

    # --- data --------------------------------------------------------------
    reward: str = _setting(
        "clinical",
        "reward name in models.rewards.REWARDS: clinical (per-transition form of the balanced "
        "objective; shipped) | paper (the paper's exp(-d/c); legacy)",
    )
    reward_c: float = _setting(
        10.0, "c in exp(-d/c), effort units; not given by the paper (ours)", gt=0.0
    )
    decision_interval: int = _setting(
        1, "k: transition s_t -> s_{t+k}; every t is a source (ours)", ge=1, le=10_000
    )
    task_onehot: bool = _setting(
        False, "append a task one-hot to the state of a combined model (ours; paper: none)"
    )
    val_fraction: float = _setting(
        0.2,
        "share of each recorded pair's episodes held out for evaluation (ours)",
        ge=0.0,
        lt=1.0,
    )
    angle_scale: float = _setting(
        135.0,
        "state scaling: angle / angle_scale (ours, MyoPro elbow range)",
        gt=0.0,
    )
    effort_scale: float = _setting(
        100.0,
        "state scaling: effort / effort_scale (ours, effort 0-100)",
        gt=0.0,
    )

    # --- static pair estimator ---------------------------------------------
    estimator: str = _setting(
        "fqe",
        "how the static pair is valued: fqe (fitted Q evaluation of holding each recorded pair, "
        "models.fqe; shipped) | legacy (argmax of the dynamic Q averaged over all states, "
        "paper; with reward=paper bit for bit the earlier product)",
    )
    fqe_replicates: int = _setting(
        5,
        "FQE replicates, each on a per-pair bootstrap resample of the training episodes: the "
        "interval of a pair's value (ours)",
        ge=1,
        cap=10,
    )
    fqe_tau: float = _setting(
        0.05,
        "soft target update of the FQE replicates (ours): values propagate on a ~1/(tau(1-gamma)) "
        "scale; FQE has no argmax for target noise to move, so it can use a faster average than MQF",
        gt=0.0,
        le=1.0,
    )
    fqe_start: str = _setting(
        "all",
        "initial states a pair's value is averaged over: all (every episode's first sample; "
        "shipped) | own (the pair's own episodes) (ours)",
    )
    value_tolerance: float = _setting(
        0.01,
        "estimator=fqe: converged when, over converge_window evaluations, the mean FQE pair value "
        "and the mean Q of the dynamic model change by at most this share of their latest value (ours)",
        ge=0.0,
    )
    td_tolerance: float = _setting(
        0.05,
        "estimator=fqe: ... and the validation TD errors of both by at most this share (ours)",
        ge=0.0,
    )

    # --- training loop / convergence ---------------------------------------
    max_steps: int = _setting(
        3000,
        "gradient steps at most (shipped: 3000, the 60 s budget with FQE; legacy: 20000) (ours)",
        ge=1,
        cap=40_000,
    )
    eval_interval: int = _setting(
        500,
        "evaluate the static recommendation every this many steps (ours)",
        ge=10,
        cap=40_000,
    )
    converge_window: int = _setting(
        5, "consecutive evaluations that must agree (ours)", ge=1, cap=100
    )
    converge_tolerance: float = _setting(
        1.0,
        "max threshold units any of them may differ from the latest (ours)",
        ge=0.0,
    )
    min_steps: int = _setting(
        0, "never stop by convergence before this many steps (ours)", ge=0, cap=40_000
    )
    log_interval: int = _setting(
        100, "yield metrics every this many steps (ours)", ge=1, cap=40_000
    )
    replicates: int = _setting(
        2,
        "independently trained MQF replicates; the dynamic policy averages them (shipped: 2, "
        "the interval comes from fqe_replicates; legacy: 5, confidence = their agreement, spec: at least 5) (ours)",
        ge=1,
        cap=10,
    )
    replicate_mode: str = _setting(
        "seed", "seed (different init and batches) | bootstrap (also resample episodes) (ours)"
    )
    grid_step: float = _setting(
        1.0, "step of the recommendation grid, threshold units (spec)", ge=0.5, le=100.0
    )
    confidence_radius: float = _setting(
        2.0,
        "replicate agrees when its pair is within this Euclidean distance (spec)",
        ge=0.0,
    )
    alternatives: int = _setting(3, "number of alternative pairs reported (spec)", ge=0, le=20)
    alternative_min_distance: float = _setting(
        5.0,
        "min Euclidean distance between recommended/alternatives (spec)",
        ge=0.0,
    )
    eval_max_states: int = _setting(
        4096,
        "states used per task when evaluating the grid (subsampled, seeded) (ours)",
        ge=1,
        cap=20_000,
    )

    # --- execution ---------------------------------------------------------
    seed: int = _setting(
        0, "one seed drives init, batches, splits and bootstrap (ours)", ge=0, lt=2**63
    )
    torch_threads: int = _setting(
        1,
        "torch intra-op threads during training (job engine: 1 per job)",
        ge=1,
        cap=2,
    )
    deterministic: bool = _setting(
        True, "torch.use_deterministic_algorithms during training (ours)"
    )

    def __post_init__(self) -> None:
        _validate(self)

    @classmethod
    def legacy(cls, overrides: Mapping[str, Any] | None = None) -> MQFConfig:
        """The earlier product (:data:`LEGACY`: paper reward, legacy estimator and stop), then ``overrides``."""
        return cls.from_overrides({**LEGACY, **dict(overrides or {})})

    @classmethod
    def public_code(cls, overrides: Mapping[str, Any] | None = None) -> MQFConfig:
        """The public code's MQF settings (:data:`PUBLIC_CODE`), then ``overrides``."""
        return cls.from_overrides({**PUBLIC_CODE, **dict(overrides or {})})

    # ------------------------------------------------------------------
    @property
    def n_basis(self) -> int:
        """K, the number of basis functions per agent."""
        return 2 * self.order + 1 if self.basis == "fourier" else self.order + 1

    def to_dict(self) -> dict[str, Any]:
        return dataclasses.asdict(self)

    @classmethod
    def from_overrides(
        cls,
        overrides: Mapping[str, Any] | None = None,
        *,
        base: MQFConfig | None = None,
        limits: bool = True,
    ) -> MQFConfig:
        """A config with ``overrides`` applied on ``base`` (defaults when None).

        Values may be strings (coerced by field type).  Raises ConfigError
        naming the key for unknown keys, uncoercible or out-of-range values,
        and (``limits``) for a value above its ``cap`` or a run whose
        :func:`estimated_work` exceeds :data:`WORK_MAX` (:func:`check_limits`).
        """
        base = base or cls()
        overrides = dict(overrides or {})
        fields = {f.name: f for f in dataclasses.fields(cls)}
        hints = typing.get_type_hints(cls)
        values = base.to_dict()
        for key, raw in overrides.items():
            if key not in fields:
                raise ConfigError(str(key), f"unknown setting; known: {', '.join(sorted(fields))}")
            values[key] = coerce_value(key, hints[key], raw)
        config = cls(**values)
        if limits:
            check_limits(config)
        return config

    @classmethod
    def from_dict(cls, data: Mapping[str, Any]) -> MQFConfig:
        """Exact inverse of :meth:`to_dict` (used when loading artifacts): a stored model
        loads whatever the training limits are now."""
        return cls.from_overrides(data, limits=False)


LEGACY: dict[str, Any] = {
    "reward": "paper",
    "estimator": "legacy",
    "max_steps": 20000,
    "replicates": 5,
}
"""Overrides that restore the product before the clinical reward and FQE: with the same
other settings it gives the same pair, confidence and stop step, bit for bit
(``tests/models/test_legacy_golden.py``)."""

PUBLIC_CODE: dict[str, Any] = {
    "hidden_width": 256,
    "batch_size": 512,
    "tau": 0.005,
    "max_method": "sampled",
    "eval_weights": "online",
    "loss": "huber",
}
"""Overrides that turn the shipped defaults into the public code's MQF runs (see the module doc).

``{**PUBLIC_CODE, "loss": "squared"}`` is the spec's "defaults" paragraph
exactly (it names no loss; the paper's equation is squared).
"""


def coerce_value(key: str, typ: Any, raw: Any) -> Any:
    """Coerce ``raw`` (possibly a CLI string) to the field type ``typ``."""
    try:
        if typ is bool:
            if isinstance(raw, bool):
                return raw
            if isinstance(raw, str) and raw.strip().lower() in {"1", "true", "yes", "on"}:
                return True
            if isinstance(raw, str) and raw.strip().lower() in {"0", "false", "no", "off"}:
                return False
            if isinstance(raw, int) and raw in (0, 1):
                return bool(raw)
            raise ValueError
        if typ is int:
            if isinstance(raw, bool):
                raise ValueError
            if isinstance(raw, str):
                raw = raw.strip().replace("_", "")
                f = float(raw)
            else:
                f = float(raw)
            if not math.isfinite(f) or f != int(f):
                raise ValueError
            return int(f)
        if typ is float:
            if isinstance(raw, bool):
                raise ValueError
            f = float(raw.strip()) if isinstance(raw, str) else float(raw)
            if not math.isfinite(f):
                raise ValueError
            return f
        if typ is str:
            if not isinstance(raw, str):
                raise ValueError
            return raw.strip()
    except (TypeError, ValueError):
        raise ConfigError(key, f"expected {getattr(typ, '__name__', typ)}, got {raw!r}") from None
    return raw


def parse_set_args(items: Iterable[str]) -> dict[str, str]:
    """``["gamma=0.9", "mixer=qmix"]`` -> ``{"gamma": "0.9", "mixer": "qmix"}`` (CLI ``--set``)."""
    out: dict[str, str] = {}
    for item in items:
        key, sep, value = item.partition("=")
        if not sep or not key.strip():
            raise ConfigError(item, "expected key=value, e.g. gamma=0")
        out[key.strip()] = value.strip()
    return out


def _bound_text(f: dataclasses.Field, *, caps: bool = True) -> str:
    """``"an integer in [1, 512]"``, ``"in (0, 1]"``, ``">= 0"``: a field's bounds in words."""
    m = f.metadata
    lo = m.get("ge", m.get("gt"))
    hi = m.get("cap") if caps and "cap" in m else m.get("le", m.get("lt"))
    kind = "an integer " if f.type in (int, "int") else ""
    fmt = (lambda v: f"{v:,}") if f.type in (int, "int") else (lambda v: f"{v:g}")
    if lo is not None and hi is not None:
        left = "[" if "ge" in m else "("
        right = ")" if hi == m.get("lt") and "cap" not in m else "]"
        if hi == 2**63:
            return f"{kind}in {left}{fmt(lo)}, 2^63)"
        return f"{kind}in {left}{fmt(lo)}, {fmt(hi)}{right}"
    if lo is not None:
        return f"{kind}{'>=' if 'ge' in m else '>'} {fmt(lo)}"
    return ""


def _check_bounds(c: MQFConfig, *, caps: bool) -> None:
    for f in dataclasses.fields(c):
        m, v = f.metadata, getattr(c, f.name)
        if isinstance(v, bool) or not isinstance(v, int | float):
            continue
        ok = (
            ("ge" not in m or v >= m["ge"])
            and ("gt" not in m or v > m["gt"])
            and ("le" not in m or v <= m["le"])
            and ("lt" not in m or v < m["lt"])
        )
        if not ok:
            raise ConfigError(f.name, f"must be {_bound_text(f)}, got {v!r}")
        if caps and "cap" in m and v > m["cap"]:
            raise ConfigError(
                f.name,
                f"must be at most {m['cap']:,} (the training limit, {LIMITS_DOC}), got {v!r}",
            )


def _validate(c: MQFConfig) -> None:
    def need(key: str, ok: bool, what: str) -> None:
        if not ok:
            raise ConfigError(key, f"{what}, got {getattr(c, key)!r}")

    _check_bounds(c, caps=False)
    need("basis", c.basis in BASES, f"one of {BASES}")
    need("activation", c.activation in ("tanh", "relu"), "tanh or relu")
    need("mixer", c.mixer in MIXERS, f"one of {MIXERS}")
    need("loss", c.loss in LOSSES, f"one of {LOSSES}")
    need("max_method", c.max_method in MAX_METHODS, f"one of {MAX_METHODS}")
    if c.max_method == "exact" and c.basis == "fourier":
        raise ConfigError(
            "max_method",
            "exact maximum needs basis polynomial or legendre, not fourier; "
            "set max_method=sampled or max_method=in_support",
        )
    need("eval_weights", c.eval_weights in EVAL_WEIGHTS, f"one of {EVAL_WEIGHTS}")
    from models.rewards import REWARDS

    need("reward", c.reward in REWARDS, f"one of {tuple(sorted(REWARDS))}")
    need("estimator", c.estimator in ESTIMATORS, f"one of {ESTIMATORS}")
    need("fqe_start", c.fqe_start in FQE_STARTS, f"one of {FQE_STARTS}")
    need("replicate_mode", c.replicate_mode in REPLICATE_MODES, f"one of {REPLICATE_MODES}")


#: The most torch threads a job uses (the field's cap): a worker's EXOTUNE_TORCH_THREADS above it
#: is lowered to it.
TORCH_THREADS_MAX: int = MQFConfig.__dataclass_fields__["torch_threads"].metadata["cap"]

LIMITS_DOC = "what one job may ask of a 2-core, 24 GiB machine, docs/adr/0017"
"""Where the caps come from (quoted in the errors)."""

#: The work of one sample outside the hidden layers' multiply-adds (inputs, basis, max,
#: optimiser): fitted so that width 512 costs what it measured against the shipped width 64
#: (19.6x a step, ``bench/bench_train_limits.py``).
SAMPLE_OVERHEAD = 30_000

#: The most :func:`estimated_work` a job may ask for: about 18x the shipped defaults' run
#: (3,000 steps, ~60 s on one thread on a quiet machine), half an hour or so of one thread
#: at the rates ``bench/bench_train_limits.py`` measured (docs/benchmarks.md; large batches
#: and many networks cost up to ~2.5x what the estimate says); it admits the public code's
#: settings (:data:`PUBLIC_CODE`, 3,000 steps, also with 5 replicates) and :data:`LEGACY`.
WORK_MAX = 4e12


def estimated_work(c: MQFConfig) -> float:
    """Multiply-adds of a whole run, roughly: ``max_steps x batch_size x networks x
    (hidden_layers x hidden_width^2 + sampled actions x n_basis + SAMPLE_OVERHEAD)``.

    The networks are the MQF replicates plus (``estimator=fqe``) the FQE ones; the
    sampled actions count when the max or the conservative term samples them.
    """
    networks = c.replicates + (c.fqe_replicates if c.estimator == "fqe" else 0)
    sampled = c.max_method == "sampled" or c.conservative_alpha > 0
    per_sample = (
        c.hidden_layers * c.hidden_width**2
        + (c.n_action_samples * c.n_basis if sampled else 0)
        + SAMPLE_OVERHEAD
    )
    return float(c.max_steps) * c.batch_size * networks * per_sample


def check_limits(c: MQFConfig) -> None:
    """The caps (``cap`` in the fields' metadata) and :data:`WORK_MAX`; ConfigError naming
    the setting past its cap, or ``max_steps`` for too much work altogether."""
    _check_bounds(c, caps=True)
    work = estimated_work(c)
    if work > WORK_MAX:
        most = int(WORK_MAX // (work / c.max_steps))
        raise ConfigError(
            "max_steps",
            f"the run's estimated work max_steps x batch_size x networks x (hidden_layers x "
            f"hidden_width^2 + sampled actions x n_basis + {SAMPLE_OVERHEAD:,}) is {work:.3g}, "
            f"more than the limit "
            f"{WORK_MAX:.3g} ({LIMITS_DOC}); with these sizes max_steps may be at most "
            f"{most:,}, or make the networks, the batch or the replicates smaller",
        )


def config_help() -> dict[str, str]:
    """Setting name -> its help (the field's ``metadata["help"]``), in declaration order."""
    return {f.name: f.metadata["help"] for f in dataclasses.fields(MQFConfig)}


def _schema_bounds(m: Mapping[str, Any]) -> dict[str, Any]:
    """JSON Schema's words for a field's bounds (the cap, when there is one, is its maximum)."""
    out: dict[str, Any] = {}
    if "ge" in m:
        out["minimum"] = m["ge"]
    if "gt" in m:
        out["exclusiveMinimum"] = m["gt"]
    if "cap" in m:
        out["maximum"] = m["cap"]
    elif "le" in m:
        out["maximum"] = m["le"]
    elif "lt" in m:
        out["exclusiveMaximum"] = m["lt"]
    return out


def config_bounds() -> dict[str, str]:
    """Setting name -> its bounds in words (the caps included), for the CLI help; "" if none."""
    return {f.name: _bound_text(f) for f in dataclasses.fields(MQFConfig)}


def config_schema() -> dict[str, Any]:
    """JSON Schema of the config overrides, from the fields' types, defaults and help."""
    kinds = {bool: "boolean", int: "integer", float: "number", str: "string"}
    hints = typing.get_type_hints(MQFConfig)
    return {
        "type": "object",
        "additionalProperties": False,
        "properties": {
            f.name: {
                "type": kinds[hints[f.name]],
                "default": f.default,
                "description": f.metadata["help"],
                **_schema_bounds(f.metadata),
            }
            for f in dataclasses.fields(MQFConfig)
        },
    }


__all__ = [
    "LEGACY",
    "PUBLIC_CODE",
    "SAMPLE_OVERHEAD",
    "TORCH_THREADS_MAX",
    "WORK_MAX",
    "ConfigError",
    "MQFConfig",
    "check_limits",
    "coerce_value",
    "config_bounds",
    "config_help",
    "config_schema",
    "estimated_work",
    "parse_set_args",
]
