"""Aliases, delimiters, encodings, segmentation rules, warnings, identifiers."""

import numpy as np
import pytest

from backend.ingest import IngestError, UploadMeta, ingest
from backend.ingest.problems import CAP

from .conftest import SAMPLES, codes, parse, problems

H = "time_s,angle_deg,biceps_effort,triceps_effort,biceps_threshold,triceps_threshold"


def body(n, t0=0.0, th=(20, 25), dt=0.05, sep=","):
    return "".join(
        sep.join(
            [
                f"{t0 + dt * i:.3f}",
                str(30 + i % 50),
                str(10 + i % 50),
                str(20 + i % 50),
                str(th[0]),
                str(th[1]),
            ]
        )
        + "\n"
        for i in range(n)
    )


def canon(*parts, header=H):
    return header + "\n" + "".join(parts)


# ------------------------------------------------------------- aliases


@pytest.mark.parametrize(
    "header",
    [
        "time,angle,biceps,triceps,bi_th,tri_th",
        "T,Pose,Bicep_Effort,Tricep_Effort,ET_B,ET_T",
        "Timestamp,Joint Position,BI_CL_EFFORT,tr_op_effort,Bi_cl_E_T,Tr_op_E_T",
        " time_s , motor_angle , BicepsEffort , Triceps_Effort , biceps_e_t , triceps_e_t ",
        "TIME_S,ANGLE_DEG,BICEPS__EFFORT,TRICEPS EFFORT,BICEPS_THRESHOLD,TRICEPS_THRESHOLD",
    ],
)
def test_aliases(header):
    r = parse(header + "\n" + body(5))
    assert len(r.episodes) == 1
    ep = r.episodes[0]
    assert (ep.biceps_threshold, ep.triceps_threshold) == (20.0, 25.0)
    assert list(ep.angle_deg) == [30, 31, 32, 33, 34]
    assert list(ep.biceps_effort) == [10, 11, 12, 13, 14]
    assert list(ep.triceps_effort) == [20, 21, 22, 23, 24]


def test_old_model_data_variants():
    a = "device_type,time,tricep_effort,bicep_effort,joint_position,Bi_cl_E_T,Tr_op_E_T\nE,5.0,20,10,30,40,10\nE,5.05,21,11,31,40,10\n"
    r = parse(a)
    assert r.format == "model-data"
    assert list(r.episodes[0].triceps_effort) == [20, 21]
    assert list(r.episodes[0].biceps_effort) == [10, 11]
    b = "device_type,time,pose,Biceps_effort,Triceps_effort,Biceps_E_T,Triceps_E_T\nE,5.0,30,10,20,40,10\n"
    assert parse(b).episodes[0].biceps_threshold == 40.0


def test_hand_column_never_duplicates_elbow_field():
    data = "device_type,time,pose,Bi_cl_effort,Tr_op_effort,Bi_cl_E_T,Tr_op_E_T,pose_H,time_H,joint_position_H\nE,1,30,10,20,40,10,83,1.01,83\n"
    r = parse(data)
    assert list(r.episodes[0].angle_deg) == [30.0]


# ------------------------------------------------------------- delimiters, encodings


@pytest.mark.parametrize("sep", [",", ";", "\t"])
def test_delimiters(sep):
    r = parse(H.replace(",", sep) + "\n" + body(5, sep=sep))
    assert r.episodes[0].samples == 5 and r.episodes[0].triceps_threshold == 25.0


def test_bom_and_crlf():
    text = canon(body(4), body(4, th=(30, 25))).replace("\n", "\r\n")
    r = parse(b"\xef\xbb\xbf" + text.encode())
    assert [e.samples for e in r.episodes] == [4, 4]
    assert [e.first_row for e in r.episodes] == [2, 6]


