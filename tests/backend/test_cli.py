"""``exotune simulate``, ``import``, ``demo``, ``train`` and ``recommend`` in process, on a fresh data dir."""

from __future__ import annotations

import json

import pytest

from backend.cli import main

#: A small network and few steps: the real trainer in a few seconds.
TINY = [
    f"--set={k}={v}"
    for k, v in {
        "hidden_width": 16,
        "hidden_layers": 1,
        "batch_size": 64,
        "n_action_samples": 32,
        "max_steps": 40,
        "eval_interval": 20,
        "log_interval": 10,
        "replicates": 1,
        "eval_max_states": 256,
    }.items()
]


def run(capsys, *argv: str) -> tuple[int, str, str]:  # noqa: ANN001
    rc = main(list(argv))
    out = capsys.readouterr()
    return rc, out.out, out.err


def _counts(settings) -> dict[str, int]:  # noqa: ANN001
    from sqlalchemy import func, select

    from backend.db import Database, EpisodeRow, PatientRow, SessionRow

    db = Database(settings.database_url)
    try:
        with db.session() as s:
            return {
                t.__tablename__ + "s": s.scalar(select(func.count()).select_from(t))
                for t in (PatientRow, SessionRow, EpisodeRow)
            }
    finally:
        db.dispose()


@pytest.fixture
def simulated(cli_env, tmp_path, capsys):
    out = tmp_path / "sim"
    rc, text, _ = run(
        capsys,
        *("simulate", "--out", str(out), "--task", "vertical", "--episodes", "1"),
        *("--duration", "3", "--seed", "3"),
    )
    assert rc == 0, text
    return out


def test_simulate_writes_every_format_and_the_truth_apart(simulated):
    names = sorted(p.name for p in simulated.iterdir())
    assert names == [
        "typical-truth.json",
        "typical-vertical-canonical.csv",
        "typical-vertical-model-data.csv",
        "typical-vertical-raw.log",
    ]
    truth = json.loads((simulated / "typical-truth.json").read_text())
    assert len(truth) == 49 and {"tracking_rmse_deg", "biceps_threshold"} <= set(truth[0])
    assert "tracking_rmse" not in (simulated / "typical-vertical-canonical.csv").read_text()


def test_simulate_chosen_pairs_writes_a_file_per_pair_that_imports(cli_env, tmp_path, capsys):
    """What a fitting round records: one file per proposed pair, of the chosen profile."""
    out = tmp_path / "round"
    rc, text, err = run(
        capsys,
        *("simulate", "--out", str(out), "--pairs", "36-10,37-19", "--episodes", "2"),
        *("--profile", "spastic", "--task", "vertical", "--format", "canonical"),
        *("--duration", "4"),
    )
    assert rc == 0, err
    files = sorted(p.name for p in out.glob("*.csv"))
    assert files == ["spastic-vertical-36-10-canonical.csv", "spastic-vertical-37-19-canonical.csv"]
    rc, text, err = run(capsys, "import", "P-ROUND", *(str(out / f) for f in files))
    assert rc == 0, err
    assert _counts(cli_env)["episodes"] == 4
    truth = json.loads((out / "spastic-truth.json").read_text())
    assert {(t["biceps_threshold"], t["triceps_threshold"]) for t in truth} == {(36, 10), (37, 19)}


@pytest.mark.parametrize("pairs", ["36-x", "36", "36-10-2", "120-10"])
def test_simulate_refuses_a_pair_it_cannot_read_saying_which(cli_env, tmp_path, capsys, pairs):
    rc, _, err = run(capsys, "simulate", "--out", str(tmp_path / "x"), "--pairs", pairs)
    assert rc != 0 and "--pairs" in err and not (tmp_path / "x").exists()


def test_simulate_help_lists_the_profiles(capsys):
    from models.simulator import PROFILES

    with pytest.raises(SystemExit):
        run(capsys, "simulate", "--help")
    text = capsys.readouterr().out
    for name in PROFILES:
        assert f"  {name} " in text


def test_import_stores_once_and_refuses_bad_files_naming_the_problem(
    cli_env, simulated, tmp_path, capsys
):
    canonical = simulated / "typical-vertical-canonical.csv"
    rc, out, _ = run(capsys, "import", "P-CLI", str(canonical))
    assert rc == 0
    assert "session 1 for P-CLI: 49 episodes, 49 threshold pairs, format canonical" in out
    assert _counts(cli_env) == {"patients": 1, "sessions": 1, "episodes": 49}

    rc, out, _ = run(capsys, "import", "P-CLI", str(canonical))
    assert rc == 0 and "duplicate of session 1; nothing stored" in out
    assert _counts(cli_env) == {"patients": 1, "sessions": 1, "episodes": 49}
    crlf = tmp_path / "crlf.csv"  # another file of the same recording
    crlf.write_bytes(canonical.read_bytes().replace(b"\n", b"\r\n"))
    rc, out, _ = run(capsys, "import", "P-CLI", str(crlf))
    assert "duplicate of session 1; nothing stored (the same recording in another file)" in out
    assert _counts(cli_env) == {"patients": 1, "sessions": 1, "episodes": 49}

    bad = tmp_path / "bad.csv"
    bad.write_text("a,b\n1,2\n")
    rc, out, err = run(capsys, "import", "P-NEW", str(bad), str(tmp_path / "missing.csv"))
    assert rc == 1
    assert "invalid, nothing stored" in err and "[missing_column]" in err and "column time_s" in err
    assert "missing.csv: no such file" in err and "2 of 2 files were not imported" in err
    # the new patient was not created either: the failed import left nothing behind
    assert _counts(cli_env) == {"patients": 1, "sessions": 1, "episodes": 49}

    raw = simulated / "typical-vertical-raw.log"
    rc, out, _ = run(capsys, "import", "P-CLI", str(raw), "--task", "vertical")
    assert rc == 0 and "format raw" in out
    assert _counts(cli_env)["sessions"] == 2


