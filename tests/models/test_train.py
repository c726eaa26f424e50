"""Training end to end: determinism, artifacts, cancellation, learning with a known answer."""

from __future__ import annotations

import io
import json
import math
import pickle
import zipfile

import numpy as np
import pytest
import torch

from models.artifact import MAGIC, ArtifactError
from models.config import MQFConfig
from models.mqf import converged
from models.q_readout import recommend_from_values, threshold_grid
from models.train import TrainedModel, fit, iter_fit

from .conftest import brute_force_best, synth_dataset

TINY = {
    "hidden_width": 32,
    "batch_size": 64,
    "replicates": 2,
    "max_steps": 150,
    "eval_interval": 50,
    "log_interval": 50,
}


def tiny(**kw) -> MQFConfig:
    return MQFConfig.from_overrides({**TINY, **kw})


def tiny_legacy(**kw) -> MQFConfig:
    """The earlier product: paper reward, argmax of the dynamic Q, the argmax-settles rule."""
    return MQFConfig.legacy({**TINY, **kw})


def _weights_equal(a: TrainedModel, b: TrainedModel) -> bool:
    return a.params.keys() == b.params.keys() and all(
        torch.equal(a.params[k], b.params[k]) for k in a.params
    )


def _states(eps):
    return np.concatenate(
        [np.stack([e.angle_deg, e.biceps_effort, e.triceps_effort], 1) for e in eps]
    )


def _no_nan(obj) -> None:
    json.dumps(obj, allow_nan=False)  # raises on NaN / numpy scalars


def test_same_seed_same_weights(small_episodes):
    m1 = fit(small_episodes, tiny(seed=3), task="vertical")
    m2 = fit(small_episodes, tiny(seed=3), task="vertical")
    m3 = fit(small_episodes, tiny(seed=4), task="vertical")
    assert _weights_equal(m1, m2)
    assert not _weights_equal(m1, m3)
    assert m1.manifest["recommendations"] == m2.manifest["recommendations"]


@pytest.mark.parametrize(
    "over",
    [
        {},
        {"mixer": "qmix"},
        {"basis": "legendre", "max_method": "exact", "loss": "huber"},
        {"basis": "fourier", "order": 2, "max_method": "in_support", "conservative_alpha": 0.1},
        {"replicate_mode": "bootstrap", "grad_clip": 1.0, "decision_interval": 2},
        {"eval_weights": "online", "max_method": "sampled"},
    ],
)
@pytest.mark.slow
def test_save_load_predict_bit_exact(small_episodes, over):
    m = fit(small_episodes, tiny(**over), task="vertical")
    blob = m.to_bytes()
    assert blob[: len(MAGIC)] == MAGIC
    m2 = TrainedModel.from_bytes(blob)
    assert _weights_equal(m, m2)
    s = _states(small_episodes[:3])
    assert np.array_equal(m.policy(s), m2.policy(s))
    th = np.tile([[27.0, 41.0]], (len(s), 1))
    assert np.array_equal(m.q_total(s, th), m2.q_total(s, th))
    assert m2.manifest == m.manifest and m2.recommend() == m.recommend()
    assert m2.to_bytes() == blob
    _no_nan(m.manifest)
    pol = m.policy(s)
    assert pol.dtype == np.float64 and pol.shape == (len(s), 2)
    if m.config.mixer == "vdn":
        # the policy's pair is the best one: no pair of a brute-force grid over the trained
        # range scores higher (Q_total is the agents' sum, so their argmaxes are the joint one)
        grid = np.array([(b, t) for b in np.arange(20, 51, 1.5) for t in np.arange(20, 51, 1.5)])
        for state, pair in zip(s[::7], pol[::7], strict=True):
            brute = m.q_total(np.repeat(state[None], len(grid), 0), grid).max()
            assert m.q_total(state[None], pair[None])[0] >= brute - 1e-4, (state, pair)