@pytest.mark.parametrize("encoding", ["utf-16-le", "utf-16-be"])
def test_utf16_with_its_mark_reads_as_utf8(encoding):
    """Excel's "Unicode Text" export: UTF-16 with a byte-order mark, tab-separated, CRLF."""
    rows = [f"{0.05 * i:.2f},30,10,20,{20 if i < 4 else 30},25,flexión\n" for i in range(8)]
    text = canon(*rows, header=H + ",task").replace(",", "\t").replace("\n", "\r\n")
    mark = b"\xff\xfe" if encoding == "utf-16-le" else b"\xfe\xff"
    got = parse(mark + text.encode(encoding))
    want = parse(text.encode())
    assert [(e.samples, e.first_row, e.task) for e in got.episodes] == [
        (e.samples, e.first_row, e.task) for e in want.episodes
    ]
    assert [e.samples for e in got.episodes] == [4, 4]
    assert got.episodes[0].task == "flexión"


def test_utf16_that_does_not_decode_names_its_line():
    data = b"\xff\xfe" + "a,b\n1,2\n".encode("utf-16-le") + b"\x00\xd8\x41\x00"  # lone surrogate
    (p,) = problems(data)
    assert p.code == "not_text" and p.row == 3 and "UTF-16" in p.message


def test_utf16_is_bounded_as_its_text_and_a_cut_last_character_is_a_short_last_row():
    mark = b"\xff\xfe"
    # one line of 30,000 U+4E0A (each has a 0x0A byte): refused as the long line it is
    (p,) = problems(mark + (H + "\n" + "\u4e0a" * 30_000 + "\n").encode("utf-16-le"))
    assert (p.code, p.row) == ("line_too_long", 2)
    # a recording stopped mid-write: an odd last byte, the last row short
    text = canon(body(5)) + "0.30,31,"
    r = parse(mark + text.encode("utf-16-le") + b"\x31")
    assert [e.samples for e in r.episodes] == [5]
    assert any(w.code == "truncated_row" for w in r.warnings)


@pytest.mark.parametrize("tail", [b"", b"\n"])
@pytest.mark.parametrize("rows", [5, 20_000])
def test_cr_only_line_ends_are_refused_saying_so(tail, rows):
    data = (canon(body(rows)).replace("\n", "\r")).encode() + tail
    (p,) = problems(data)
    assert p.code == "cr_line_endings"


def test_crlf_raw_log_with_bom():
    data = (SAMPLES / "raw-stream-example.csv").read_bytes().replace(b"\n", b"\r\n")
    r = parse(b"\xef\xbb\xbf" + data)
    assert [e.samples for e in r.episodes] == [6, 4]


def test_utf8_task_and_blank_lines():
    r = parse(
        canon(
            "0,30,10,20,20,25,flexión\n", "\n", "0.05,31,10,20,20,25,flexión\n", header=H + ",task"
        )
    )
    assert r.episodes[0].task == "flexión" and r.episodes[0].samples == 2


def test_quoted_values():
    r = parse(
        canon(
            '0,30,10,20,20,25,"reach, high"\n0.05,31,10,20,20,25,"reach, high"\n',
            header=H + ",task",
        )
    )
    assert r.episodes[0].task == "reach, high" and r.episodes[0].samples == 2


# ------------------------------------------------------------- raw logs


def test_raw_leading_space_and_nul_device_type():
    lines = [
        "3, 100.00, 100.00, 30, 25, 60, 1.67, 20, 1, 0, 0, 1, 10, 1000, 50",
        " E,1.00,1,2,3,4,50,100,0",
        "\x00E,1.05,1,2,3,4,51,100,0",
        "\x00H,1.06,1,2,3,4,80,100,0",
        " H,1.07,1,2,3,4,80,100,0",
        "E,1.10,1,2,3,4,52,100,0,7,8,9",  # extra acquisition columns
    ]
    r = parse("\n".join(lines) + "\n")
    assert r.format == "raw"
    assert list(r.episodes[0].angle_deg) == [50, 51, 52]
    assert r.episodes[0].biceps_gain is None