def test_import_on_bad_rows_skip(cli_env, tmp_path, capsys):
    head = "time_s,angle_deg,biceps_effort,triceps_effort,biceps_threshold,triceps_threshold\n"
    rows = [f"{0.05 * i:.2f},30,20,10,20,25" for i in range(200)]
    rows[50] = "2.50.328327314,30,20,10,20,25"
    f = tmp_path / "damaged.csv"
    f.write_text(head + "\n".join(rows) + "\n")
    rc, _, err = run(capsys, "import", "P-BAD", str(f), "--task", "vertical")
    assert rc == 1 and "[not_numeric]" in err and "row 52" in err.lower()
    assert _counts(cli_env)["sessions"] == 0
    rc, out, _ = run(
        capsys, "import", "P-BAD", str(f), "--task", "vertical", "--on-bad-rows", "skip"
    )
    assert rc == 0 and "session 1 for P-BAD" in out
    assert _counts(cli_env) == {"patients": 1, "sessions": 1, "episodes": 1}


def test_outcomes_asks_for_the_task_when_the_patient_has_several(
    cli_env, simulated, tmp_path, capsys
):
    rc, text, _ = run(
        capsys,
        *("simulate", "--out", str(tmp_path / "h"), "--task", "horizontal", "--episodes", "1"),
        *("--duration", "3", "--seed", "4"),
    )
    assert rc == 0, text
    for f in (
        simulated / "typical-vertical-canonical.csv",
        tmp_path / "h" / "typical-horizontal-canonical.csv",
    ):
        assert run(capsys, "import", "P-CLI", str(f))[0] == 0
    rc, _, err = run(capsys, "outcomes", "P-CLI")
    assert rc == 1
    assert "task is required: this patient has the tasks horizontal, vertical" in err
    rc, out, _ = run(capsys, "outcomes", "P-CLI", "--task", "horizontal")
    assert rc == 0 and "horizontal" in out


def test_train_in_the_foreground_then_saved_and_recommended(cli_env, simulated, capsys):
    assert run(capsys, "import", "P-CLI", str(simulated / "typical-vertical-canonical.csv"))[0] == 0

    rc, out, err = run(capsys, "train", "P-CLI", "--task", "vertical", "--json", *TINY)
    assert rc == 0, err
    [model] = json.loads(out)["models"]
    assert model["status"] == "succeeded" and model["training"]["steps"] == 40
    [rec] = model["recommendations"]
    assert rec["task"] == "vertical"
    assert 20 <= rec["biceps_threshold"] <= 50 and 20 <= rec["triceps_threshold"] <= 50
    assert rec["support"]["episodes_there"] == (0 if rec["support"]["never_recorded"] else 1)
    # foreground training stores nothing: the recommendation comes from the data, no model
    rc, out, err = run(capsys, "recommend", "P-CLI", "--json")
    assert rc == 0, err
    [before] = json.loads(out)["items"]
    assert before["model_id"] is None and before["estimator"] == "surrogate"
    assert before["confidence"] <= 0.6  # one episode per pair
    rc, _, err = run(capsys, "recommend", "NOBODY")
    assert rc == 1 and "no patient with code 'NOBODY'" in err

    rc, out, err = run(capsys, "train", "P-CLI", "--save", *TINY)
    assert rc == 0, err
    assert "== vertical model (model 1)" in out and "trained 40 steps" in out

    rc, out, _ = run(capsys, "recommend", "P-CLI", "--json")
    assert rc == 0
    [item] = json.loads(out)["items"]
    assert item["model_id"] == 1 and item["model_scope"] == "vertical" and item["stale"] is False
    assert set(item) >= set(rec) and item["definitions"]["confidence"]
    assert (item["biceps_threshold"], item["triceps_threshold"]) == (
        before["biceps_threshold"],
        before["triceps_threshold"],
    )  # the same data: the same answer, with or without a model
    rc, text, _ = run(capsys, "recommend", "P-CLI")
    assert rc == 0
    assert text.startswith(
        f"vertical: biceps {item['biceps_threshold']:g}, triceps {item['triceps_threshold']:g}"
    )
    assert "model 1 (vertical)" in text and "STALE" not in text


def test_train_refuses_what_cannot_succeed(cli_env, simulated, capsys):
    rc, _, err = run(capsys, "train", "NOBODY")
    assert rc == 1 and "no patient with code 'NOBODY'" in err
    assert run(capsys, "import", "P-CLI", str(simulated / "typical-vertical-canonical.csv"))[0] == 0
    rc, _, err = run(capsys, "train", "P-CLI", "--set", "gama=0.5")
    assert rc == 1 and "gama: unknown setting" in err
    rc, _, err = run(capsys, "train", "P-CLI", "--set", "gamma")
    assert rc == 1 and "--set gamma: expected key=value" in err
    rc, _, err = run(capsys, "train", "P-CLI", "--combined")
    assert rc == 1 and "a combined model needs two or more tasks" in err


@pytest.mark.slow
def test_demo_loads_once(cli_env, capsys):
    rc, out, _ = run(capsys, "demo")
    assert rc == 0 and "demo patient DEMO-001 created" in out
    counts = _counts(cli_env)
    assert counts == {"patients": 1, "sessions": 14, "episodes": 980}
    assert (cli_env.data_dir / "demo-truth.json").is_file()
    rc, out, _ = run(capsys, "demo")
    assert rc == 0 and "already present" in out and _counts(cli_env) == counts
