"""The variants found in real lab logs (docs/design/session-data.md, "Formats", "Annotated
lab logs", "Validation"): each layout through ingest(), the channels kept, damaged rows
strict or skipped, limits before parsing, messages in the product's words."""

import numpy as np
import pytest

from backend.ingest import IngestError, UploadMeta, ingest
from backend.ingest.problems import CAP, TOTAL_CAP
from backend.ingest.text import MAX_LINE_BYTES
from backend.ingest.writers import to_canonical_csv
from models.episode import CHANNEL_LABELS

from .conftest import SAMPLES, codes, parse, problems

HEADER = "time_s,angle_deg,biceps_effort,triceps_effort,biceps_threshold,triceps_threshold\n"


def _canonical_rows(n: int, start: float = 0.0) -> list[str]:
    return [f"{start + 0.05 * i:.2f},30,20,10,20,25" for i in range(n)]


def test_whitespace_model_data_with_force_sensors():
    r = parse((SAMPLES / "model-data-whitespace-example.csv").read_bytes())
    assert r.format == "model-data"
    assert [(e.biceps_threshold, e.triceps_threshold, e.samples) for e in r.episodes] == [
        (35.0, 25.0, 7),
        (40.0, 25.0, 5),
    ]
    e0 = r.episodes[0]
    assert list(e0.angle_deg[:3]) == [62.0, 66.0, 68.0]
    assert list(e0.biceps_effort[:2]) == [44.0, 38.0] and list(e0.triceps_effort[:2]) == [11, 3]
    # daq_value_0 / daq_value_1 are kept as the daq_0 / daq_1 channels, exactly
    assert set(e0.channels) == {"daq_0", "daq_1"}
    assert e0.channels["daq_0"][0] == -2.781922574 and e0.channels["daq_1"][1] == -3.050189469
    assert not any(w.code in ("unmapped_column", "unmapped_columns") for w in r.warnings)


def test_whitespace_raw_stream_last_parameter_line_applies_and_truncated_row_dropped():
    data = (SAMPLES / "raw-stream-whitespace-truncated-example.csv").read_bytes()
    r = parse(data)
    assert r.format == "raw"
    # two parameter lines (floats) before the first data row: the second (triceps 20) applies
    assert [(e.biceps_threshold, e.triceps_threshold) for e in r.episodes] == [(30.0, 20.0)]
    e0 = r.episodes[0]
    assert e0.samples == 10  # 11 elbow rows, the last one cut off mid-write
    assert list(e0.biceps_effort[:2]) == [40.0, 33.0] and list(e0.angle_deg[:2]) == [73, 25]
    trunc = [w for w in r.warnings if w.code == "truncated_row"]
    assert len(trunc) == 1 and trunc[0].row == 23 and "Row 23" in trunc[0].message


def test_comma_raw_gains_line_then_whitespace_layout_is_told_apart():
    data = (
        "10.0 12.0\n"
        "3.0 75.0 75.0 30.0 25.0 60.0 1.67 20.0 2.0 15.0 3.0 1.0 10.0 1000.0 50.0\n"
        + "".join(f"E {100 + 0.05 * i:.2f} 1 2 3 {i % 50} 40 160 0\n" for i in range(50))
    )
    r = parse(data)
    assert r.format == "raw" and [e.pair for e in r.episodes] == [(30.0, 25.0)]
    assert (r.episodes[0].biceps_gain, r.episodes[0].triceps_gain) == (10.0, 12.0)


def test_annotated_lab_log_short_names_marker_row_and_annotations():
    r = parse((SAMPLES / "annotated-lab-log-example.csv").read_bytes())
    assert len(r.episodes) == 1
    e = r.episodes[0]
    assert e.pair == (30.0, 25.0) and (e.biceps_gain, e.triceps_gain) == (10.0, 10.0)
    assert e.samples == 12 and e.first_row == 3  # the START row (line 2) is skipped
    assert list(e.biceps_effort[:3]) == [12, 49, 26] and list(e.triceps_effort[:3]) == [5, 10, 11]
    marker = [w for w in r.warnings if w.code == "marker_row"]
    assert [(w.row, w.column) for w in marker] == [(2, "time")] and "START" in marker[0].message
    # text annotations as codes: intention no/bicep/tricep = 0/1/2, booleans 0/1
    assert CHANNEL_LABELS["intention"] == ("no", "bicep", "tricep")
    assert list(e.channels["intention"]) == [0, 1, 0, 0, 0, 0, 0, 0, 0, 2, 0, 0]
    assert list(e.channels["fighting"]) == [0] * 11 + [1]
    assert list(e.channels["tuning_needed"]) == [0] * 12
    assert e.channels["daq_0"][0] == -2.779334228