def test_raw_parameter_line_changes_thresholds():
    p = "3, 100.00, 100.00, {}, {}, 60, 1.67, 20, 1, 0, 0, 1, 10, 1000, 50"
    lines = ["10.0 12.5", p.format(30, 25)]
    lines += [f"E,{1 + 0.05 * i:.2f},1,2,3,4,50,100,0" for i in range(4)]
    lines += [p.format(30, 35)]
    lines += [f"E,{1.2 + 0.05 * i:.2f},1,2,3,4,50,100,0" for i in range(3)]
    lines += [p.format(30, 35)]  # repeated, unchanged: same episode
    lines += [f"E,{1.35 + 0.05 * i:.2f},1,2,3,4,50,100,0" for i in range(3)]
    r = parse("\n".join(lines))
    assert [(e.biceps_threshold, e.triceps_threshold, e.samples) for e in r.episodes] == [
        (30.0, 25.0, 4),
        (30.0, 35.0, 6),
    ]
    assert all((e.biceps_gain, e.triceps_gain) == (10.0, 12.5) for e in r.episodes)


def test_raw_meta_thresholds_before_first_parameter_line():
    data = "E,1.00,1,2,3,4,50,100,0\nE,1.05,1,2,3,4,50,100,0\n"
    r = parse(data, biceps_threshold=40, triceps_threshold=15)
    assert (r.episodes[0].biceps_threshold, r.episodes[0].triceps_threshold) == (40.0, 15.0)


# ------------------------------------------------------------- segmentation


def test_gap_over_one_second_splits():
    r = parse(canon(body(5), body(5, t0=0.2 + 1.01)))
    assert [e.samples for e in r.episodes] == [5, 5]
    assert r.episodes[1].time_s[0] == 0.0
    # exactly 1 s is not a gap
    r = parse(canon(body(5), body(5, t0=0.2 + 1.0)))
    assert [e.samples for e in r.episodes] == [10]


def test_time_going_back_splits_without_episode_column():
    r = parse(canon(body(5, t0=10.0), body(5, t0=3.0)))
    assert [e.samples for e in r.episodes] == [5, 5]
    assert [e.first_row for e in r.episodes] == [2, 7]
    np.testing.assert_allclose(r.episodes[1].time_s, [0, 0.05, 0.1, 0.15, 0.2])


def test_episode_column_splits_and_backwards_time_is_an_error():
    hdr = "time_s,angle_deg,biceps_effort,triceps_effort,episode"
    ok = hdr + "\n0,30,10,20,a\n0.05,30,10,20,a\n0.1,30,10,20,b\n0.15,30,10,20,b\n"
    r = parse(ok, biceps_threshold=20, triceps_threshold=25)
    assert [e.samples for e in r.episodes] == [2, 2]
    assert r.episodes[1].time_s[0] == 0.0
    bad = hdr + "\n0,30,10,20,1\n0.05,30,10,20,1\n0.02,30,10,20,1\n"
    ps = problems(bad, biceps_threshold=20, triceps_threshold=25)
    assert [(p.code, p.row, p.column) for p in ps] == [("time_not_increasing", 4, "time_s")]
    assert "row 3" in ps[0].message.lower()


def test_constant_task_within_episode_task_column_wins():
    hdr = H + ",task"
    data = canon(
        "0,30,10,20,20,25,vertical\n0.05,30,10,20,20,25,vertical\n0.1,30,10,20,20,25,horizontal\n",
        "0.15,30,10,20,20,25,\n",
        header=hdr,
    )
    r = parse(data, task="clinic-label")
    assert [(e.task, e.samples) for e in r.episodes] == [
        ("vertical", 2),
        ("horizontal", 1),
        ("clinic-label", 1),
    ]


def test_no_task_anywhere():
    assert codes(canon(body(3)), task=None) == ["missing_task"]
    assert codes(canon(body(3)), task="  ") == ["missing_task"]


