"""``reward=paper`` with ``estimator=legacy`` is the earlier product, bit for bit.

The golden values were recorded by running ``tests/models/legacy_golden.py`` in
the unmodified main (see its docstring); here every case is retrained with
today's code and compared: pairs, counts, flags and reasons exactly, floats to a
relative 1e-5. The training is float32 and deterministic on one machine, but
torch's CPU kernels take other vector paths on other processors (the golden file
was recorded on an Intel Xeon; an AMD EPYC gives the same pairs with values a few
float32 ulps away, 4e-7 relative after 20,000 steps), so "bit for bit" holds per
machine only; a change of the method moves the values far more than 1e-5.
"""

from __future__ import annotations

import json
import math
import pathlib

import pytest

from models.config import LEGACY, MQFConfig
from models.train import fit

from .conftest import synth_dataset
from .legacy_golden import CASES, summary

GOLDEN = json.loads((pathlib.Path(__file__).parent / "golden" / "legacy_golden.json").read_text())


@pytest.mark.parametrize("name", sorted(CASES))
def test_legacy_reproduces_main(name):
    data_kw, over, task = CASES[name]
    cfg = MQFConfig.legacy(over)
    assert cfg.reward == "paper" and cfg.estimator == "legacy"
    got = summary(fit(synth_dataset(**data_kw), cfg, task=task), task)
    assert same(got, GOLDEN[name]), (got, GOLDEN[name])


def same(a, b, rel: float = 1e-5) -> bool:
    """``a == b``, but floats (not bools or ints) equal to ``rel``, through dicts and lists."""
    if isinstance(a, dict) and isinstance(b, dict):
        return a.keys() == b.keys() and all(same(a[k], b[k], rel) for k in a)
    if isinstance(a, list | tuple) and isinstance(b, list | tuple):
        return len(a) == len(b) and all(same(x, y, rel) for x, y in zip(a, b, strict=True))
    if isinstance(a, float) and isinstance(b, float):
        return math.isclose(a, b, rel_tol=rel, abs_tol=1e-9)
    return type(a) is type(b) and a == b


def test_the_comparison_tells_a_changed_value_from_rounding():
    g = GOLDEN["vdn_converges"]
    assert same(g, json.loads(json.dumps(g)))
    nudged = {**g, "value": g["value"] * (1 + 4e-7)}
    assert same(nudged, g)
    assert not same({**g, "value": g["value"] * (1 + 1e-4)}, g)
    assert not same({**g, "biceps_threshold": g["biceps_threshold"] + 5}, g)
    assert not same({**g, "alternatives": g["alternatives"][:-1]}, g)


def test_legacy_overrides_restore_the_earlier_defaults():
    # what changed for new models, and what LEGACY puts back
    assert MQFConfig().reward == "clinical" and MQFConfig().estimator == "fqe"
    cfg = MQFConfig.legacy()
    assert {k: getattr(cfg, k) for k in LEGACY} == LEGACY
    assert cfg.max_steps == 20000
