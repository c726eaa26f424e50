"""Benchmarks for the offline MQF learner (models/).

    .venv/bin/python bench/bench_mqf.py [--quick] [--threads N] [--budget S] [--fqe] [--fqe-lengths L,...]

1. Update throughput (updates/s) at the public code's size (3x256 tanh, batch
   512, N=1000 sampled max) side by side with d3rlpy 2.8.1 IQL (continuous 2-D action) and
   DQN (the recorded pairs as discrete actions) on the same transitions, batch
   and width; d3rlpy is measured with its own replay-buffer sampling
   ("sample+update") and on a pre-sampled batch ("update only").  Also the
   5-replicate stacked update, public-code size and shipped defaults (3x64, batch 256, exact max).
2. Closeness to the machine limit: analytic FLOPs of one MQF update / its time,
   against a dense float32 matmul (and bmm) of the same sizes, same run.
3. Time to a converged recommendation for the demo patient (49 pairs x 10
   episodes x 800 samples at 20 Hz, task "vertical", simulator seed 7, profile
   "typical"), 5 replicates included, from the episode arrays (dataset build
   included) to the convergence rule (docs/design/mqf.md), for each max method (sampled,
   exact, in_support) at the shipped defaults, with 2 torch threads (the whole
   machine) and 1 (what a job uses).  Without --quick also two ablations at
   2 threads, time-capped: the shipped defaults watching the online weights,
   and the public code's settings (``MQFConfig.public_code()``).

4. ``--fqe``: the shipped defaults (clinical reward, fitted Q evaluation):
   time from the episode arrays to the model with its recommendation and
   interval, one torch thread.  ``--fqe-lengths 2000,5000,...``: how far the
   FQE pair moves with training length, with its ground-truth regret
   (``models.ground_truth``).  ``--set key=value`` overrides the config of both.

Prints a markdown table and writes bench/out/mqf.json.  The machine is shared;
numbers are medians of repeated timings where cheap, single runs otherwise.
"""

from __future__ import annotations

import argparse
import json
import os
import pathlib
import platform
import statistics
import sys
import time
import warnings

import numpy as np
import torch

ROOT = pathlib.Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from models.config import PUBLIC_CODE, MQFConfig, parse_set_args  # noqa: E402
from models.data import build_transitions, make_scaling, split_episodes  # noqa: E402
from models.episode import Episode  # noqa: E402
from models.mqf import MQFLearner, make_train_data, seed_everything, torch_runtime  # noqa: E402
from models.train import TrainingRun  # noqa: E402

PUBLIC_SIZE = {
    k: PUBLIC_CODE[k] for k in ("hidden_width", "batch_size", "max_method")
}  # d3rlpy-comparable size


PUB1 = "MQF 1 replicate, 3x256, batch 512, sampled max (public-code size)"
PUB5 = "MQF 5 replicates stacked, 3x256, batch 512, sampled max (public-code size)"
SHIP5 = "MQF 5 replicates stacked, shipped defaults (3x64, batch 256, exact max)"

# --- data ----------------------------------------------------------------------


def demo_episodes(task: str = "vertical") -> tuple[list[Episode], str]:
    """The demo patient: 49 pairs (20..50 step 5) x 10 episodes x 800 samples (40 s at 20 Hz), seed 7."""
    try:
        from models.simulator import paper_grid, simulate_episodes

        eps: list[Episode] = list(
            simulate_episodes(
                [task], paper_grid(), episodes_per_pair=10, duration_s=40.0, rate_hz=20.0, seed=7
            )
        )
        return eps, "models.simulator (typical profile)"
    except ImportError:
        sys.path.insert(0, str(ROOT / "tests" / "models"))
        from conftest import synth_dataset  # type: ignore[import-not-found]

        return synth_dataset(
            0, episodes_per_pair=10, n=800, tasks=(task,)
        ), "tests/models/conftest synthetic"


