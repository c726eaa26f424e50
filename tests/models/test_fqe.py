"""Fitted Q evaluation of holding a pair: known answers, intervals, the model's stored values."""

from __future__ import annotations

import numpy as np
import pytest

from models.config import MQFConfig
from models.data import build_transitions, make_scaling, split_episodes
from models.fqe import FittedQEvaluation, pair_pools
from models.mqf import seed_everything, settled, torch_runtime
from models.train import TrainedModel, fit

from .conftest import synth_dataset

PAIRS = [20.0, 35.0, 50.0]


def _constant_reward_fqe(gamma: float, steps: int, noise: float = 0.0, **over):
    """3 x 3 pairs, each transition's team reward r_p + zero-mean noise (a known answer)."""
    eps = synth_dataset(2, pairs_b=PAIRS, pairs_t=PAIRS, episodes_per_pair=3, n=120)
    cfg = MQFConfig.from_overrides(
        {"gamma": gamma, "hidden_width": 32, "batch_size": 128, "fqe_replicates": 3, **over}
    )
    truth = {
        (b, t): 0.3 + 0.02 * (b - 20) - 0.01 * (t - 35) ** 2 / 15 for b in PAIRS for t in PAIRS
    }
    with torch_runtime(1, True):
        np_rng, _ = seed_everything(0)
        sc = make_scaling(eps, cfg)
        ts = build_transitions(eps, sc, cfg)
        r = np.array([truth[eps[int(i)].pair] for i in ts.episode_index])
        r = r + noise * np_rng.standard_normal(len(r))
        ts.rewards[:] = np.stack([r, np.zeros_like(r)], 1).astype(np.float32)
        tr, va = split_episodes(eps, cfg.val_fraction, np_rng)
        fqe = FittedQEvaluation(ts, tr, va, sc, cfg, ("vertical",))
        for _ in range(steps):
            fqe.step()
        return fqe, truth


def test_gamma0_value_is_the_mean_first_reward():
    fqe, truth = _constant_reward_fqe(0.0, 1500, noise=0.05)
    vals = fqe.pair_values("vertical")
    assert len(vals) == 9 and all(v["episodes"] == 3 for v in vals)
    for v in vals:
        want = truth[(v["biceps_threshold"], v["triceps_threshold"])]
        assert v["mean"] == pytest.approx(want, abs=0.03), v
        assert v["ci_low"] <= v["mean"] <= v["ci_high"]
        assert v["own_starts"]["mean"] == pytest.approx(want, abs=0.03)
    best = max(vals, key=lambda v: v["mean"])
    assert (best["biceps_threshold"], best["triceps_threshold"]) == max(truth, key=truth.get)
    assert best["p_best"] >= 0.5 and best["p_within_delta"] >= best["p_best"]
    assert sum(v["p_best"] for v in vals) == pytest.approx(1.0)


def test_discounted_value_of_a_constant_reward():
    """Holding p forever (time-outs bootstrap) with reward r_p is worth r_p / (1 - gamma)."""
    fqe, truth = _constant_reward_fqe(0.5, 2500)
    for v in fqe.pair_values("vertical"):
        want = truth[(v["biceps_threshold"], v["triceps_threshold"])] / (1 - 0.5)
        assert v["mean"] == pytest.approx(want, abs=0.05), v
    check = fqe.validation()
    assert check["held_out"] is True and check["td_error"] < 1e-3


