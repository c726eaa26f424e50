"""Rewards as functions of (s, a, s'): the paper's (unchanged) and the clinical one."""

from __future__ import annotations

import numpy as np
import pytest

from models.config import ConfigError, MQFConfig
from models.data import build_transitions, episode_samples, make_scaling, reward_spec
from models.objective import Objective, clinical_reward_weights
from models.outcomes import episode_outcomes, resting_bands
from models.rewards import (
    CLINICAL_METRICS,
    REWARDS,
    RewardSpec,
    clinical_params,
    clinical_terms,
    paper_agent_rewards,
)

from .conftest import synth_dataset, synth_episode


def _transitions(ep, k=1):
    src = np.arange(len(ep) - k)
    return episode_samples(ep, src), episode_samples(ep, src + k)


def test_registry_and_default():
    assert set(REWARDS) == {"paper", "clinical"}
    assert MQFConfig().reward == "clinical"
    with pytest.raises(ConfigError, match="reward"):
        MQFConfig.from_overrides({"reward": "strain"})


def test_paper_reward_ignores_the_next_sample():
    ep = synth_episode(np.random.default_rng(0), 30.0, 40.0, n=200)
    s, s2 = _transitions(ep)
    spec = RewardSpec.make("paper", c=7.0)
    got = spec.agent_rewards(s, 30.0, 40.0, s2)
    want = paper_agent_rewards(s.biceps_effort, s.triceps_effort, 30.0, 40.0, c=7.0)
    assert all(np.array_equal(g, w) for g, w in zip(got, want, strict=True))
    other = episode_samples(ep, np.arange(1, len(ep)))  # a different s' changes nothing
    again = spec.agent_rewards(s, 30.0, 40.0, episode_samples(ep, np.arange(len(ep) - 1)))
    assert np.array_equal(spec.team_reward(s, 30.0, 40.0, other), again[0] + again[1])


def test_clinical_terms_average_to_the_episode_metrics():
    """Over an episode the per-transition terms average to the outcome metrics of models.outcomes."""
    ep = synth_episode(np.random.default_rng(3), 25.0, 45.0, n=600)
    out = episode_outcomes(ep.time_s, ep.angle_deg, ep.biceps_effort, ep.triceps_effort).metrics
    s, s2 = _transitions(ep)
    x = clinical_terms(s, s2, onset_speed_deg_s=clinical_params()["onset_speed_deg_s"])
    assert out["path_per_min"] > 0 and out["unintended_motion"] > 0  # the test has teeth
    assert x["path_per_min"].mean() == pytest.approx(out["path_per_min"], rel=1e-9)
    assert x["unintended_motion"].mean() == pytest.approx(out["unintended_motion"], rel=1e-9)
    assert out["low_drive_motion"] > 0
    assert x["low_drive_motion"].mean() == pytest.approx(out["low_drive_motion"], rel=1e-9)
    # effort over the source samples (all but the last one)
    assert (x["effort_b"] + x["effort_t"]).mean() == pytest.approx(out["effort_mean"], rel=0.01)
    # per step, without the metric's 0.5 s margin around movements: at least the metric's share
    assert x["effort_without_motion"].mean() >= out["effort_without_motion"] - 1e-9


def test_clinical_reward_is_the_objective_linearised_at_the_reference():
    """Near the reference patient a transition's reward moves as the episode's score does.

    The objective standardises amounts on log(1 + m); the reward is linear in each term,
    with centre and scale linearised there. So the objective's finite-difference slope in
    each term at the reference centre equals the reward's slope (up to the step's curvature).
    """
    params = RewardSpec.make("clinical").params
    obj = Objective.make(weights=clinical_reward_weights())  # the weights it decomposes
    total = sum(obj.weights.values())
    # the objective's metrics the reward's four terms stand for
    stands_for = {m: [m] for m in CLINICAL_METRICS}
    stands_for["path_per_min"] = [
        k for k in obj.weights if params["per_transition_terms"].get(k, k) == "path_per_min"
    ]
    centre = {m: params["centres"][m] for m in CLINICAL_METRICS}

    def metrics(values):
        out = {}
        for term, names in stands_for.items():
            for name in names:
                out[name] = values[term]
        return out

    sign = {
        "effort_mean": -1,
        "path_per_min": 1,
        "unintended_motion": -1,
        "effort_without_motion": -1,
        "low_drive_motion": -1,
    }
    assert any(params["weights"][t] for t in params["linearised_from_log"])  # both kinds seen
    assert any(
        params["weights"][t] for t in CLINICAL_METRICS if t not in params["linearised_from_log"]
    )
    for term in CLINICAL_METRICS:
        w = params["weights"][term]
        if w == 0:
            continue
        step = 1e-4 * params["scales"][term]
        up = dict(centre)
        up[term] += step
        slope = (obj.score(metrics(up)) - obj.score(metrics(centre))) / step
        reward_slope = sign[term] * w / params["scales"][term] / total
        assert slope == pytest.approx(reward_slope, rel=2e-3), term
    assert sum(params["weights"].values()) == pytest.approx(total)