def test_tune_needed_alias_and_empty_annotation_cells_are_nan():
    data = "time,e_b,e_t,et_b,et_t,pose,intention,fighting,tune_needed\n" + "".join(
        f"{0.05 * i:.2f},10,20,30,25,40,{'' if i == 3 else 'tricep'},"
        f"{'True' if i == 2 else 'False'},{'true' if i == 1 else 'false'}\n"
        for i in range(6)
    )
    e = parse(data).episodes[0]
    assert np.isnan(e.channels["intention"][3]) and e.channels["intention"][0] == 2.0
    assert list(e.channels["fighting"]) == [0, 0, 1, 0, 0, 0]
    assert list(e.channels["tuning_needed"]) == [0, 1, 0, 0, 0, 0]


def test_canonical_export_carries_the_channels_and_reimports_to_the_same_data():
    r = parse((SAMPLES / "annotated-lab-log-example.csv").read_bytes())
    out = to_canonical_csv(r.episodes)
    assert out.split(b"\n", 1)[0].endswith(b",daq_0,daq_1,intention,fighting,tuning_needed")
    again = parse(out)
    for a, b in zip(r.episodes, again.episodes, strict=True):
        assert a.channels.keys() == b.channels.keys()
        for k in a.channels:
            np.testing.assert_array_equal(a.channels[k], b.channels[k])
        np.testing.assert_array_equal(a.time_s, b.time_s)
        np.testing.assert_array_equal(a.biceps_effort, b.biceps_effort)


def test_no_effort_columns_names_both():
    data = "time,et_b,et_t,gb,gt,pose,daq_0\n0,30,25,10,10,40,1.0\n0.05,30,25,10,10,41,1.0\n"
    ps = problems(data)
    assert [(p.code, p.column) for p in ps] == [
        ("missing_column", "biceps_effort"),
        ("missing_column", "triceps_effort"),
    ]
    assert "e_b" in ps[0].message and "e_t" in ps[1].message


def test_short_row_inside_stays_an_error_but_a_short_last_row_is_dropped():
    rows = _canonical_rows(5)
    inside = HEADER + "\n".join([*rows[:2], "0.10,32,52", *rows[3:]]) + "\n"
    assert [(p.code, p.row) for p in problems(inside)] == [("field_count", 4)]
    last = HEADER + "\n".join([*rows, "0.25,35,1"])  # no final newline
    r = parse(last)
    assert r.episodes[0].samples == 5
    assert [(w.code, w.row) for w in r.warnings if w.code == "truncated_row"] == [
        ("truncated_row", 7)
    ]


def test_a_first_row_with_a_field_too_many_is_named_not_taken_as_an_index():
    # pandas reads such a first row's leading field as the frame's index and shifts every
    # row; the delimiter count of the whole file still matched with one short row inside
    rows = _canonical_rows(300)  # two damaged rows: within skip's 1%
    damaged = [rows[0] + ",7", *rows[1:30], "1.50,30,20,10,20", *rows[31:]]
    text = HEADER + "\n".join(damaged) + "\n"
    assert [(p.code, p.row) for p in problems(text)] == [("field_count", 2), ("field_count", 32)]
    kept = parse(text, on_bad_rows="skip", min_episode_s=0.5)
    clean = parse(HEADER + "\n".join(rows[1:30] + rows[31:]) + "\n", min_episode_s=0.5)
    assert [e.angle_deg.tolist() for e in kept.episodes] == [
        e.angle_deg.tolist() for e in clean.episodes
    ]
    assert [e.first_row for e in kept.episodes] == [3]


def _damaged(n: int, bad: list[int]) -> str:
    rows = _canonical_rows(n)
    for i in bad:
        rows[i] = rows[i].replace(f"{0.05 * i:.2f}", f"{0.05 * i:.2f}.328327314", 1)
    return HEADER + "\n".join(rows) + "\n"


