"""``Problems.add_where``: the rows of a mask, each message from its row's value."""

from __future__ import annotations

import numpy as np

from backend.ingest.problems import Problems


def test_add_where_names_each_masked_row_with_its_value() -> None:
    p = Problems()
    rows = np.array([10, 11, 12, 13])
    values = np.array([1.5, 2.5, 3.5, 4.5])
    p.add_where(
        "x", np.array([False, True, False, True]), rows, "col", lambda v, r: f"{r}:{v}", values
    )
    assert [(q.code, q.row, q.column, q.message) for q in p.items] == [
        ("x", 11, "col", "11:2.5"),
        ("x", 13, "col", "13:4.5"),
    ]
    assert p.rows().tolist() == [11, 13]


def test_add_where_without_values_passes_none_and_adds_nothing_for_an_empty_mask() -> None:
    p = Problems()
    rows = np.array([1, 2])
    p.add_where("y", np.array([False, False]), rows, None, lambda v, r: "never")
    assert not p
    p.add_where("y", np.array([True, False]), rows, None, lambda v, r: f"{v} at {r}")
    assert [q.message for q in p.items] == ["None at 1"]


def test_add_where_keeps_the_cap() -> None:
    p = Problems(cap=2)
    rows = np.arange(5)
    p.add_where("z", np.ones(5, dtype=bool), rows, "c", lambda v, r: str(r), rows)
    listed = [q for q in p.finish() if q.row is not None]
    assert [q.row for q in listed] == [0, 1]
    assert len(p.finish()) == 3  # two listed and the summary of the rest
