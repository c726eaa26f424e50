"""The validation harness end to end on a small simulated population (marked slow).

The bounds come from measured runs (docs/benchmarks.md, "Validation harness"):
the harness is deterministic for a seed, so a regression in ingestion, outcome
metrics, the objective or the surrogate moves these numbers.
"""

from __future__ import annotations

import pytest

from backend import validate
from models.validation import REPORT_SEED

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


def test_bad_arguments_are_refused_before_any_work():
    with pytest.raises(ValueError, match="design"):
        validate.run(design="random")
    with pytest.raises(ValueError, match="at least 1"):
        validate.run(profiles=0)