def test_meta_thresholds_used_without_columns():
    r = parse(
        "time,angle,biceps,triceps\n0,30,10,20\n0.05,31,11,21\n",
        biceps_threshold=35,
        triceps_threshold=40,
    )
    assert (r.episodes[0].biceps_threshold, r.episodes[0].triceps_threshold) == (35.0, 40.0)


def test_meta_thresholds_out_of_range():
    ps = problems(
        "time,angle,biceps,triceps\n0,30,10,20\n", biceps_threshold=120, triceps_threshold=40
    )
    assert [(p.code, p.column) for p in ps] == [("out_of_range", "biceps_threshold")]


# ------------------------------------------------------------- gains


def test_gains_columns_and_warning():
    hdr = H + ",biceps_gain,triceps_gain"
    rows = "".join(
        f"{0.05 * i:.2f},30,10,20,20,25,{'5.0' if i < 3 else '8.0'},10.0\n" for i in range(6)
    )
    r = parse(canon(rows, header=hdr))
    assert [(e.biceps_gain, e.triceps_gain, e.samples) for e in r.episodes] == [
        (5.0, 10.0, 3),
        (8.0, 10.0, 3),
    ]
    assert any(w.code == "gains_differ" for w in r.warnings)


def test_same_gains_no_warning():
    r = parse((SAMPLES / "raw-stream-example.csv").read_bytes())
    assert not any(w.code == "gains_differ" for w in r.warnings)


def test_raw_gains_change_warns():
    from backend.ingest.writers import to_raw_log

    r0 = parse((SAMPLES / "canonical-example.csv").read_bytes())
    r0.episodes[0].biceps_gain, r0.episodes[0].triceps_gain = 5.0, 5.0
    r0.episodes[1].biceps_gain, r0.episodes[1].triceps_gain = 7.5, 5.0
    r = parse(to_raw_log(r0.episodes))
    assert [(e.biceps_gain, e.triceps_gain) for e in r.episodes] == [(5.0, 5.0), (7.5, 5.0)]
    assert any(w.code == "gains_differ" for w in r.warnings)


# ------------------------------------------------------------- warnings


def test_many_unmapped_columns_are_one_warning_naming_them():
    extra = [f"x{i}" for i in range(25)]
    hdr = H + "," + ",".join(extra)
    rows = "".join(f"{0.05 * i:.2f},30,10,20,20,25" + ",1" * 25 + "\n" for i in range(3))
    r = parse(canon(rows, header=hdr))
    assert not any(w.code == "unmapped_column" for w in r.warnings)
    (w,) = [w for w in r.warnings if w.code == "unmapped_columns"]
    assert w.row is None and w.column is None
    assert w.message == (
        "25 columns are not used (not known column names): "
        + ", ".join(repr(c) for c in extra[:20])
        + " and 5 more."
    )


def test_unmapped_column_warning_and_identifiers_dropped():
    hdr = H + ",serial,mac,notes"
    rows = "".join(
        f"{0.05 * i:.2f},30,10,20,20,25,MP2-00123,AA:BB:CC:DD:EE:FF,ok\n" for i in range(3)
    )
    r = parse(canon(rows, header=hdr))
    cols = {w.column for w in r.warnings if w.code == "unmapped_column"}
    assert cols == {"serial", "mac", "notes"}  # up to three: one warning each
    ep = r.episodes[0]
    assert set(vars(ep)) == {
        "task",
        "biceps_threshold",
        "triceps_threshold",
        "time_s",
        "angle_deg",
        "biceps_effort",
        "triceps_effort",
        "biceps_gain",
        "triceps_gain",
        "index",
        "id",
        "first_row",
        "flags",
        "channels",
    }
    assert ep.id is None and ep.channels == {}
    blob = repr(r)
    assert "MP2-00123" not in blob and "AA:BB" not in blob


