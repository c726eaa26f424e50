"""Every malformed file in corpus/ is rejected with the specific problem(s)."""

import pytest

from backend.ingest import IngestError, UploadMeta, ingest

from .conftest import CORPUS

TH = {"biceps_threshold": 20, "triceps_threshold": 25}
NO_TASK = {"task": None}

# file -> (upload meta, status, [(code, row, column)] that must all be listed,
#          exact number of problems or None)
CASES = {
    "empty.csv": ({}, 422, [("empty_file", None, None)], 1),
    "whitespace_only.csv": ({}, 422, [("empty_file", None, None)], 1),
    "header_only.csv": ({}, 422, [("header_only", 1, None)], 1),
    "header_then_blank_lines.csv": ({}, 422, [("header_only", 1, None)], 1),
    "binary_png.csv": ({}, 422, [("not_text", 3, None)], 1),
    "latin1_text.csv": ({}, 422, [("not_text", 3, None)], 1),
    "nul_inside_line.csv": ({}, 422, [("not_text", 3, None)], 1),
    "cr_line_endings.csv": ({}, 422, [("cr_line_endings", None, None)], 1),
    "missing_angle.csv": (TH, 422, [("missing_column", 1, "angle_deg")], 1),
    "missing_three.csv": (
        TH,
        422,
        [
            ("missing_column", 1, "angle_deg"),
            ("missing_column", 1, "biceps_effort"),
            ("missing_column", 1, "triceps_effort"),
        ],
        3,
    ),
    "duplicate_name.csv": (TH, 422, [("duplicate_column", 1, "angle_deg")], 1),
    "pose_and_joint_position.csv": ({}, 422, [("duplicate_column", 1, "joint_position")], 1),
    "non_numeric_effort.csv": ({}, 422, [("not_numeric", 3, "biceps_effort")], 1),
    "nan_angle.csv": ({}, 422, [("not_finite", 4, "angle_deg")], 1),
    "inf_triceps.csv": ({}, 422, [("not_finite", 5, "triceps_effort")], 1),
    "effort_over_100.csv": ({}, 422, [("out_of_range", 3, "biceps_effort")], 1),
    "effort_negative.csv": ({}, 422, [("out_of_range", 6, "triceps_effort")], 1),
    # 139 (row 2) is inside the 5 degrees of slack, 141 (row 4) is not
    "angle_over_140.csv": ({}, 422, [("out_of_range", 4, "angle_deg")], 1),
    "angle_below_minus_5.csv": ({}, 422, [("out_of_range", 3, "angle_deg")], 1),
    "threshold_over_100.csv": (
        {},
        422,
        [(("out_of_range", r, "biceps_threshold")) for r in (5, 6, 7)],
        3,
    ),
    "episode_time_backwards.csv": (TH, 422, [("time_not_increasing", 5, "time_s")], 1),
    "repeated_time.csv": ({}, 422, [("time_not_increasing", 5, "time_s")], 1),
    "too_many_fields.csv": ({}, 422, [("field_count", 4, None)], 1),
    "too_few_fields.csv": ({}, 422, [("field_count", 3, None)], 1),
    "no_thresholds.csv": ({}, 422, [("missing_thresholds", None, "biceps_threshold")], 1),
    "only_biceps_threshold.csv": ({}, 422, [("missing_thresholds", None, "triceps_threshold")], 1),
    "empty_cell.csv": ({}, 422, [("missing_value", 4, "angle_deg")], 1),
    "task_cell_empty.csv": (NO_TASK, 422, [("missing_task", 3, "task")], 1),
    "several_problems.csv": (
        {},
        422,
        [
            ("not_numeric", 3, "biceps_effort"),
            ("out_of_range", 5, "triceps_effort"),
            ("field_count", 7, None),
        ],
        3,
    ),
    "raw_no_parameter_line.csv": ({}, 422, [("missing_thresholds", 2, "biceps_threshold")], 1),
    "raw_parameter_line_14_fields.csv": (TH, 422, [("field_count", 2, None)], 1),
    "raw_short_data_row.csv": ({}, 422, [("field_count", 3, None)], 1),
    "raw_garbage_line.csv": ({}, 422, [("unrecognised_line", 3, None)], 1),
    "raw_threshold_over_100.csv": ({}, 422, [("out_of_range", 1, "biceps_threshold")], 1),
    "raw_non_numeric_position.csv": ({}, 422, [("not_numeric", 3, "angle_deg")], 1),
    "raw_only_settings.csv": ({}, 422, [("header_only", None, None)], 1),
    "model_data_no_elbow_rows.csv": ({}, 422, [("no_elbow_rows", None, "device_type")], 1),
    "headerless_numbers.csv": ({}, 422, [("missing_header", 1, None)], 1),
    "unbalanced_quote.csv": ({}, 422, [("unreadable", None, None)], 1),
    # lab-log variants that stay errors (docs/design/session-data.md, "Validation")
    "lab_log_no_effort_columns.csv": (
        {},
        422,
        [("missing_column", 1, "biceps_effort"), ("missing_column", 1, "triceps_effort")],
        2,
    ),
    "damaged_timestamp.csv": ({}, 422, [("not_numeric", 3, "time_s")], 1),
    "raw_whitespace_short_row_inside.csv": ({}, 422, [("field_count", 3, None)], 1),
    "unknown_annotation.csv": (
        {},
        422,
        [("unknown_label", 3, "intention"), ("unknown_label", 4, "fighting")],
        2,
    ),
    # limits, checked before parsing
    "too_many_columns.csv": ({}, 422, [("too_many_columns", 1, None)], 1),
    "field_over_64k.csv": ({}, 422, [("line_too_long", 3, None)], 1),
    # A file over EXOTUNE_MAX_UPLOAD_MB is refused with 413 while it streams in: the
    # API's job, tested in tests/backend/test_api_sessions.py.
}


def test_corpus_is_complete():
    files = {p.name for p in CORPUS.iterdir()}
    assert len(files) >= 25
    assert files == set(CASES)


@pytest.mark.parametrize("name", sorted(CASES))
def test_malformed_file(name):
    meta, status, expected, count = CASES[name]
    data = (CORPUS / name).read_bytes()
    kw = {"task": "vertical", **meta}
    with pytest.raises(IngestError) as ei:
        ingest(data, UploadMeta(**kw))
    err = ei.value
    assert err.status == status
    got = [(p.code, p.row, p.column) for p in err.problems]
    for e in expected:
        assert e in got, f"{name}: expected {e}, got {got}"
    if count is not None:
        assert len(got) == count, got
    for p in err.problems:
        assert p.message and len(p.message) < 400
        d = p.as_dict()
        assert set(d) <= {"code", "message", "row", "column"}