# --- MQF throughput --------------------------------------------------------------


def mqf_learner(eps: list[Episode], cfg: MQFConfig):  # noqa: ANN201
    rng, gen = seed_everything(cfg.seed)
    sc = make_scaling(eps, cfg)
    ts = build_transitions(eps, sc, cfg)
    tr, _ = split_episodes(eps, cfg.val_fraction, rng)
    return MQFLearner(cfg, sc.state_dim, gen), make_train_data(ts, tr, cfg, rng), ts


def time_updates(fn, n: int, repeats: int = 3, warmup: int = 3) -> float:  # noqa: ANN001
    """Median updates/s over ``repeats`` blocks of ``n`` calls."""
    for _ in range(warmup):
        fn()
    rates = []
    for _ in range(repeats):
        t = time.perf_counter()
        for _ in range(n):
            fn()
        rates.append(n / (time.perf_counter() - t))
    return statistics.median(rates)


def mqf_updates_per_s(eps, cfg: MQFConfig, n: int, repeats: int) -> float:  # noqa: ANN001
    with torch_runtime(cfg.torch_threads, cfg.deterministic):
        learner, data, _ = mqf_learner(eps, cfg)
        return time_updates(lambda: learner.update(data, learner.sample_indices(data)), n, repeats)


def mqf_flops_per_update(cfg: MQFConfig, state_dim: int = 3) -> float:
    """Analytic FLOPs of one update (matmuls and the sampled-max product; elementwise ops ignored).

    Online coefficient nets: forward + backward ~ 3x forward (first-layer input grad skipped, ignored);
    target nets: one forward on s' (skipped when gamma = 0); sampled max: B x K x N per agent.
    """
    w, layers, k, b = cfg.hidden_width, cfg.hidden_layers, cfg.n_basis, cfg.batch_size
    fwd = 2 * b * (state_dim * w + (layers - 1) * w * w + w * k)
    groups = 2 * cfg.replicates
    total = groups * fwd * (3 + (1 if cfg.gamma > 0 else 0))
    if cfg.max_method == "sampled" and cfg.gamma > 0:
        total += groups * 2 * b * k * cfg.n_action_samples
    return float(total)


