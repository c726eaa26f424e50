"""The patient's own sensors in the objective: added where a log carries them, stated."""

from __future__ import annotations

import math

import pytest

from models import objective as obj

REF = {
    "effort_mean": {"centre": 3.0, "scale": 1.0},
    "fighting_share": {"centre": 0.0, "scale": 0.1},
    "interaction_force": {"centre": 0.5, "scale": 0.5},
}


def _objective(sensors: dict[str, float]) -> obj.Objective:
    # every metric on the log scale here (tests/models/test_objective_scale.py: the linear one)
    return obj.Objective("custom", {"effort_mean": 1.0}, 0.0, REF, sensors, frozenset())


def test_sensor_measures_count_only_where_the_log_carries_them():
    o = _objective({"fighting_share": 0.5})
    plain = {"effort_mean": math.expm1(3.0)}  # on log1p: the centre, z = 0
    assert o.score(plain) == pytest.approx(0.0)
    assert o.score({**plain, "fighting_share": None}) == pytest.approx(0.0)
    fought = {**plain, "fighting_share": 0.1}  # z = log1p(0.1) / 0.1 = 0.953, lower is better
    assert o.score(fought) == pytest.approx(-0.5 * 0.95310179804 / 1.5)


def test_make_adds_the_shipped_sensor_weights_unless_the_objective_weighs_them_itself():
    shipped = obj.sensor_weights()
    assert set(shipped) <= set(obj.SENSOR_METRICS)
    o = obj.Objective.make("balanced")
    assert dict(o.sensors) == {k: v for k, v in shipped.items() if v > 0}
    custom = obj.Objective.make(weights={"effort_mean": 1.0, "fighting_share": 2.0})
    assert "fighting_share" not in custom.sensors
    assert custom.weights["fighting_share"] == pytest.approx(2.0 / 3.0)


def test_the_definition_names_the_sensor_terms_and_their_weights():
    d = _objective({"fighting_share": 0.5, "interaction_force": 0.25}).as_dict()
    assert d["sensor_weights"] == {"fighting_share": 0.5, "interaction_force": 0.25}
    assert "fighting_share (weight 0.5)" in d["definition"]
    assert "interaction_force (weight 0.25)" in d["definition"]
    assert "sensors" not in _objective({}).as_dict()["definition"]
