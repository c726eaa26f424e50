"""Writes the malformed-file corpus (run once; the files are committed).

.venv/bin/python tests/backend/ingest/_make_corpus.py
"""

from pathlib import Path

HERE = Path(__file__).parent / "corpus"
H = "time_s,angle_deg,biceps_effort,triceps_effort,biceps_threshold,triceps_threshold\n"


def rows(n, start=0.0, th=(20, 25)):
    return "".join(
        f"{start + 0.05 * i:.2f},{30 + i},{10 + i},{20 + i},{th[0]},{th[1]}\n" for i in range(n)
    )


def good(n=6):
    return H + rows(n)


def replace_line(text, line_no, new):
    lines = text.split("\n")
    lines[line_no - 1] = new
    return "\n".join(lines)


FILES: dict[str, bytes | str] = {
    "empty.csv": b"",
    "whitespace_only.csv": "\n\n   \r\n\t\n",
    "header_only.csv": H,
    "header_then_blank_lines.csv": H + "\n\n\r\n",
    "binary_png.csv": b"\x89PNG\r\n\x1a\n\x00\x00\x00\rIHDR\x00\x00\x00\x10" + bytes(range(256)),
    "latin1_text.csv": (
        H.rstrip("\n")
        + ",task\n"
        + "0.00,30,10,20,20,25,vertical\n"
        + "0.05,31,10,20,20,25,fl\xe9xion\n"
    ).encode("latin-1"),
    "cr_line_endings.csv": good().replace("\n", "\r"),
    "nul_inside_line.csv": (H + "0.00,30,10,20,20,25\n0.05,3\x001,10,20,20,25\n").encode(),
    "missing_angle.csv": "time_s,biceps_effort,triceps_effort\n0,10,20\n0.05,11,21\n",
    "missing_three.csv": "time,notes\n0,a\n0.05,b\n",
    "duplicate_name.csv": "time_s,angle_deg,biceps_effort,triceps_effort,angle_deg\n0,30,10,20,30\n",
    "pose_and_joint_position.csv": (
        "device_type,time,pose,Bi_cl_effort,Tr_op_effort,joint_position,Bi_cl_E_T,Tr_op_E_T\n"
        "E,10.0,30,10,20,30,40,10\nE,10.05,31,10,20,31,40,10\n"
    ),
    "non_numeric_effort.csv": replace_line(good(), 3, "0.05,31,abc,21,20,25"),
    "nan_angle.csv": replace_line(good(), 4, "0.10,NaN,12,22,20,25"),
    "inf_triceps.csv": replace_line(good(), 5, "0.15,33,13,inf,20,25"),
    "effort_over_100.csv": replace_line(good(), 3, "0.05,31,130,21,20,25"),
    "effort_negative.csv": replace_line(good(), 6, "0.25,35,15,-1,20,25"),
    "angle_over_140.csv": replace_line(
        replace_line(good(), 2, "0.00,139,10,20,20,25"), 4, "0.10,141,12,22,20,25"
    ),
    "angle_below_minus_5.csv": replace_line(
        replace_line(good(), 2, "0.00,-4,10,20,20,25"), 3, "0.05,-6,11,21,20,25"
    ),
    "threshold_over_100.csv": H + rows(3) + rows(3, 0.15, th=(120, 25)),
    "episode_time_backwards.csv": (
        "time_s,angle_deg,biceps_effort,triceps_effort,episode\n"
        "0.00,30,10,20,1\n0.05,31,10,20,1\n0.10,32,10,20,1\n0.07,33,10,20,1\n0.15,34,10,20,1\n"
        "0.00,30,10,20,2\n0.05,31,10,20,2\n"
    ),
    "repeated_time.csv": replace_line(good(), 5, "0.10,33,13,23,20,25"),
    "too_many_fields.csv": replace_line(good(), 4, "0.10,32,12,22,20,25,99"),
    "too_few_fields.csv": replace_line(good(), 3, "0.05,31,11,21"),
    "no_thresholds.csv": "time_s,angle_deg,biceps_effort,triceps_effort\n0,30,10,20\n0.05,31,11,21\n",
    "only_biceps_threshold.csv": "time_s,angle_deg,biceps_effort,triceps_effort,biceps_threshold\n0,30,10,20,20\n",
    "empty_cell.csv": replace_line(good(), 4, "0.10,,12,22,20,25"),
    "task_cell_empty.csv": (
        H.rstrip("\n") + ",task\n" + "0.00,30,10,20,20,25,vertical\n0.05,31,10,20,20,25,\n"
    ),
    "several_problems.csv": replace_line(
        replace_line(replace_line(good(8), 3, "0.05,31,x,21,20,25"), 5, "0.15,33,13,101,20,25"),
        7,
        "0.25,35,15",
    ),
    "raw_no_parameter_line.csv": "10.0 10.0\nE,907.55,26,43,26,43,57,139,0\nE,907.60,18,25,18,25,32,141,0\n",
    "raw_parameter_line_14_fields.csv": (
        "10.0 10.0\n3, 100.00, 100.00, 30, 25, 60, 1.67, 20, 1, 0, 0, 1, 10, 1000\n"
        "E,907.55,26,43,26,43,57,139,0\n"
    ),
    "raw_short_data_row.csv": (
        "3, 100.00, 100.00, 30, 25, 60, 1.67, 20, 1, 0, 0, 1, 10, 1000, 50\n"
        "E,907.55,26,43,26,43,57,139,0\nE,907.60,18,25\nE,907.65,18,25,18,25,32,141,0\n"
    ),
    "raw_garbage_line.csv": (
        "3, 100.00, 100.00, 30, 25, 60, 1.67, 20, 1, 0, 0, 1, 10, 1000, 50\n"
        "E,907.55,26,43,26,43,57,139,0\nhello world\nE,907.65,18,25,18,25,32,141,0\n"
    ),
    "raw_threshold_over_100.csv": (
        "3, 100.00, 100.00, 130, 25, 60, 1.67, 20, 1, 0, 0, 1, 10, 1000, 50\n"
        "E,907.55,26,43,26,43,57,139,0\n"
    ),
    "raw_non_numeric_position.csv": (
        "3, 100.00, 100.00, 30, 25, 60, 1.67, 20, 1, 0, 0, 1, 10, 1000, 50\n"
        "E,907.55,26,43,26,43,57,139,0\nE,907.60,18,25,18,25,up,141,0\n"
    ),
    "raw_only_settings.csv": "10.0 10.0\n3, 100.00, 100.00, 30, 25, 60, 1.67, 20, 1, 0, 0, 1, 10, 1000, 50\n",
    "model_data_no_elbow_rows.csv": (
        "device_type,time,pose,Bi_cl_effort,Tr_op_effort,Bi_cl_E_T,Tr_op_E_T\n"
        "H,1.0,30,10,20,40,10\nH,1.05,31,10,20,40,10\n"
    ),
    "headerless_numbers.csv": "0.00,30,10,20,20,25\n0.05,31,10,20,20,25\n",
    "unbalanced_quote.csv": H + '0.00,30,"10,20,20,25\n0.05,31,10,20,20,25\n0.10,31,10,20,20,25\n',
}

if __name__ == "__main__":
    HERE.mkdir(exist_ok=True)
    for name, content in FILES.items():
        data = content.encode("utf-8") if isinstance(content, str) else content
        (HERE / name).write_bytes(data)
    print(f"wrote {len(FILES)} files to {HERE}")