def test_saturated_warning():
    rows = "".join(f"{0.05 * i:.2f},30,{100 if i in (2, 3) else 50},20,20,25\n" for i in range(6))
    r = parse(canon(rows))
    sat = [w for w in r.warnings if w.code == "saturated"]
    assert len(sat) == 1 and sat[0].column == "biceps_effort" and sat[0].row == 4
    assert "2 of 6" in sat[0].message


def test_short_episode_flag_and_min_episode_setting():
    r = parse(canon(body(30), body(80, th=(30, 25))))  # 1.45 s and 3.95 s
    assert [e.flags for e in r.episodes] == [["short"], []]
    assert [w.row for w in r.warnings if w.code == "short_episode"] == [2]
    r = parse(canon(body(30), body(80, th=(30, 25))), min_episode_s=1.0)
    assert [e.flags for e in r.episodes] == [[], []]


def test_sampling_rate_warning():
    r = parse(canon(body(60, dt=0.01)))  # 100 Hz
    ws = [w for w in r.warnings if w.code == "sampling_rate"]
    assert len(ws) == 1 and "100 Hz" in ws[0].message
    assert not any(w.code == "sampling_rate" for w in parse(canon(body(60, dt=0.049))).warnings)


def test_only_elbow_rows_used():
    data = "device_type,time,pose,Bi_cl_effort,Tr_op_effort,Bi_cl_E_T,Tr_op_E_T\nE,1,30,10,20,40,10\nH,1.01,300,abc,20,40,10\n E,1.05,31,10,20,40,10\n"
    r = parse(data)
    assert list(r.episodes[0].angle_deg) == [30, 31]


# ------------------------------------------------------------- error listing


def test_every_problem_listed_with_cap():
    n = 500
    rows = "".join(f"{0.05 * i:.2f},30,x,200,20,25\n" for i in range(n))
    ps = problems(canon(rows))
    by = {}
    for p in ps:
        by.setdefault((p.code, p.column), []).append(p)
    assert set(by) == {("not_numeric", "biceps_effort"), ("out_of_range", "triceps_effort")}
    for lst in by.values():
        assert len(lst) == CAP + 1
        assert [p.row for p in lst[:3]] == [2, 3, 4]
        assert lst[-1].row is None and f"{n - CAP} more" in lst[-1].message


def test_error_is_ingest_error_with_dicts():
    with pytest.raises(IngestError) as ei:
        ingest(b"", UploadMeta(task="x"))
    assert ei.value.problems[0].as_dict() == {
        "code": "empty_file",
        "message": ei.value.problems[0].message,
    }


def test_headerless_table_needs_a_header():
    ps = problems("0,30,10,20,20,25\n0.05,31,10,20,20,25\n")
    assert [(p.code, p.row) for p in ps] == [("missing_header", 1)]
    ps = problems("\n0;30;10;20;20;25\n")
    assert [(p.code, p.row) for p in ps] == [("missing_header", 2)]


def test_semicolon_file_with_decimal_commas():
    r = parse(H.replace(",", ";") + "\n0;30,5;10;20;20;25\n0,05;31,25;10;20;20;25\n")
    assert list(r.episodes[0].angle_deg) == [30.5, 31.25]
    assert list(r.episodes[0].time_s) == [0.0, 0.05]


def test_empty_task_cells_take_the_upload_task_without_splitting():
    hdr = H + ",task"
    rows = "0,30,10,20,20,25,vertical\n0.05,30,10,20,20,25,\n0.1,30,10,20,20,25,vertical\n"
    r = parse(canon(rows, header=hdr), task=" vertical ")
    assert [(e.task, e.samples) for e in r.episodes] == [("vertical", 3)]


def test_a_stray_carriage_return_in_a_quoted_header_is_a_validation_error():
    # Found by the ingestion fuzz test: the csv module raised instead of a 422.
    with pytest.raises(IngestError) as ei:
        ingest(b'time_s,"a",b\rc\n1,2,3', UploadMeta(task="vertical"))
    assert {p.code for p in ei.value.problems} == {"missing_column"}