def test_bootstrap_keeps_every_pair_and_its_count():
    eps = synth_dataset(3, pairs_b=PAIRS, pairs_t=[20.0, 50.0], episodes_per_pair=3, n=60)
    cfg = MQFConfig()
    sc = make_scaling(eps, cfg)
    ts = build_transitions(eps, sc, cfg)
    train = np.arange(len(eps))
    data = pair_pools(ts, train, 4, np.random.default_rng(0))
    per_ep = np.bincount(ts.episode_index)
    for r in range(4):
        rows = data.pools[r, : int(data.pool_sizes[r])].numpy()
        picked = np.unique(ts.episode_index[rows])
        count = {}
        for p in picked:
            count[eps[p].pair] = count.get(eps[p].pair, 0)
        assert {eps[p].pair for p in picked} == {e.pair for e in eps}
        # every pair contributes as many episodes' worth of transitions as it has
        for pair in {e.pair for e in eps}:
            mine = [i for i, e in enumerate(eps) if e.pair == pair]
            n_rows = np.isin(ts.episode_index[rows], mine).sum()
            assert n_rows == 3 * per_ep[mine[0]]
    # the replicates differ (resampled), so the interval is not a seed artefact alone
    assert not all(
        np.array_equal(data.pools[0].numpy(), data.pools[r].numpy()) for r in range(1, 4)
    )


def test_one_replicate_has_no_interval():
    fqe, _ = _constant_reward_fqe(0.0, 20, fqe_replicates=1)
    v = fqe.pair_values("vertical")[0]
    assert v["ci_low"] is None and v["ci_high"] is None and v["mean"] == v["mean"]


def test_settled_rule():
    h = [{"v": 10.0, "td": 1.0}, {"v": 10.05, "td": 1.02}, {"v": 10.02, "td": 0.99}]
    tol = {"v": 0.01, "td": 0.05}
    assert settled(h, 3, tol)
    assert not settled(h, 4, tol)  # too few evaluations
    assert not settled(h + [{"v": 10.3, "td": 1.0}], 3, tol)  # the value still rising
    assert not settled(h + [{"v": 10.02, "td": 1.2}], 3, tol)  # the TD error moving
    assert not settled(h + [{"v": float("nan"), "td": 1.0}], 3, tol)


TINY = {
    "hidden_width": 32,
    "batch_size": 64,
    "replicates": 2,
    "fqe_replicates": 3,
    "max_steps": 150,
    "eval_interval": 50,
    "log_interval": 50,
}


def test_model_stores_pair_values(small_episodes):
    m = fit(small_episodes, MQFConfig.from_overrides(TINY), task="vertical")
    assert m.config.estimator == "fqe" and m.manifest["reward"]["name"] == "clinical"
    assert set(m.manifest["reward"]["params"]["weights"]) >= {"effort_mean", "path_per_min"}
    vals = m.pair_values()
    assert vals == m.pair_values("vertical") == m.manifest["evaluation"]["pair_values"]["vertical"]
    assert {(v["biceps_threshold"], v["triceps_threshold"]) for v in vals} == {
        e.pair for e in small_episodes
    }
    for v in vals:
        assert {
            "biceps_threshold",
            "triceps_threshold",
            "mean",
            "ci_low",
            "ci_high",
            "episodes",
        } <= set(v)
        assert v["episodes"] == 2 and v["ci_low"] <= v["mean"] <= v["ci_high"]
    rec = m.manifest["recommendations"]["vertical"]
    top = max(vals, key=lambda v: v["mean"])
    assert (rec["biceps_threshold"], rec["triceps_threshold"]) == (
        top["biceps_threshold"],
        top["triceps_threshold"],
    )
    assert rec["confidence"] == top["p_within_delta"] and rec["estimator"] == "fqe"
    assert rec["support"]["never_recorded"] is False and len(rec["replicate_pairs"]) == 3
    ev = m.manifest["evaluation"]
    assert ev["fqe"]["replicates"] == 3 and ev["fqe"]["start"] == "all"
    assert ev["fqe"]["td_error"] >= 0 and "fitted Q evaluation" in ev["method"]
    assert ev["fqe"]["min_train_episodes_per_pair"] == 2 and ev["fqe"]["interval_note"] is None
    hist = m.manifest["training"]["recommendation_history"]
    assert hist[-1]["vertical"] == [rec["biceps_threshold"], rec["triceps_threshold"]]
    assert len(m.manifest["training"]["watch_history"]) == 3
    # stored and loaded, the values are the same; the typed recommendation reads the pair
    m2 = TrainedModel.from_bytes(m.to_bytes())
    assert m2.pair_values() == vals
    assert m2.recommendations()[0].pair == (rec["biceps_threshold"], rec["triceps_threshold"])


