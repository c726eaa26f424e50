"""The report's change column: a change too small to show reads "no difference", not "-0 (worse)"."""

from __future__ import annotations

from backend.report.collect import Comparison, MetricInfo, Value
from backend.report.content import fmt_change

RANGE = MetricInfo(name="range", label="Range", unit="deg", direction="higher", digits=0)


def test_a_change_below_the_shown_digits_is_no_difference() -> None:
    assert fmt_change(Comparison(RANGE, Value(50.2), Value(49.9))) == "no difference"


def test_a_shown_change_has_its_sign_and_verdict() -> None:
    assert fmt_change(Comparison(RANGE, Value(50.0), Value(47.0))) == "-3 (worse)"
    assert fmt_change(Comparison(RANGE, Value(50.0), Value(53.0))) == "+3 (better)"