def test_loading_never_unpickles(small_episodes, monkeypatch):
    m = fit(small_episodes, tiny(max_steps=50), task="vertical")
    blob = m.to_bytes()

    def boom(*a, **k):
        raise AssertionError("unpickling attempted")

    monkeypatch.setattr(pickle, "loads", boom)
    monkeypatch.setattr(pickle, "load", boom)
    monkeypatch.setattr(pickle, "Unpickler", boom)
    TrainedModel.from_bytes(blob)  # loads fine without pickle

    class Evil:
        def __reduce__(self):
            return (print, ("pwned",))

    evil = pickle.dumps(Evil())  # a real pickle payload that would run code if unpickled
    with pytest.raises(ArtifactError, match="magic"):
        TrainedModel.from_bytes(evil)
    buf = io.BytesIO()
    with zipfile.ZipFile(buf, "w") as z:  # torch.save-like zip
        z.writestr("archive/data.pkl", b"\x80\x02}q\x00.")
    with pytest.raises(ArtifactError, match="magic"):
        TrainedModel.from_bytes(buf.getvalue())
    # tampering with the manifest or the weights is refused
    n = int.from_bytes(blob[16:24], "little")
    manifest = json.loads(blob[24 : 24 + n])
    manifest["tensors_sha256"] = "0" * 64
    body = json.dumps(manifest).encode()
    tampered = blob[:16] + len(body).to_bytes(8, "little") + body + blob[24 + n :]
    with pytest.raises(ArtifactError, match="tensors_sha256"):
        TrainedModel.from_bytes(tampered)
    flipped = bytearray(blob)
    flipped[-5] ^= 0xFF
    with pytest.raises(ArtifactError):
        TrainedModel.from_bytes(bytes(flipped))
    with pytest.raises(ArtifactError, match="truncated|short"):
        TrainedModel.from_bytes(blob[:30])


def test_cancel_and_early_stop(small_episodes):
    calls = {"n": 0}

    def stop():
        calls["n"] += 1
        return calls["n"] > 60

    m = fit(small_episodes, tiny(max_steps=1000), task="vertical", should_stop=stop)
    assert m.manifest["training"]["steps"] == 60
    assert m.manifest["training"]["stop_reason"] == "cancelled"

    run = iter_fit(small_episodes, tiny(max_steps=1000), task="vertical")
    seen = []
    for step, metrics in run:
        seen.append(step)
        assert {"losses/td", "q/mean", "q/target_mean", "greedy/biceps_mean", "converged"} <= set(
            metrics
        )
        _no_nan(metrics)
        if step >= 100:
            break
    model = run.finish()
    assert seen == [50, 100]
    assert model.manifest["training"]["steps"] == 100
    assert model.manifest["training"]["stop_reason"] == "stopped_by_caller"


@pytest.mark.parametrize("which", ["target", "online"])
def test_model_uses_the_watched_weights(small_episodes, which):
    """The stored weights, and the recommendation from them, are the ones convergence watched."""
    run = iter_fit(small_episodes, tiny(eval_weights=which), task="vertical")
    for _ in run:
        pass
    model = run.finish()
    watched = run.learner.target if which == "target" else run.learner.params
    other = run.learner.params if which == "target" else run.learner.target
    assert all(torch.equal(model.params[k], watched[k].detach()) for k in watched)
    assert not all(torch.equal(model.params[k], other[k].detach()) for k in other)
    rec = model.manifest["recommendations"]["vertical"]
    last = model.manifest["training"]["recommendation_history"][-1]["vertical"]
    assert [
        rec["biceps_threshold"],
        rec["triceps_threshold"],
    ] == last  # last evaluation == reported pair


@pytest.mark.slow
def test_legacy_defaults_converge_by_the_rule():
    """The legacy rule (every 500 updates, 5 in a row within 1 unit) stops the legacy defaults.

    Fixed data (49 pairs x 2 episodes x 300 samples, one task), 5 replicates,
    every other setting the shipped default.  A step count, never a time.
    """
    eps = synth_dataset(0, episodes_per_pair=2, n=300)
    cfg = MQFConfig.legacy({"max_steps": 6000})
    assert (cfg.eval_interval, cfg.converge_window, cfg.converge_tolerance, cfg.replicates) == (
        500,
        5,
        1.0,
        5,
    )
    m = fit(eps, cfg, task="vertical")
    t = m.manifest["training"]
    assert t["converged"] is True and t["stop_reason"] == "converged"
    assert t["steps"] <= 4000, t["recommendation_history"]
    rec = m.manifest["recommendations"]["vertical"]
    assert rec["confidence"] >= 0.8