def test_own_starts_and_determinism(small_episodes):
    a = fit(small_episodes, MQFConfig.from_overrides({**TINY, "fqe_start": "own"}), task="vertical")
    b = fit(small_episodes, MQFConfig.from_overrides({**TINY, "fqe_start": "own"}), task="vertical")
    assert a.pair_values() == b.pair_values()
    for v in a.pair_values():
        assert v["start"] == "own" and v["mean"] == v["own_starts"]["mean"]


def test_one_training_episode_per_pair_is_said(small_episodes):
    # two episodes per pair, one held out: one left per pair, which a resample cannot vary
    m = fit(
        small_episodes,
        MQFConfig.from_overrides({**TINY, "max_steps": 50, "val_fraction": 0.5}),
        task="vertical",
    )
    fq = m.manifest["evaluation"]["fqe"]
    assert fq["min_train_episodes_per_pair"] == 1 and fq["held_out"] is True
    assert "training noise only" in fq["interval_note"]


def test_legacy_model_has_no_pair_values(small_episodes):
    m = fit(small_episodes, MQFConfig.legacy({**TINY, "max_steps": 50}), task="vertical")
    assert m.pair_values() == [] and "pair_values" not in m.manifest["evaluation"]


def test_new_rule_stops_when_values_settle(small_episodes):
    loose = fit(
        small_episodes,
        MQFConfig.from_overrides(
            {
                **TINY,
                "max_steps": 2000,
                "converge_window": 2,
                "value_tolerance": 10.0,
                "td_tolerance": 10.0,
            }
        ),
        task="vertical",
    )
    t = loose.manifest["training"]
    assert t["stop_reason"] == "converged" and t["steps"] == 100
    strict = fit(
        small_episodes,
        MQFConfig.from_overrides({**TINY, "converge_window": 2, "value_tolerance": 0.0}),
        task="vertical",
    )
    assert strict.manifest["training"]["stop_reason"] == "max_steps"


def test_combined_model_pair_values_per_task():
    eps = synth_dataset(
        5,
        pairs_b=[20.0, 50.0],
        pairs_t=[20.0, 50.0],
        episodes_per_pair=2,
        n=150,
        tasks=("horizontal", "vertical"),
    )
    m = fit(eps, MQFConfig.from_overrides({**TINY, "task_onehot": True}), task=None)
    with pytest.raises(ValueError, match="task"):
        m.pair_values()
    assert len(m.pair_values("horizontal")) == 4 and len(m.pair_values("vertical")) == 4
    with pytest.raises(KeyError):
        m.pair_values("sideways")


@pytest.mark.parametrize("mixer", ["vdn", "qmix"])
def test_start_values_are_q_of_the_start_state_and_pair(mixer):
    """Q_r(s0, p) read row by row from the Q-functional equals the batched start values."""
    import torch

    fqe, _ = _constant_reward_fqe(0.0, 5, mixer=mixer)
    q = fqe.start_values("vertical")
    s0, _ = fqe._starts["vertical"]
    pairs = fqe.recorded_pairs("vertical")
    c, net = fqe.config, fqe.net()
    for i in (0, len(s0) - 1):
        for j in (0, len(pairs) - 1):
            a = torch.from_numpy(fqe.scaling.scale_actions(*pairs[j]))[None, None].expand(
                c.replicates, 1, 2
            )
            x = s0[i][None, None].expand(c.replicates, 1, s0.shape[1])
            want = net(x, a)[:, 0]
            assert np.allclose(q[:, i, j], want.double().numpy(), atol=1e-5)
