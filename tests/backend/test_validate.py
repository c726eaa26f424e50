"""The validation harness end to end on a small simulated population (marked slow).

The bounds come from measured runs (docs/benchmarks.md, "Validation harness"):
the harness is deterministic for a seed, so a regression in ingestion, outcome
metrics, the objective or the surrogate moves these numbers.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from backend import validate
from models.ground_truth import REPORT_SEED

pytestmark = pytest.mark.slow


def test_grid_design_beats_the_fixed_rules_on_a_small_population():
    result = validate.run(profiles=2, episodes=2, duration_s=20.0, seed=REPORT_SEED)
    methods = result["summary"]["methods"]
    ours = methods["clinical objective (surrogate)"]
    assert ours["n"] == 4
    # measured 0.00 mean (both pairs found) on this population; 0.25 leaves room
    # for numerical drift across library versions, not for a broken pipeline
    assert ours["mean"] <= 0.25
    assert ours["mean"] < methods["fixed 20/20"]["mean"]
    assert ours["mean"] < methods["fixed midpoint 35/35"]["mean"]
    cal = result["summary"]["calibration"]
    assert 0.0 <= cal["mean_confidence"] <= 1.0 and cal["cases"] == 4
    # every case in one band of stated confidence, the bands' hits adding up to the share
    bands = cal["bands"]
    assert sum(b["cases"] for b in bands) == 4
    hits = sum(b["share_within_delta"]["mean"] * b["cases"] for b in bands if b["cases"])
    assert hits == pytest.approx(cal["share_within_delta"]["mean"] * 4)
    for b in bands:
        if b["cases"]:
            assert b["low"] <= b["mean_confidence"] <= b["high"]
    text = validate.render(result)
    assert "clinical objective (surrogate)" in text and "calibration" in text


def test_adaptive_design_records_what_the_proposals_say():
    result = validate.run(
        profiles=1,
        design="adaptive",
        budget=8,
        per_round=4,
        duration_s=20.0,
        seed=REPORT_SEED,
        tasks=("vertical",),
    )
    (case,) = result["cases"]
    assert [p["episodes"] for p in case["curve"]] == [4, 8]
    assert case["regrets"]["adaptive (proposals)"] == case["curve"][-1]["regret"]
    # after every round, what the card said: stop or not, and the expected cost of stopping
    for p in case["curve"]:
        assert isinstance(p["stop"], bool) and p["expected_regret"] >= 0
    said_stop = [p["episodes"] for p in case["curve"] if p["stop"]]
    assert case["stopped_at"] == (said_stop[0] if said_stop else None)
    curve = result["summary"]["adaptive_curve"]
    assert curve[-1]["episodes"] == 8
    assert curve[-1]["says_stop"] == int(case["curve"][-1]["stop"])


def test_preferences_are_the_simulated_patients_choices_recorded_between_rounds():
    """``preferences=2`` over two rounds: one choice after each, asked by the proposals'
    compare, answered from the truth, stored through the preference use case."""
    result = validate.run(
        profiles=1,
        design="adaptive",
        budget=8,
        per_round=4,
        duration_s=20.0,
        seed=REPORT_SEED,
        tasks=("vertical",),
        preferences=2,
    )
    (case,) = result["cases"]
    assert result["preferences"] == 2
    felt = [p["preferences"] for p in case["curve"]]
    assert felt[-1] <= 2 and felt == sorted(felt)  # none when nothing was unsure to compare


def test_the_simulated_patient_prefers_the_truly_better_pair_most_of_the_time():
    import numpy as np

    from models.ground_truth import TrueValues
    from models.simulator import paper_grid, sample_population

    (profile,) = sample_population(1, REPORT_SEED)
    truth = TrueValues(profile, "vertical", duration_s=20.0, episodes=4)
    grid = paper_grid()
    values = truth.of(grid)
    ranked = sorted(values, key=values.get)
    worst, best = ranked[0], ranked[-1]
    median = ranked[len(ranked) // 2]
    rng = np.random.default_rng(0)
    far = [validate.felt(truth, grid, worst, best, rng)[0] for _ in range(200)]
    assert far.count(best) == 200  # a difference of the whole range is never mistaken
    near = [
        validate.felt(truth, grid, median, ranked[len(ranked) // 2 + 1], rng)[0] for _ in range(400)
    ]
    assert 40 < near.count(median) < 360  # a small one sometimes is, both ways


def test_another_noise_seed_records_the_same_patients_again():
    """Same population and ground truth (the fixed rules score the same), fresh recordings."""
    kw = dict(
        profiles=1,
        design="adaptive",
        budget=4,
        duration_s=20.0,
        seed=REPORT_SEED,
        tasks=("vertical",),
    )
    a, b = validate.run(**kw), validate.run(**kw, noise_seed=1)
    assert (a["noise_seed"], b["noise_seed"]) == (0, 1)
    (ca,), (cb,) = a["cases"], b["cases"]
    assert ca["profile"] == cb["profile"]
    for rule in validate.RULES:
        assert ca["regrets"][rule] == cb["regrets"][rule]
    # the same four start pairs, other episodes: the card's prediction moves
    assert ca["curve"][0]["expected_regret"] != cb["curve"][0]["expected_regret"]
    again = validate.run(**kw)["cases"][0]["curve"][0]["expected_regret"]
    assert again == ca["curve"][0]["expected_regret"]  # deterministic for a noise seed
    assert "noise seed 1" in validate.render(b)


def test_the_summary_pairs_the_adaptive_design_with_the_lattice_per_case():
    def case(at_20: float, lattice: float) -> validate.CaseResult:
        c = validate.CaseResult("p", "vertical")
        c.curve = [
            {"episodes": n, "regret": r, "stop": False, "expected_regret": 0.1}
            for n, r in ((8, 0.9), (20, at_20))
        ]
        c.regrets = {"adaptive (proposals)": at_20, validate.PAIRED[1]: lattice}
        return c

    out = validate.summarise([case(0.1, 0.3), case(0.2, 0.2), case(0.5, 0.1)])
    p = out["paired"]
    assert (p["cases"], p["lower"], p["higher"]) == (3, 1, 1)
    assert p["difference"]["mean"] == pytest.approx((-0.2 + 0.0 + 0.4) / 3)
    assert p["difference"]["ci_low"] < p["difference"]["mean"] < p["difference"]["ci_high"]
    # a budget that never reaches 20 episodes has nothing to pair
    point = {"episodes": 8, "regret": 0.4, "stop": False, "expected_regret": 0.1}
    short = validate.CaseResult("p", "vertical", curve=[point])
    assert "paired" not in validate.summarise([short])


def test_bad_arguments_are_refused_before_any_work():
    with pytest.raises(ValueError, match="design"):
        validate.run(design="random")
    with pytest.raises(ValueError, match="at least 1"):
        validate.run(profiles=0)
    with pytest.raises(ValueError, match="noise_seed"):
        validate.run(noise_seed=100)
    with pytest.raises(ValueError, match="adaptive design only"):
        validate.run(preferences=3)
    with pytest.raises(ValueError, match="998 rounds"):
        validate.run(design="adaptive", budget=1000, per_round=1)
    with pytest.raises(ValueError, match="profiles: at most"):
        validate.run(profiles=10_000)
    with pytest.raises(ValueError, match="grid design only"):
        validate.run(design="adaptive", mqf=True)
    with pytest.raises(ValueError, match="needs --mqf"):
        validate.run(mqf_overrides={"max_steps": 200})
    with pytest.raises(ValueError, match="max_stepz"):
        validate.run(mqf=True, mqf_overrides={"max_stepz": 200})
    with pytest.raises(ValueError, match="one or the other"):
        validate.run(mqf=True, oracle=True)


def test_the_oracle_ranks_each_stored_episode_by_its_own_true_score(tmp_path):
    """Two uploads of one task: every trainable episode's score is the true score of the
    episode at its place in its own file; without the oracle, the objective's."""
    from backend import patients
    from models.simulator import sample_population, simulate_episodes, true_score

    prof = sample_population(1, REPORT_SEED)[0]
    files = [
        simulate_episodes(
            "vertical", pairs, profile=prof, episodes_per_pair=2, seed=s, duration_s=10.0
        )  # fmt: skip
        for pairs, s in (([(20.0, 20.0), (50.0, 50.0)], 1), ([(35.0, 35.0)], 2))
    ]
    for oracle in (True, False):
        pipe = validate.Pipeline(tmp_path / str(oracle), oracle=oracle)
        try:
            pid = pipe.new_patient(f"SIM-ORACLE-{oracle}")
            for k, eps in enumerate(files):
                pipe.upload(pid, "vertical", eps, f"file-{k}.csv")
            with pipe.db.session() as s:
                ev = pipe.evidence(s, patients.get_patient(pid, db=s), "vertical")
        finally:
            pipe.close()
        assert ev.n_episodes == 6
        truths = sorted((e.pair, round(true_score(e), 9)) for eps in files for e in eps)
        got = sorted((p, round(float(v), 9)) for p, v in zip(map(tuple, ev.pairs.tolist()),
                                                             ev.scores, strict=True))  # fmt: skip
        if oracle:
            assert got == truths
            # in upload order: the first file's four episodes, then the second's two
            assert [round(float(v), 9) for v in ev.scores[:4]] == [
                round(true_score(e), 9) for e in files[0]
            ]
        else:
            assert got != truths
            assert np.allclose(ev.scores, ev.objective.scores([o.metrics for o in ev.outcomes]))