def test_convergence_rule():
    h = [{"v": (30.0, 20.0)}, {"v": (31.0, 20.0)}, {"v": (30.0, 21.0)}, {"v": (30.0, 20.0)}]
    assert not converged(h, 5, 1.0)
    assert converged(h + [{"v": (30.0, 20.0)}], 5, 1.0)
    assert not converged(h + [{"v": (32.0, 20.0)}], 5, 1.0)
    assert converged([{"v": (30.0, 20.0)}, {"v": (40.0, 20.0)}] + [{"v": (40.0, 20.0)}] * 5, 5, 1.0)


def test_stops_when_converged(small_episodes):
    # gamma = 0 on this data settles quickly; with window 2 it must stop before max_steps
    m = fit(
        small_episodes,
        tiny_legacy(gamma=0.0, max_steps=5000, converge_window=2, converge_tolerance=3.0),
        task="vertical",
    )
    t = m.manifest["training"]
    assert t["converged"] is True and t["stop_reason"] == "converged" and t["steps"] < 5000
    assert t["steps"] % 50 == 0


def test_recommendation_structure(small_episodes):
    m = fit(small_episodes, tiny_legacy(val_fraction=0.5), task="vertical")
    out = m.recommend()
    _no_nan(out)
    rec = out["recommendations"]["vertical"]
    assert len(rec["replicate_pairs"]) == 2  # one per replicate
    sup = rec["support"]
    assert sup["nearest_recorded"][0] in (20.0, 35.0, 50.0)
    assert sup["never_recorded"] == (sup["distance"] > 0) and sup["episodes_at_nearest"] == 2
    pts = [(rec["biceps_threshold"], rec["triceps_threshold"])] + [
        (a["biceps_threshold"], a["triceps_threshold"]) for a in rec["alternatives"]
    ]
    assert len(pts) == 4
    for i in range(4):
        for j in range(i + 1, 4):
            assert math.dist(pts[i], pts[j]) >= 5
    vals = [a["value"] for a in rec["alternatives"]]
    assert vals == sorted(vals, reverse=True) and all(v <= rec["value"] + 1e-9 for v in vals)
    assert out["reward"] == {
        "name": "paper",
        "params": {"c": 10.0},
        "formula": out["reward"]["formula"],
    }
    ev = out["evaluation"]
    assert (
        ev["held_out"] is True and ev["n_episodes"] == 9
    )  # one of the two episodes of each of 9 pairs
    assert ev["td_error"] > 0 and len(ev["per_pair"]) == 9
    assert all(0 <= p["observed_mean_reward"] <= 1 for p in ev["per_pair"])
    assert "never recorded" in ev["method"] and "held-out" in ev["method"]
    assert len(m.manifest["dataset"]["val_episode_ids"]) == 9
    man = m.manifest
    assert man["dataset"]["n_episodes"] == len(small_episodes)
    assert set(man["versions"]) >= {"torch", "numpy", "safetensors", "python"}


def test_static_recommendation_is_the_brute_force_answer():
    """Best pair, value, confidence, support and alternatives against a direct search."""
    rng = np.random.default_rng(3)
    cfg = tiny(replicates=5)
    grid_b, grid_t = threshold_grid(20, 50, 1), threshold_grid(20, 40, 1)
    values = rng.normal(size=(5, len(grid_b), len(grid_t)))
    eps = synth_dataset(1, pairs_b=[20.0, 50.0], pairs_t=[20.0, 40.0], episodes_per_pair=1, n=50)
    rec = recommend_from_values(values, grid_b, grid_t, cfg, eps)

    cell = {
        (float(b), float(t)): (i, j) for i, b in enumerate(grid_b) for j, t in enumerate(grid_t)
    }
    mean = {p: float(values[:, i, j].mean()) for p, (i, j) in cell.items()}
    best = max(mean, key=mean.__getitem__)
    assert (rec["biceps_threshold"], rec["triceps_threshold"]) == best
    assert rec["value"] == pytest.approx(mean[best])
    own = [max(cell, key=lambda p, r=r: values[r][cell[p]]) for r in range(5)]
    assert rec["replicate_pairs"] == [list(p) for p in own]
    near = [math.dist(p, best) <= cfg.confidence_radius for p in own]
    assert rec["confidence"] == pytest.approx(sum(near) / 5)
    chosen = [best]
    for p in sorted(mean, key=mean.__getitem__, reverse=True):
        if len(chosen) > cfg.alternatives:
            break
        if all(math.dist(p, c) >= cfg.alternative_min_distance for c in chosen):
            chosen.append(p)
    assert [(a["biceps_threshold"], a["triceps_threshold"]) for a in rec["alternatives"]] == (
        chosen[1:]
    )
    corner = min(
        [(20.0, 20.0), (20.0, 40.0), (50.0, 20.0), (50.0, 40.0)], key=lambda c: math.dist(c, best)
    )
    assert rec["support"]["nearest_recorded"] == list(corner)
    assert rec["support"]["distance"] == pytest.approx(math.dist(corner, best))
    assert rec["support"]["never_recorded"] == (best != corner)


