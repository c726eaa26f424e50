"""``exotune simulate --format annotated`` and ``exotune outcomes-check DIR``, in process."""

from __future__ import annotations

import json

import numpy as np
import pytest

from backend.cli import main
from backend.ingest import UploadMeta, ingest
from models.simulator import simulate_episodes
from models.stats import spearman


def run(capsys, *argv: str) -> tuple[int, str, str]:  # noqa: ANN001
    rc = main(list(argv))
    out = capsys.readouterr()
    return rc, out.out, out.err


@pytest.fixture
def annotated(cli_env, tmp_path, capsys):
    out = tmp_path / "lab"
    rc, _, err = run(
        capsys,
        *("simulate", "--out", str(out), "--task", "vertical", "--episodes", "1"),
        *("--duration", "8", "--seed", "5", "--profile", "noisy-sensor", "--format", "annotated"),
    )
    assert rc == 0, err
    return out


def test_the_annotated_layout_reimports_to_the_simulated_episodes_and_channels(annotated):
    path = annotated / "noisy-sensor-vertical-annotated.csv"
    head = path.read_text().splitlines()[:2]
    assert head[0] == "time,e_b,e_t,et_b,et_t,gb,gt,pose,daq_0,daq_1,intention,fighting"
    assert head[1].startswith("START,")
    back = ingest(path.read_bytes(), UploadMeta(task="vertical")).episodes
    sim = simulate_episodes(
        "vertical", [(e.biceps_threshold, e.triceps_threshold) for e in back],
        profile="noisy-sensor", episodes_per_pair=1, duration_s=8, seed=5, annotate=True,
    )  # fmt: skip
    assert len(back) == len(sim) == 49
    for a, b in zip(back, sim, strict=True):
        np.testing.assert_array_equal(a.biceps_effort, b.biceps_effort)
        np.testing.assert_array_equal(a.angle_deg, b.angle_deg)
        for name in ("daq_0", "daq_1", "intention", "fighting"):
            np.testing.assert_array_equal(a.channels[name], b.channels[name])


def test_outcomes_check_ranks_each_measure_against_the_annotations(annotated, capsys):
    rc, text, err = run(capsys, "outcomes-check", str(annotated), "--json")
    assert rc == 0, err
    res = json.loads(text)
    assert res["episodes"] == 49
    # the truth file is listed with why it is not a log, and left out
    files = {f["file"]: f for f in res["files"]}
    assert "time" in files["noisy-sensor-truth.json"]["problem"]
    assert files["noisy-sensor-vertical-annotated.csv"]["annotated"] == 49
    by = {m["metric"]: m for m in res["measures"]}
    assert "fighting_share" not in by  # the annotation itself is not a measure of it
    assert {"low_drive_motion", "unintended_motion", "interaction_force"} <= set(by)
    # the answer's rho is Spearman's of the episode values the upload code computes
    eps = ingest(
        (annotated / "noisy-sensor-vertical-annotated.csv").read_bytes(),
        UploadMeta(task="vertical"),
    ).episodes
    from backend.outcomes.store import compute

    low = [o.metrics["low_drive_motion"] for o in compute(eps)]
    share = [np.count_nonzero(np.nan_to_num(e.channels["fighting"]) > 0.5) / e.samples for e in eps]
    c = by["low_drive_motion"]["fighting"]
    assert c["n"] == 49 and c["rho"] == pytest.approx(spearman(np.array(low), np.array(share)))
    assert c["ci_low"] < c["rho"] < c["ci_high"]
    assert c["rho"] > 0.3  # it tracks the fighting the simulator annotated (0.47 at this seed)
    rc, table, _ = run(capsys, "outcomes-check", str(annotated))
    assert rc == 0 and "low_drive_motion" in table and "49 annotated episodes" in table


def test_outcomes_check_names_a_folder_without_annotated_logs(cli_env, tmp_path, capsys):
    rc, _, err = run(capsys, "outcomes-check", str(tmp_path / "missing"))
    assert rc != 0 and "no folder" in err
    plain = tmp_path / "plain"
    rc, _, err = run(
        capsys,
        *("simulate", "--out", str(plain), "--task", "vertical", "--episodes", "1"),
        *("--duration", "3", "--format", "canonical"),
    )
    assert rc == 0, err
    rc, _, err = run(capsys, "outcomes-check", str(plain))
    assert rc != 0 and "no annotated episodes" in err
    assert "typical-vertical-canonical.csv (49 episodes, none annotated)" in err
    empty = tmp_path / "empty"
    empty.mkdir()
    rc, _, err = run(capsys, "outcomes-check", str(empty))
    assert rc != 0 and "the folder is empty" in err