#: Tiny training for the --mqf path: what is checked is the wiring, not the figures.
TINY = {"max_steps": 200, "fqe_replicates": 2}


def test_mqf_path_scores_the_models_the_training_jobs_make(tmp_path):
    from backend import patients
    from backend.training import dataset
    from models.config import MQFConfig
    from models.ground_truth import TrueValues, value_regret
    from models.simulator import paper_grid, sample_population
    from models.train import fit

    duration = 10.0
    result = validate.run(
        profiles=1,
        episodes=1,
        duration_s=duration,
        seed=REPORT_SEED,
        tasks=("vertical",),
        mqf=True,
        mqf_overrides=TINY,
    )
    settings = {**validate.MQF_SETTINGS, **TINY}
    assert result["mqf_settings"] == settings
    methods = result["summary"]["methods"]
    assert set(methods) == {
        validate.SURROGATE,
        validate.MQF_FQE,
        validate.PAPER,
        validate.CLOSED_LOOP,
        validate.GUARDED,  # one episode a pair: the guard holds the pair, no schedule to score
        *validate.RULES,
    }
    assert all(v["n"] == 1 and math.isfinite(v["mean"]) for v in methods.values())
    (case,) = result["cases"]
    assert case["mqf"]["clinical"]["steps"] == 200
    assert case["mqf"]["clinical"]["reward"] == "clinical"
    assert case["mqf"]["paper"]["reward"] == "paper"
    assert case["mqf"]["paper"]["estimator"] == "legacy"
    guard = case["mqf"]["guard"]
    assert guard["offered"] is False and "too few episodes were recorded" in guard["reason"]
    assert case["regrets"][validate.GUARDED] == case["regrets"][validate.SURROGATE]
    assert 0 < guard["covered"] <= guard["valued"] and guard["headroom"] >= 0
    text = validate.render(result)
    assert "guard: offered in 0 of 1 cases" in text
    assert validate.CLOSED_LOOP in text and "max_steps=200" in text and "reward=paper" in text

    # The same data trained directly (models.train.fit, no job): the same pairs, so the
    # harness scores the models' own estimates (not the surrogate the job stores beside them).
    profile = sample_population(1, REPORT_SEED)[0]
    pipe = validate.Pipeline(tmp_path)
    try:
        # the harness's first profile's data seed
        pid = _one_episode_a_pair(
            pipe, "DIRECT", profile, REPORT_SEED + validate.DATA_SEED_OFFSET + 0, duration
        )
        with pipe.db.session() as s:
            eps = dataset.training_set(patients.get_patient(pid, db=s), "vertical", db=s)
    finally:
        pipe.close()
    legacy = fit(
        eps, MQFConfig.from_overrides({**settings, **validate.PAPER_LEGACY}), task="vertical"
    )
    rec = legacy.manifest["recommendations"]["vertical"]
    assert case["pairs"][validate.PAPER] == [rec["biceps_threshold"], rec["triceps_threshold"]]
    clinical = fit(eps, MQFConfig.from_overrides(settings), task="vertical")
    top = max(clinical.pair_values("vertical"), key=lambda v: v["mean"])
    assert case["pairs"][validate.MQF_FQE] == [top["biceps_threshold"], top["triceps_threshold"]]
    assert case["mqf"]["clinical"]["fqe_value"]["mean"] == top["mean"]

    # The closed-loop regret: the clinical model's policy, held by the default limits, on
    # the truth's episodes, on the static pairs' scale; a constant policy at the best
    # grid pair scores 0 on that scale, so the scale is the pairs' own.
    truth = TrueValues(profile, "vertical", duration_s=duration)
    value = truth.closed_loop(clinical.policy, trained_range=clinical.manifest["trained_range"])
    assert case["mqf"]["closed_loop"]["value"] == value
    assert case["regrets"][validate.CLOSED_LOOP] == value_regret(truth, paper_grid(), value["mean"])
    values = truth.of(paper_grid())
    best = max(values, key=lambda p: values[p])
    held_best = truth.closed_loop(lambda st: [best] * len(st))
    assert value_regret(truth, paper_grid(), held_best["mean"]) == 0.0