def test_combined_model_with_onehot():
    eps = synth_dataset(
        5,
        pairs_b=[20.0, 50.0],
        pairs_t=[20.0, 50.0],
        episodes_per_pair=2,
        n=150,
        tasks=("horizontal", "vertical"),
    )
    m = fit(eps, tiny(task_onehot=True, val_fraction=0.0), task=None)
    assert m.manifest["kind"] == "combined" and set(m.manifest["recommendations"]) == {
        "horizontal",
        "vertical",
    }
    assert m.manifest["evaluation"]["held_out"] is False
    s = _states(eps[:1])
    with pytest.raises(ValueError, match="task"):
        m.policy(s)
    assert m.policy(s, task="vertical").shape == (len(s), 2)
    m2 = TrainedModel.from_bytes(m.to_bytes())
    assert np.array_equal(m.policy(s, task="horizontal"), m2.policy(s, task="horizontal"))


@pytest.mark.slow
def test_gamma0_learns_the_reward():
    """Known answer: with gamma = 0, Q_total estimates the paper reward.

    The static recommendation must reach >= 98% of the best mean reward over
    every step-1 pair in the trained range (brute force over all recorded
    states; the reward is a known function of state and thresholds), and the
    dominant agent's greedy threshold tracks clip(dE, range) where supported.
    """
    eps = synth_dataset(0, episodes_per_pair=2, n=300)
    best, best_pair, table, gb, gt = brute_force_best(eps, 20, 50, 20, 50)
    cfg = MQFConfig.legacy(
        {
            "gamma": 0.0,
            "hidden_width": 64,
            "batch_size": 256,
            "replicates": 2,
            "max_steps": 3000,
            "eval_interval": 250,
            "log_interval": 500,
            "seed": 0,
        }
    )
    m = fit(eps, cfg, task="vertical")
    rec = m.recommend()["recommendations"]["vertical"]
    b, t = rec["biceps_threshold"], rec["triceps_threshold"]
    achieved = table[int(b - 20), int(t - 20)]
    assert achieved >= 0.98 * best, (b, t, achieved, best, best_pair)
    # predicted value ~ mean reward (gamma = 0)
    assert rec["value"] == pytest.approx(achieved, abs=0.05)

    s = _states(eps)
    pol = m.policy(s)
    d_e = s[:, 1] - s[:, 2]
    for col, mask, d in (
        (0, (d_e >= 20) & (d_e <= 50), d_e),
        (1, (-d_e >= 20) & (-d_e <= 50), -d_e),
    ):
        assert mask.sum() > 1000
        target = np.clip(d[mask], 20, 50)
        assert np.corrcoef(pol[mask, col], target)[0, 1] > 0.85
        assert np.abs(pol[mask, col] - target).mean() < 5.0


# --- training health (ADR 0017) ---------------------------------------------------------------


def test_a_diverging_run_stops_with_the_reason_in_words(small_episodes):
    from models.train import DIVERGED_FACTOR, TrainingUnhealthy

    # no target smoothing, the largest learning rate, a 1,000-step horizon, unbounded units
    cfg = tiny(
        max_steps=1000,
        min_steps=1000,
        log_interval=10,
        lr=1.0,
        tau=1.0,
        gamma=0.999,
        activation="relu",
    )
    run = iter_fit(small_episodes, cfg, task="vertical")
    seen = []
    with pytest.raises(TrainingUnhealthy) as e:
        for _step, metrics in run:
            seen.append(metrics["losses/td"])
    msg = str(e.value)
    assert msg.startswith("training diverged: the loss rose from ")
    assert e.value.step < 1000 and e.value.metrics["losses/td"] > DIVERGED_FACTOR * min(seen)


