"""The format examples (``samples/``, copies of docs/design/samples/)."""

import numpy as np

from .conftest import SAMPLES, parse


def _check_common(r):
    for ep in r.episodes:
        assert ep.time_s[0] == 0.0
        assert np.all(np.diff(ep.time_s) > 0)
        for a in (ep.time_s, ep.angle_deg, ep.biceps_effort, ep.triceps_effort):
            assert a.dtype == np.float64 and a.shape == ep.time_s.shape


def test_canonical_example():
    r = parse((SAMPLES / "canonical-example.csv").read_bytes())
    assert r.format == "canonical"
    assert [(e.biceps_threshold, e.triceps_threshold, e.samples) for e in r.episodes] == [
        (20.0, 25.0, 5),
        (25.0, 25.0, 5),
    ]
    assert [e.first_row for e in r.episodes] == [2, 7]
    assert list(r.episodes[1].angle_deg) == [35, 36, 37, 38, 39]
    assert all(e.task == "vertical" for e in r.episodes)
    assert all("short" in e.flags for e in r.episodes)  # 0.2 s < 2 s
    _check_common(r)


def test_model_data_example():
    data = (SAMPLES / "model-data-example.csv").read_bytes()
    r = parse(data)
    assert r.format == "model-data"
    assert [(e.biceps_threshold, e.triceps_threshold, e.samples) for e in r.episodes] == [
        (40.0, 10.0, 6),
        (40.0, 15.0, 6),
    ]
    # the thresholds change at the 7th data row (file line 8)
    assert [e.first_row for e in r.episodes] == [2, 8]
    first = r.episodes[0]
    assert list(first.angle_deg[:3]) == [30.0, 27.0, 31.0]  # pose, not pose_H (83)
    assert list(first.biceps_effort[:3]) == [17.0, 12.0, 28.0]
    assert list(first.triceps_effort[:3]) == [39.0, 50.0, 34.0]
    np.testing.assert_allclose(first.time_s[:2], [0.0, 0.0491], atol=1e-9)
    assert any(w.code == "hand_columns_ignored" for w in r.warnings)
    # the ten unused IMU columns: one warning naming them, none of the hand's
    (unused,) = [w for w in r.warnings if w.code == "unmapped_columns"]
    assert unused.message.startswith("10 columns are not used")
    assert "'accl_x_E'" in unused.message and "_H'" not in unused.message
    assert not any(w.code == "unmapped_column" for w in r.warnings)
    _check_common(r)


def test_raw_stream_example():
    data = (SAMPLES / "raw-stream-example.csv").read_bytes()
    assert b"\x00H" in data
    r = parse(data)
    assert r.format == "raw"
    assert [(e.biceps_threshold, e.triceps_threshold, e.samples) for e in r.episodes] == [
        (30.0, 25.0, 6),
        (35.0, 25.0, 4),
    ]
    e0 = r.episodes[0]
    # data row: device_type,time,tricep_emg,bicep_emg,tricep_effort,bicep_effort,joint_position,...
    assert list(e0.angle_deg) == [57, 32, 44, 31, 58, 23]  # hand rows (position 80) ignored
    assert list(e0.biceps_effort[:2]) == [43, 25]
    assert list(e0.triceps_effort[:2]) == [26, 18]
    assert (e0.biceps_gain, e0.triceps_gain) == (10.0, 10.0)
    assert [e.first_row for e in r.episodes] == [3, 12]
    _check_common(r)


def test_sha256_and_size_of_uploaded_bytes():
    import hashlib

    data = (SAMPLES / "raw-stream-example.csv").read_bytes()
    r = parse(data)
    assert r.size == len(data)
    assert r.sha256 == hashlib.sha256(data).hexdigest()