def matmul_flops_per_s(b: int, w: int, groups: int, repeats: int = 5) -> dict[str, float]:
    """Dense float32 GEMM of the dominant size: [B, W] @ [W, W], single and batched over groups."""
    g = torch.Generator().manual_seed(0)
    x, m = torch.randn(b, w, generator=g), torch.randn(w, w, generator=g)
    xb, mb = torch.randn(groups, b, w, generator=g), torch.randn(groups, w, w, generator=g)
    n = max(20, int(2e9 / (2 * b * w * w)))
    out = {}
    for name, fn, flops in (
        ("mm", lambda: x @ m, 2 * b * w * w),
        ("bmm", lambda: torch.bmm(xb, mb), 2 * groups * b * w * w),
    ):
        out[name] = time_updates(fn, max(5, n // (groups if name == "bmm" else 1)), repeats) * flops
    return out


# --- d3rlpy ----------------------------------------------------------------------


def d3rlpy_rates(
    eps, batch: int, width: int, layers: int, n: int, repeats: int
) -> dict[str, float] | str:  # noqa: ANN001
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            import d3rlpy
            from d3rlpy.dataset import MDPDataset
            from d3rlpy.models.encoders import VectorEncoderFactory
    except ImportError:
        return "d3rlpy not installed (pip install d3rlpy==2.8.1); column skipped"
    cfg = MQFConfig.from_overrides(PUBLIC_SIZE)
    sc = make_scaling(eps, cfg)
    obs = np.concatenate(
        [sc.scale_states(e.angle_deg, e.biceps_effort, e.triceps_effort) for e in eps]
    )
    act = np.concatenate(
        [
            np.repeat(sc.scale_actions(e.biceps_threshold, e.triceps_threshold)[None], len(e), 0)
            for e in eps
        ]
    )
    from models.data import episode_samples, reward_spec

    spec = reward_spec(cfg)

    def rewards(e: Episode) -> np.ndarray:  # r(s_t, a, s_t+1); the last sample has no successor
        src = np.arange(len(e) - 1)
        r = spec.team_reward(
            episode_samples(e, src),
            e.biceps_threshold,
            e.triceps_threshold,
            episode_samples(e, src + 1),
        )
        return np.r_[r, 0.0]

    rew = np.concatenate([rewards(e) for e in eps]).astype(np.float32)
    timeouts = np.concatenate([np.r_[np.zeros(len(e) - 1), 1.0] for e in eps]).astype(np.float32)
    terminals = np.zeros_like(timeouts)
    pairs = sorted({e.pair for e in eps})
    disc = np.concatenate([np.full(len(e), pairs.index(e.pair)) for e in eps]).astype(np.int64)
    enc = VectorEncoderFactory(hidden_units=[width] * layers, activation="tanh")
    d3rlpy.seed(0)
    out: dict[str, float] = {}
    for name in ("IQL", "DQN"):
        if name == "IQL":
            ds = MDPDataset(
                obs,
                act.astype(np.float32),
                rew,
                terminals,
                timeouts,
                action_space=d3rlpy.ActionSpace.CONTINUOUS,
            )
            algo = d3rlpy.algos.IQLConfig(
                batch_size=batch,
                actor_encoder_factory=enc,
                critic_encoder_factory=enc,
                value_encoder_factory=enc,
            ).create(device="cpu:0")
        else:
            ds = MDPDataset(
                obs,
                disc,
                rew,
                terminals,
                timeouts,
                action_space=d3rlpy.ActionSpace.DISCRETE,
                action_size=len(pairs),
            )
            algo = d3rlpy.algos.DQNConfig(
                batch_size=batch, encoder_factory=enc, learning_rate=1e-3
            ).create(device="cpu:0")
        algo.build_with_dataset(ds)
        out[f"{name}_sample_update"] = time_updates(
            lambda a=algo, d=ds: a.update(d.sample_transition_batch(batch)), n, repeats
        )
        fixed = ds.sample_transition_batch(batch)
        out[f"{name}_update_only"] = time_updates(lambda a=algo, f=fixed: a.update(f), n, repeats)
        out[f"{name}_sample_only"] = time_updates(
            lambda d=ds: d.sample_transition_batch(batch), n, repeats
        )
    out["d3rlpy_version"] = d3rlpy.__version__  # type: ignore[assignment]
    return out


def paired_ratio(eps, threads: int, n: int, pairs: int) -> dict:  # noqa: ANN001
    """MQF (1 replicate, defaults) / IQL updates/s, measured in alternating blocks.

    The machine is shared: alternating short blocks and taking the median of
    the per-pair ratios cancels slow load changes that separate timings suffer from.
    """
    import d3rlpy
    from d3rlpy.dataset import MDPDataset
    from d3rlpy.models.encoders import VectorEncoderFactory

    cfg = MQFConfig.from_overrides({**PUBLIC_SIZE, "replicates": 1, "torch_threads": threads})
    with torch_runtime(threads, True):
        learner, data, ts = mqf_learner(eps, cfg)
        sc = make_scaling(eps, cfg)
        obs = np.concatenate(
            [sc.scale_states(e.angle_deg, e.biceps_effort, e.triceps_effort) for e in eps]
        )
        act = np.concatenate(
            [
                np.repeat(
                    sc.scale_actions(e.biceps_threshold, e.triceps_threshold)[None], len(e), 0
                )
                for e in eps
            ]
        ).astype(np.float32)
        rew = np.zeros(len(obs), np.float32)
        timeouts = np.concatenate([np.r_[np.zeros(len(e) - 1), 1.0] for e in eps]).astype(
            np.float32
        )
        ds = MDPDataset(
            obs,
            act,
            rew,
            np.zeros_like(timeouts),
            timeouts,
            action_space=d3rlpy.ActionSpace.CONTINUOUS,
        )
        enc = VectorEncoderFactory(hidden_units=[256] * 3, activation="tanh")
        iql = d3rlpy.algos.IQLConfig(
            batch_size=512,
            actor_encoder_factory=enc,
            critic_encoder_factory=enc,
            value_encoder_factory=enc,
        ).create(device="cpu:0")
        iql.build_with_dataset(ds)
        ratios, m_rates, i_rates = [], [], []
        for _ in range(pairs):
            m = time_updates(
                lambda: learner.update(data, learner.sample_indices(data)), n, 1, warmup=1
            )
            i = time_updates(lambda: iql.update(ds.sample_transition_batch(512)), n, 1, warmup=1)
            m_rates.append(m)
            i_rates.append(i)
            ratios.append(m / i)
    return {
        "median_ratio": statistics.median(ratios),
        "ratios": ratios,
        "mqf_rates": m_rates,
        "iql_rates": i_rates,
    }


# --- time to a converged recommendation --------------------------------------------


def time_to_recommendation(eps, over: dict, budget_s: float) -> dict:  # noqa: ANN001
    """From the episode arrays to the convergence rule (dataset build included), then the model.

    ``seconds_to_converged``: TrainingRun construction (scaling, transitions,
    split, pools, init) plus training until the rule stops it (or the budget).
    ``seconds_finish``: building the model afterwards (stored recommendation,
    confidence, alternatives and the held-out offline evaluation).
    """
    cfg = MQFConfig.from_overrides(over)
    t0 = time.perf_counter()
    deadline = t0 + budget_s
    run = TrainingRun(
        eps, cfg, task=str(eps[0].task), should_stop=lambda: time.perf_counter() > deadline
    )
    t_setup = time.perf_counter() - t0
    for _ in run:
        pass
    t_conv = time.perf_counter() - t0
    model = run.finish()
    total = time.perf_counter() - t0
    rec = model.manifest["recommendations"][str(eps[0].task)]
    tr = model.manifest["training"]
    return {
        "setting": over,
        "seconds_to_converged": round(t_conv, 2),
        "seconds_setup": round(t_setup, 2),
        "seconds_finish": round(total - t_conv, 2),
        "seconds_total": round(total, 2),
        "steps": tr["steps"],
        "updates_per_s": round(tr["steps"] / max(t_conv - t_setup, 1e-9), 1),
        "stop_reason": tr["stop_reason"],
        "converged": tr["converged"],
        "recommendation": [rec["biceps_threshold"], rec["triceps_threshold"]],
        "confidence": rec["confidence"],
        "replicate_pairs": rec["replicate_pairs"],
        "history": [h[str(eps[0].task)] for h in tr["recommendation_history"]],
        "support": rec["support"],
        "td_error_heldout": model.manifest["evaluation"]["td_error"],
    }


def fqe_timing(eps, threads: int, budget_s: float, over: dict | None = None) -> dict:  # noqa: ANN001
    """Shipped defaults (clinical reward, FQE): job start to the recommendation with its interval."""
    r = time_to_recommendation(eps, {**(over or {}), "torch_threads": threads}, budget_s)
    return r


def fqe_lengths(eps, lengths: list[int], threads: int, over: dict | None = None) -> dict:  # noqa: ANN001
    """How far the FQE recommendation moves with training length.

    One run of ``max(lengths)`` steps with the settle rule switched off
    (tolerances 0); the pair recorded at step L is the pair a run with
    ``max_steps=L`` returns (same seed, same draws, the same target weights).
    """
    cfg = MQFConfig.from_overrides(
        {
            "torch_threads": threads,
            "max_steps": max(lengths),
            "value_tolerance": 0.0,
            "td_tolerance": 0.0,
            **(over or {}),
        }
    )
    task = str(eps[0].task)
    t0 = time.perf_counter()
    run = TrainingRun(eps, cfg, task=task)
    elapsed: dict[int, float] = {}
    for step, _ in run:
        if step in lengths:
            elapsed.setdefault(step, time.perf_counter() - t0)
    model = run.finish()
    tr = model.manifest["training"]
    hist = [h[task] for h in tr["recommendation_history"]]
    watch = tr["watch_history"]
    out = []
    for n in sorted(lengths):
        k = n // cfg.eval_interval - 1
        if k < 0 or k >= len(hist):
            continue
        out.append(
            {
                "steps": n,
                "seconds": round(elapsed.get(n, float("nan")), 1),
                "pair": hist[k],
                "moved_from_previous": None,
                **{key: round(v, 4) for key, v in watch[k].items()},
            }
        )
    for a, b in zip(out, out[1:], strict=False):
        b["moved_from_previous"] = round(
            float(np.hypot(b["pair"][0] - a["pair"][0], b["pair"][1] - a["pair"][1])), 2
        )
    final = model.pair_values()
    top = sorted(final, key=lambda v: -v["mean"])[:5]
    try:  # ground truth of the demo patient (the simulator's fixed score), when it is there
        from models.ground_truth import TrueValues, regret
        from models.simulator import paper_grid

        truth = TrueValues("typical", task)  # type: ignore[arg-type]
        grid = paper_grid()
        for row in out:
            row["regret"] = round(regret(truth, grid, tuple(row["pair"])), 3)
        values = truth.of(grid)
        best_true = max(values, key=values.get)
    except ImportError:
        best_true = None
    return {"lengths": out, "top5_at_end": top, "history": hist, "best_true_pair": best_true}


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument(
        "--quick", action="store_true", help="fewer timing repeats, one convergence run per setting"
    )
    ap.add_argument(
        "--threads",
        type=int,
        default=2,
        help="torch threads for every measurement (job engine uses 1)",
    )
    ap.add_argument("--budget", type=float, default=180.0, help="time cap (s) per convergence run")
    ap.add_argument(
        "--ablation-budget", type=float, default=90.0, help="time cap (s) per ablation run"
    )
    ap.add_argument(
        "--converge-threads", default="2,1", help="torch threads of the convergence runs"
    )
    ap.add_argument("--skip-converge", action="store_true")
    ap.add_argument(
        "--set", action="append", default=[], help="config override for the FQE runs, key=value"
    )
    ap.add_argument(
        "--fqe", action="store_true", help="time the shipped FQE recommendation (one thread)"
    )
    ap.add_argument(
        "--fqe-lengths",
        default="",
        help="comma-separated training lengths, e.g. 2000,5000,10000,20000: how far the FQE pair moves",
    )
    ap.add_argument("--skip-throughput", action="store_true")
    args = ap.parse_args()
    n, repeats = (20, 2) if args.quick else (50, 3)
    th = args.threads
    torch.set_num_threads(th)
    result: dict = {
        "load_avg_at_start": os.getloadavg(),
        "machine": {
            "cpus": os.cpu_count(),
            "threads": th,
            "torch": torch.__version__,
            "python": platform.python_version(),
            "processor": platform.processor(),
        },
    }
    t = time.perf_counter()
    eps, source = demo_episodes()
    result["data"] = {
        "source": source,
        "episodes": len(eps),
        "samples": int(sum(len(e) for e in eps)),
        "simulate_s": round(time.perf_counter() - t, 2),
    }
    print(f"data: {source}, {len(eps)} episodes, {result['data']['samples']} samples", flush=True)

    # 1. throughput
    tp: dict = {}
    base = {"torch_threads": th}
    lim: dict = {}
    if not args.skip_throughput:
        for label, over in (
            (PUB1, {**PUBLIC_SIZE, "replicates": 1}),
            (
                "MQF 1 replicate, 3x256, batch 512, exact max",
                {**PUBLIC_SIZE, "replicates": 1, "max_method": "exact"},
            ),
            (PUB5, dict(PUBLIC_SIZE)),
            (SHIP5, {}),
        ):
            cfg = MQFConfig.from_overrides({**base, **over})
            tp[label] = {
                "updates_per_s": mqf_updates_per_s(eps, cfg, n, repeats),
                "setting": over,
                "flops_per_update": mqf_flops_per_update(cfg),
            }
            print(label, f"{tp[label]['updates_per_s']:.1f} upd/s", flush=True)
        d3 = d3rlpy_rates(eps, 512, 256, 3, n, repeats)
        if isinstance(d3, dict):
            d3["paired_ratio_mqf_over_iql"] = paired_ratio(eps, th, n, 5 if args.quick else 7)
        tp["d3rlpy"] = d3
        print("d3rlpy", d3, flush=True)

        # 2. machine limit
        mm = matmul_flops_per_s(512, 256, 10)
        lim = {"matmul_gflops": mm["mm"] / 1e9, "bmm10_gflops": mm["bmm"] / 1e9}
        for label, key in (
            ("1 replicate, 3x256", PUB1),
            ("5 replicates, 3x256", PUB5),
            ("5 replicates, shipped", SHIP5),
        ):
            cfg = MQFConfig.from_overrides({**base, **tp[key]["setting"]})
            achieved = tp[key]["updates_per_s"] * mqf_flops_per_update(cfg)
            lim[label] = {
                "update_gflops": achieved / 1e9,
                "share_of_matmul": achieved / mm["mm"],
                "share_of_bmm": achieved / mm["bmm"],
            }
        print("limit", lim, flush=True)
    result["throughput"] = tp
    result["machine_limit"] = lim

    # 3. time to converged recommendation
    conv = []
    if not args.skip_converge:
        runs = []
        for cth in (int(x) for x in args.converge_threads.split(",")):
            for method in ("sampled", "exact", "in_support"):
                label = f"shipped, {method}" + (
                    " (default)" if method == MQFConfig().max_method else ""
                )
                runs.append((label, {"max_method": method, "torch_threads": cth}, args.budget))
        if not args.quick:
            runs.append(
                (
                    "ablation: shipped, online weights",
                    {"eval_weights": "online", "torch_threads": th},
                    args.ablation_budget,
                )
            )
            runs.append(
                (
                    "ablation: public code",
                    {**PUBLIC_CODE, "torch_threads": th},
                    args.ablation_budget,
                )
            )
        for label, over, budget in runs:
            r = time_to_recommendation(eps, over, budget)
            r["label"] = label
            r["threads"] = over["torch_threads"]
            r["load_avg_1m_after"] = os.getloadavg()[0]
            conv.append(r)
            print(
                label,
                {
                    k: r[k]
                    for k in (
                        "threads",
                        "seconds_to_converged",
                        "seconds_finish",
                        "steps",
                        "stop_reason",
                        "recommendation",
                        "confidence",
                        "load_avg_1m_after",
                    )
                },
                flush=True,
            )
    result["time_to_recommendation"] = conv

    # 4. fitted Q evaluation (shipped defaults): timing and training length
    if args.fqe:
        r = fqe_timing(eps, 1, args.budget, parse_set_args(args.set))
        result["fqe_timing"] = r
        print(
            "fqe timing",
            {
                k: r[k]
                for k in (
                    "seconds_total",
                    "seconds_setup",
                    "seconds_finish",
                    "steps",
                    "updates_per_s",
                    "stop_reason",
                    "recommendation",
                    "confidence",
                )
            },
            flush=True,
        )
    if args.fqe_lengths:
        lengths = [int(x) for x in args.fqe_lengths.split(",")]
        r = fqe_lengths(eps, lengths, 1, parse_set_args(args.set))
        r["overrides"] = args.set
        result["fqe_lengths"] = r
        for row in r["lengths"]:
            print("fqe length", row, flush=True)

    out = ROOT / "bench" / "out"
    out.mkdir(parents=True, exist_ok=True)
    result["load_avg_at_end"] = os.getloadavg()
    (out / "mqf.json").write_text(json.dumps(result, indent=2, default=str))
    print_tables(result)


def print_tables(r: dict) -> None:
    la, lb = r["load_avg_at_start"], r.get("load_avg_at_end")
    print(
        f"\nload average at start {la[0]:.2f} {la[1]:.2f} {la[2]:.2f}"
        + (f", at end {lb[0]:.2f} {lb[1]:.2f} {lb[2]:.2f}" if lb else "")
    )
    tp = r["throughput"]
    if tp:
        print(f"\n### MQF update throughput ({r['machine']['threads']} torch threads)\n")
        print("| learner | updates/s | GFLOP/update |")
        print("|---|---:|---:|")
        for k, v in tp.items():
            if k != "d3rlpy":
                print(f"| {k} | {v['updates_per_s']:.1f} | {v['flops_per_update'] / 1e9:.3f} |")
        d3 = tp["d3rlpy"]
        if isinstance(d3, str):
            print(f"| d3rlpy | {d3} | |")
        else:
            for k in (
                "IQL_sample_update",
                "IQL_update_only",
                "DQN_sample_update",
                "DQN_update_only",
            ):
                print(
                    f"| d3rlpy {d3['d3rlpy_version']} {k} (3x256 tanh, batch 512) | {d3[k]:.1f} | |"
                )
            mqf = tp[PUB1]["updates_per_s"]
            print(
                f"\nMQF (1 replicate, 3x256) / IQL: {mqf / d3['IQL_sample_update']:.2f}x with d3rlpy sampling, "
                f"{mqf / d3['IQL_update_only']:.2f}x update only"
            )
            pr = d3.get("paired_ratio_mqf_over_iql")
            if pr:
                print(
                    f"MQF / IQL (sample+update) timed in alternating blocks: median {pr['median_ratio']:.2f}x, "
                    f"per block {[round(x, 2) for x in pr['ratios']]}"
                )
        lim = r["machine_limit"]
        print(
            f"\n### Machine limit: dense matmul [512,256]x[256,256] = {lim['matmul_gflops']:.1f} GFLOP/s, "
            f"bmm x10 = {lim['bmm10_gflops']:.1f} GFLOP/s\n"
        )
        print("| update | GFLOP/s | share of mm | share of bmm |")
        print("|---|---:|---:|---:|")
        for k, v in lim.items():
            if isinstance(v, dict):
                print(
                    f"| {k} | {v['update_gflops']:.1f} | {v['share_of_matmul']:.0%} | {v['share_of_bmm']:.0%} |"
                )
    if r["time_to_recommendation"]:
        print(
            "\n### Time to a converged recommendation (demo patient, task vertical, 5 replicates)\n"
        )
        print(
            "| run | threads | s to converged | s finish | steps | updates/s | stop | pair | confidence "
            "| never recorded | load 1m |"
        )
        print("|---|---:|---:|---:|---:|---:|---|---|---:|---|---:|")
        for c in r["time_to_recommendation"]:
            print(
                f"| {c['label']} | {c['threads']} | {c['seconds_to_converged']:.1f} | {c['seconds_finish']:.1f} | "
                f"{c['steps']} | {c['updates_per_s']:.0f} | {c['stop_reason']} | "
                f"({c['recommendation'][0]:g}, {c['recommendation'][1]:g}) | {c['confidence']:.1f} | "
                f"{c['support']['never_recorded']} | {c['load_avg_1m_after']:.1f} |"
            )


if __name__ == "__main__":
    main()
