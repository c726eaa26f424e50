"""``exotune train --background``: jobs queued for a real worker process and followed to the end."""

from __future__ import annotations

import json

import pytest

from backend.cli import main
from tests.backend.training.conftest import TINY, base_env, spawn

pytestmark = pytest.mark.slow


def test_train_background_queues_for_the_worker_and_follows_it(tmp_path, monkeypatch, capsys):
    from backend.ingest.writers import to_canonical_csv
    from backend.settings import get_settings
    from models.simulator import simulate_episodes

    data_dir = tmp_path / "data"
    env = base_env(data_dir)
    for key, value in env.items():
        if key.startswith("EXOTUNE_"):
            monkeypatch.setenv(key, value)
    get_settings.cache_clear()
    try:
        eps = simulate_episodes(
            ["vertical"], [(20, 25), (30, 35)], episodes_per_pair=3, duration_s=6.0
        )
        session_file = tmp_path / "vertical.csv"
        session_file.write_bytes(to_canonical_csv(eps))
        assert main(["import", "P-BG", str(session_file)]) == 0
        capsys.readouterr()
        sets = [f"--set={k}={v}" for k, v in TINY.items()]
        with spawn(["worker"], env, tmp_path / "worker.log"):
            rc = main(["train", "P-BG", "--background", "--json", *sets])
        out = capsys.readouterr()
        assert rc == 0, out.err + (tmp_path / "worker.log").read_text()[-3000:]
        [model] = json.loads(out.out)["models"]
        assert model["status"] == "succeeded" and model["job_id"] == 1 and model["model_id"] == 1
        assert model["training"]["steps"] == TINY["max_steps"]
        [rec] = model["recommendations"]
        assert rec["task"] == "vertical" and 20 <= rec["biceps_threshold"] <= 30

        assert main(["recommend", "P-BG", "--json"]) == 0
        [item] = json.loads(capsys.readouterr().out)["items"]
        assert item["model_id"] == 1 and not item["stale"]
        assert (item["biceps_threshold"], item["triceps_threshold"]) == (
            rec["biceps_threshold"],
            rec["triceps_threshold"],
        )
    finally:
        get_settings.cache_clear()