def test_damaged_rows_are_strict_by_default_naming_each():
    ps = problems(_damaged(300, [10, 200]))
    assert [(p.code, p.row, p.column) for p in ps] == [
        ("not_numeric", 12, "time_s"),
        ("not_numeric", 202, "time_s"),
    ]


def test_on_bad_rows_skip_drops_them_with_warnings():
    r = parse(_damaged(300, [10, 200]), on_bad_rows="skip")
    assert sum(e.samples for e in r.episodes) == 298
    listed = [(w.code, w.row) for w in r.warnings if w.code == "not_numeric"]
    assert listed == [("not_numeric", 12), ("not_numeric", 202)]
    summary = [w for w in r.warnings if w.code == "bad_rows_skipped"]
    assert len(summary) == 1 and "12, 202" in summary[0].message


def test_on_bad_rows_skip_refuses_more_than_one_percent():
    ps = problems(_damaged(300, [10, 20, 30, 40]), on_bad_rows="skip")  # 4/300 = 1.3%
    got = [p.code for p in ps]
    assert got.count("not_numeric") == 4 and got[-1] == "too_many_bad_rows"
    assert "4 of 300" in ps[-1].message


def test_on_bad_rows_skip_covers_short_rows_in_raw_logs():
    data = "3, 100.00, 100.00, 30, 25, 60, 1.67, 20, 1, 0, 0, 1, 10, 1000, 50\n" + "".join(
        (f"E,{100 + 0.05 * i:.2f},1,2,3,{i % 50},40,160,0\n" if i != 50 else "E,1,2\n")
        for i in range(200)
    )
    assert codes(data) == ["field_count"]
    r = parse(data, on_bad_rows="skip")
    assert r.episodes[0].samples == 199
    assert any(w.code == "field_count" and w.row == 52 for w in r.warnings)


# --- limits and messages ----------------------------------------------------------------


def test_a_200_kb_quoted_field_names_its_row():
    one_line = HEADER + "0,30,20,10,20,25\n" + '0.05,30,"' + "x" * 200_000 + '",10,20,25\n'
    assert [(p.code, p.row) for p in problems(one_line)] == [("line_too_long", 3)]
    many_lines = HEADER + "0,30,20,10,20,25\n" + '0.05,30,"' + "x\n" * 100_000 + '",10,20,25\n'
    assert [(p.code, p.row) for p in problems(many_lines)] == [("unreadable", 3)]


def test_header_over_the_bound_is_refused_before_parsing():
    ps = problems(b"a," * (MAX_LINE_BYTES // 2 + 10))
    assert [(p.code, p.row) for p in ps] == [("line_too_long", 1)]
    assert "header" in ps[0].message


def test_problems_are_capped_with_a_count_of_the_rest():
    names = [f"c{i}" for i in range(20)]
    header = HEADER.strip() + "," + ",".join(names) + "\n"
    rows = "".join(
        f"{0.05 * i:.2f},x,x,x,x,x{',1' * 20}\n" for i in range(CAP + 10)
    )  # every mapped cell is bad
    ps = problems(header + rows)
    assert len(ps) <= TOTAL_CAP + 1
    more = [p for p in ps if "more rows" in p.message]
    assert more and all(f"{CAP + 10} in all" in p.message for p in more)


@pytest.mark.parametrize(
    "data",
    [
        HEADER + "0,1,2\n0.05,1,2,3,4,5,6,7,8,9\n",
        "time_s;angle_deg;biceps_effort;triceps_effort\n0;1;2;3\n0,5;1;2\n0,1;1;2;3\n",
        '3, 100, 100, 30, 25, 60, 1.67, 20, 1, 0, 0, 1, 10, 1000, 50\nE,1,"2\n',
    ],
)
def test_messages_never_carry_parser_internals(data):
    with pytest.raises(IngestError) as ei:
        ingest(data.encode(), UploadMeta(task="v", biceps_threshold=20, triceps_threshold=25))
    for p in ei.value.problems:
        for word in ("expected", "Error tokenizing", "C error", "Too many columns", "found"):
            assert word not in p.message, p.message