def test_a_healthy_run_is_not_stopped_by_the_health_check(small_episodes):
    from models.train import DIVERGED_FACTOR

    # the shipped learning rate and target smoothing: the loss moves (values propagate) but
    # stays far below the divergence factor, and the model is built
    cfg = tiny(max_steps=1000, min_steps=1000, log_interval=10)
    run = iter_fit(small_episodes, cfg, task="vertical")
    losses = [m["losses/td"] for _, m in run]
    early = float(np.median(losses[1:6]))
    assert len(losses) >= 100 and max(losses[6:]) < DIVERGED_FACTOR / 10 * early
    assert run.finish().manifest["training"]["steps"] == 1000


def test_a_non_finite_loss_or_evaluation_is_unhealthy():
    from models.train import HealthCheck, TrainingUnhealthy, check_evaluation

    health = HealthCheck()
    for step in range(1, 7):
        health.check(step * 10, {"losses/td": 1.0, "fqe/td": 0.5, "q/mean": 2.0})
    health.check(70, {"losses/td": 999.0, "fqe/td": 499.0})  # under 1000x: healthy
    with pytest.raises(TrainingUnhealthy, match=r"fqe/td at step 80, more than 1000x"):
        health.check(80, {"losses/td": 1.0, "fqe/td": 501.0})
    with pytest.raises(TrainingUnhealthy, match="q/mean became nan at step 90"):
        HealthCheck().check(90, {"losses/td": 1.0, "q/mean": float("nan")})
    check_evaluation({"td_error": 0.1, "average_value": None, "pair_values": {}}, 5)
    with pytest.raises(TrainingUnhealthy, match="td_error, pair_values is not finite"):
        check_evaluation(
            {"td_error": float("inf"), "pair_values": {"v": [{"mean": float("nan")}]}}, 5
        )


def test_a_run_whose_values_order_the_pairs_against_the_recordings_fails_with_the_reason(
    small_episodes,
):
    from models.train import DATA_MIN_RANK, TrainingUnhealthy

    # an evaluator that has not learned (lr 1e-6, 50 steps): its values of the 9 recorded
    # pairs are its initial weights' (seeds 1 and 3 order them against the data)
    for seed in (1, 3):
        run = iter_fit(
            small_episodes, tiny(max_steps=50, min_steps=50, lr=1e-6, seed=seed), task="vertical"
        )
        for _ in run:
            pass
        with pytest.raises(TrainingUnhealthy) as e:
            run.finish()
        msg = str(e.value)
        assert msg.startswith("training failed its check against the recordings: the values")
        assert "9 recorded pairs of 'vertical'" in msg and f"below {DATA_MIN_RANK:g}" in msg
    # trained as shipped (lr 1e-3), the same data and seeds pass, and the figure is stored
    for seed in (1, 3):
        m = fit(small_episodes, tiny(seed=seed), task="vertical")
        assert m.manifest["evaluation"]["data_rank_correlation"]["vertical"] > DATA_MIN_RANK


def test_the_check_against_the_recordings_needs_two_episodes_a_pair():
    from models.train import TrainingUnhealthy, check_against_data

    vals = [
        {"biceps_threshold": float(b), "triceps_threshold": 20.0, "mean": -b, "episodes": n}
        for b in range(20, 50, 5)
        for n in (1,)
    ]
    observed = {"t": {(v["biceps_threshold"], 20.0): v["biceps_threshold"] for v in vals}}
    assert check_against_data({"t": vals}, observed, 10) == {"t": None}
    twice = [{**v, "episodes": 2} for v in vals]
    with pytest.raises(TrainingUnhealthy, match=r"rank correlation -1.00"):
        check_against_data({"t": twice}, observed, 10)
    assert check_against_data({"t": [{**v, "mean": -v["mean"]} for v in twice]}, observed, 10) == {
        "t": 1.0
    }
