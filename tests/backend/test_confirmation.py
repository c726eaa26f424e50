"""The recommendation is a recorded pair, or says it must be confirmed.

The assessment is a pure function of the evidence, so the evidence is built here: a
design whose scores rise towards a lattice pair nobody recorded (the fitted surface's
best is then unrecorded), and the same design with that pair recorded twice.
"""

from __future__ import annotations

import numpy as np
import pytest

from backend.outcomes.queries import StoredOutcome
from backend.recommendations.answer import recommendation_body
from backend.recommendations.assessment import assess_task
from backend.recommendations.evidence import Evidence
from models.objective import Objective

RISING = {
    (20, 20): -1.0,
    (20, 30): -0.2,
    (30, 20): -0.2,
    (20, 40): 0.6,
    (40, 20): 0.6,
    (30, 30): 0.6,
}


def evidence(design: dict[tuple[int, int], float], per_pair: dict | None = None, *, bounds=None):
    rng = np.random.default_rng(0)
    outs, pairs, scores = [], [], []
    for (b, t), v in design.items():
        for _ in range((per_pair or {}).get((b, t), 3)):
            outs.append(
                StoredOutcome(
                    len(outs) + 1, 1, "vertical", float(b), float(t), None, None, {}, {}, {}
                )
            )
            pairs.append((b, t))
            scores.append(v + 0.05 * rng.standard_normal())
    return Evidence(
        patient_id=1,
        patient_code="P-CONFIRM",
        task="vertical",
        outcomes=tuple(outs),
        objective=Objective.make(),
        objective_stored=False,
        objective_updated_at=None,
        bounds=bounds or {"biceps": [10, 65], "triceps": [10, 65]},
        bounds_source="default",
        pairs=np.array(pairs, dtype=float),
        scores=np.array(scores),
    )


def test_an_unrecorded_best_pair_is_to_confirm_with_the_best_recorded_beside_it():
    a = assess_task(evidence(RISING))
    rec = a.recommended
    assert rec.episodes == 0 and not a.confirmed  # the surface's best was never recorded
    body = recommendation_body(a)
    c = body["confirmation"]
    assert c["status"] == "to_confirm" and c["episodes"] == 0 and c["needed"] == 2
    assert c["message"].startswith(
        f"to confirm: record biceps {rec.biceps_threshold:g} / triceps {rec.triceps_threshold:g} twice"
    )
    best = c["best_recorded"]
    assert best is not None and best["episodes"] == 3
    assert (best["biceps_threshold"], best["triceps_threshold"]) in RISING
    assert (
        best["score"]
        == a.score_at((best["biceps_threshold"], best["triceps_threshold"])).interval()
    )


def test_a_recorded_best_pair_is_worded_and_named_in_the_stop_message():
    from backend.proposals import _worded
    from models.proposals import propose

    # a whole 3x3 lattice recorded, peaked in its middle
    design = {
        (b, t): -abs(b - 30) / 10 - abs(t - 30) / 10 for b in (20, 30, 40) for t in (20, 30, 40)
    }
    best = (30.0, 30.0)
    a = assess_task(evidence(design))
    assert a.recommended.pair == best and a.recommended.episodes == 3 and a.confirmed
    assert recommendation_body(a)["confirmation"]["status"] == "confirmed"
    ev = a.evidence
    raw = propose(
        ev.pairs, ev.scores, ev.bounds, 3, 0, surrogate=a.surrogate, assessment=a.require()
    )
    got = _worded(raw, a)
    if got.stop:
        assert got.stop_reason.startswith(
            f"set biceps {best[0]:g} / triceps {best[1]:g} (3 episodes recorded there)"
        )
    else:
        assert got == raw  # nothing to change while recording goes on


def test_the_stop_rule_does_not_fire_on_an_unconfirmed_pair_and_it_is_proposed_first():
    from dataclasses import replace

    from backend.proposals import _worded
    from models.proposals import propose

    a = assess_task(evidence(RISING))
    ev = a.evidence
    raw = propose(
        ev.pairs, ev.scores, ev.bounds, 3, 0, surrogate=a.surrogate, assessment=a.require()
    )
    stopping = replace(raw, stop=True, stop_reason="the best pair is known well enough")
    got = _worded(stopping, a)
    assert got.stop is False
    assert got.stop_reason.startswith("record biceps") and "before setting it" in got.stop_reason
    first = got.proposals[0]
    assert (first.biceps_threshold, first.triceps_threshold) == tuple(
        int(x) for x in a.recommended.pair
    )
    assert "to confirm" in first.why
    assert len(got.proposals) == len(raw.proposals)
    pairs = [(p.biceps_threshold, p.triceps_threshold) for p in got.proposals]
    assert len(set(pairs)) == len(pairs)


@pytest.mark.parametrize(
    ("bounds", "words"),
    [
        ({"biceps": [10, 65], "triceps": [30, 65]}, "at the lowest triceps threshold allowed (30)"),
    ],
)
def test_a_pair_on_the_limit_of_the_allowed_range_says_so(bounds, words):
    design = {(20, 30): 0.2, (30, 30): 0.8, (40, 30): 0.2, (30, 40): -0.5, (30, 50): -1.0}
    a = assess_task(evidence(design, bounds=bounds))
    assert a.recommended.triceps_threshold == 30
    body = recommendation_body(a)
    assert "limit" in body["flags"]
    assert any(m.startswith(words) for m in body["messages"]), body["messages"]