def test_clinical_reward_directions():
    """More effort lowers the reward, more travel raises it, travel at rest lowers it."""
    spec = RewardSpec.make("clinical")
    t = np.array([0.0]), np.array([0.05])

    def one(e_b, e_t, d_angle, rest):
        s = episode_samples_like(60.0, e_b, e_t, t[0], rest)
        s2 = episode_samples_like(60.0 + d_angle, e_b, e_t, t[1], rest)
        return float(spec.team_reward(s, 30.0, 30.0, s2)[0])

    assert one(40, 10, 2.0, False) < one(20, 10, 2.0, False)
    assert one(40, 10, 4.0, False) > one(40, 10, 2.0, False)
    assert one(10, 10, 2.0, True) < one(10, 10, 2.0, False)


def episode_samples_like(angle, e_b, e_t, time, rest):
    from models.rewards import Samples

    flag = np.array([rest])
    return Samples(
        np.array([angle]),
        np.array([float(e_b)]),
        np.array([float(e_t)]),
        time,
        flag,
        flag,
        np.array([False]),
        np.array([False]),
        flag,
        flag,
    )


def test_agent_rewards_sum_and_split():
    ep = synth_episode(np.random.default_rng(5), 30.0, 30.0, n=300)
    s, s2 = _transitions(ep)
    r_b, r_t = RewardSpec.make("clinical").agent_rewards(s, 30.0, 30.0, s2)
    team = RewardSpec.make("clinical").team_reward(s, 30.0, 30.0, s2)
    assert np.allclose(r_b + r_t, team)
    assert not np.allclose(r_b, r_t)


def test_resting_bands_match_the_metrics():
    ep = synth_episode(np.random.default_rng(6), 30.0, 30.0, n=400)
    rb, hb = resting_bands(ep.biceps_effort)
    assert rb.dtype == bool and rb.shape == ep.biceps_effort.shape
    assert 0 < rb.mean() < 1 and 0 < hb.mean() < 1 and not np.any(rb & hb)
    # stored end to end, each episode keeps its own band
    other = synth_episode(np.random.default_rng(7), 45.0, 20.0, n=300)
    both = np.concatenate([ep.biceps_effort, other.biceps_effort + 20.0])
    rb2, _ = resting_bands(both, np.array([0, len(ep)]))
    assert np.array_equal(rb2[: len(ep)], rb)
    assert np.array_equal(rb2[len(ep) :], resting_bands(other.biceps_effort + 20.0)[0])


def test_transitions_use_the_configured_reward():
    eps = synth_dataset(1, pairs_b=[20.0, 50.0], pairs_t=[20.0, 50.0], episodes_per_pair=1, n=120)
    for name in ("paper", "clinical"):
        cfg = MQFConfig.from_overrides({"reward": name})
        ts = build_transitions(eps, make_scaling(eps, cfg), cfg)
        ep = eps[0]
        s, s2 = _transitions(ep)
        want = np.stack(reward_spec(cfg).agent_rewards(s, *ep.pair, s2), 1).astype(np.float32)
        assert np.array_equal(ts.rewards[ts.episode_index == 0], want)


def test_clinical_reward_needs_time_and_bands():
    ep = synth_episode(np.random.default_rng(8), 30.0, 30.0, n=50)
    s, s2 = _transitions(ep)
    from dataclasses import replace

    with pytest.raises(ValueError, match="time_s"):
        RewardSpec.make("clinical").agent_rewards(replace(s, time_s=None), 30.0, 30.0, s2)
    with pytest.raises(ValueError, match="resting bands"):
        RewardSpec.make("clinical").agent_rewards(replace(s, biceps_rest=None), 30.0, 30.0, s2)
    with pytest.raises(ValueError, match="low-drive"):
        RewardSpec.make("clinical").agent_rewards(replace(s, triceps_low=None), 30.0, 30.0, s2)
    with pytest.raises(ValueError, match="increasing"):
        RewardSpec.make("clinical").agent_rewards(s, 30.0, 30.0, s)
