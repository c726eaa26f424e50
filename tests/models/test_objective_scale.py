"""Each metric standardised on its own scale or on log(1 + m), as the shipped defaults say."""

from __future__ import annotations

import math

import pytest

from models import objective as obj

REF = {
    "effort_mean": {"centre": 50.0, "scale": 20.0},
    "unintended_motion": {"centre": 0.0, "scale": 2.0},
}
WEIGHTS = {"effort_mean": 0.5, "unintended_motion": 0.5}


def _objective(linear: frozenset[str]) -> obj.Objective:
    return obj.Objective("custom", WEIGHTS, 0.0, REF, {}, linear)


def test_a_linear_metric_is_standardised_as_it_is_and_clipped_wide():
    o = _objective(frozenset({"effort_mean"}))
    z = o.standardised({"effort_mean": 90.0, "unintended_motion": math.expm1(4.0)})
    assert z["effort_mean"] == pytest.approx(-(90.0 - 50.0) / 20.0)  # lower is better
    assert z["unintended_motion"] == pytest.approx(-4.0 / 2.0)  # log1p, then standardised
    far = o.standardised({"effort_mean": 1000.0, "unintended_motion": math.expm1(100.0)})
    assert far["effort_mean"] == pytest.approx(-obj.Z_CLIP_LINEAR)
    assert far["unintended_motion"] == pytest.approx(-obj.Z_CLIP)
    # ten effort units cost the same at any level on the linear scale, not on the log one
    lin = [o.score({"effort_mean": e, "unintended_motion": 0.0}) for e in (40, 50, 90, 100)]
    assert lin[0] - lin[1] == pytest.approx(lin[2] - lin[3])
    log = _objective(frozenset())
    lg = [log.score({"effort_mean": e, "unintended_motion": 0.0}) for e in (40, 50, 90, 100)]
    assert lg[0] - lg[1] > 1.5 * (lg[2] - lg[3])


def test_a_missing_linear_metric_counts_as_its_worst_value():
    o = _objective(frozenset({"effort_mean"}))
    z = o.standardised({"effort_mean": None, "unintended_motion": None})
    assert z == {"effort_mean": -obj.Z_CLIP_LINEAR, "unintended_motion": -obj.Z_CLIP}


def test_the_definition_names_the_metrics_on_their_own_scale():
    d = _objective(frozenset({"effort_mean"})).as_dict()["definition"]
    assert f"effort_mean on their own scale, clipped to +-{obj.Z_CLIP_LINEAR:g}" in d
    assert "own scale" not in _objective(frozenset()).as_dict()["definition"]


def test_the_shipped_objective_reads_the_linear_scale_from_its_defaults():
    shipped = obj.linear_scale()
    assert shipped == frozenset(obj.defaults()["linear_scale"])
    assert shipped and shipped <= set(obj.presets()["balanced"])  # the balanced terms
    o = obj.Objective.make()
    assert o.linear == shipped
    assert all(obj.log_scaled(m) for m in obj.presets()["least_effort"])  # the others: log