def _one_episode_a_pair(pipe, code: str, profile, seed: int, duration: float) -> int:
    """A new patient of ``pipe`` with one vertical episode at each pair of the paper's grid,
    recorded through the harness's import path; its id."""
    from models.simulator import paper_grid

    pid = pipe.new_patient(code)
    validate.record(
        pipe,
        pid,
        profile,
        "vertical",
        paper_grid(),
        episodes=1,
        seed=seed,
        duration_s=duration,
        name=f"{code.lower()}.csv",
    )
    return pid


def test_a_failed_training_job_is_one_readable_error_without_the_workers_log(
    tmp_path, monkeypatch, caplog
):
    import logging

    from models.simulator import sample_population

    def broken(*args, **kwargs):
        raise FloatingPointError("the critic diverged")

    monkeypatch.setattr("models.train.iter_fit", broken)  # the fault: training itself fails
    pipe = validate.Pipeline(tmp_path)
    try:
        pid = _one_episode_a_pair(pipe, "FAILS", sample_population(1, REPORT_SEED)[0], 0, 10.0)
        with (
            caplog.at_level(logging.DEBUG),
            pytest.raises(RuntimeError, match="failed: FloatingPointError: the critic"),
        ):
            pipe.train(pid, "vertical", TINY)
    finally:
        pipe.close()
    assert not [r for r in caplog.records if r.name.startswith("exotune.jobs")]
    assert logging.getLogger("exotune.jobs").level == logging.NOTSET  # put back
