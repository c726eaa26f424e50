"""docker-compose.yml and Dockerfile, checked as files (Docker does not run here)."""

from __future__ import annotations

import re
import shlex
from pathlib import Path

import yaml

from backend.cli import build_parser

ROOT = Path(__file__).resolve().parent.parent


def _compose() -> dict:
    return yaml.safe_load((ROOT / "docker-compose.yml").read_text())


def test_compose_services_and_volumes():
    c = _compose()
    assert set(c["services"]) == {"api", "worker", "postgres", "redis"}
    named = set(c["volumes"])
    for svc in c["services"].values():
        for v in svc.get("volumes", []):
            assert v.split(":")[0] in named, f"{v} is not a named volume"
    assert c["services"]["postgres"]["image"].startswith("postgres:")
    assert c["services"]["redis"]["image"].startswith("redis:")


def test_compose_app_services_run_real_commands_against_postgres_and_redis():
    c = _compose()
    parser = build_parser()
    for name in ("api", "worker"):
        svc = c["services"][name]
        assert svc["build"] == "."
        cmd = svc["command"]
        assert cmd[0] == "exotune"
        sub = parser._subparsers._group_actions[0].choices  # noqa: SLF001
        assert cmd[1] in sub, f"{name}: exotune has no command {cmd[1]!r}"
        env = svc["environment"]
        assert env["EXOTUNE_DATABASE_URL"].startswith("postgresql+psycopg://")
        assert "@postgres:5432/" in env["EXOTUNE_DATABASE_URL"]
        assert env["EXOTUNE_BROKER_URL"].startswith("redis://redis:6379")
        assert set(svc["depends_on"]) == {"postgres", "redis"}
        assert all(d["condition"] == "service_healthy" for d in svc["depends_on"].values())
    assert "--host" in c["services"]["api"]["command"]
    assert (
        c["services"]["api"]["command"][c["services"]["api"]["command"].index("--host") + 1]
        == "0.0.0.0"
    )


def test_compose_env_names_are_real_settings():
    from backend.settings import Settings

    fields = {f"EXOTUNE_{n.upper()}" for n in Settings.model_fields}
    for name in ("api", "worker"):
        for key in _compose()["services"][name]["environment"]:
            assert key in fields, f"{key} is not a setting"


def test_dockerfile_installs_cpu_torch_pinned_like_the_package():
    text = (ROOT / "Dockerfile").read_text()
    assert text.startswith("# ") and "FROM python:3.11" in text
    pin = re.search(r'"torch==([\d.]+)"', (ROOT / "pyproject.toml").read_text()).group(1)
    runs = [line for line in text.splitlines() if line.startswith("RUN ")]
    torch_run = next(r for r in runs if "torch" in r)
    assert f"torch=={pin}" in torch_run and "/whl/cpu" in torch_run
    assert runs.index(torch_run) < next(i for i, r in enumerate(runs) if "pip install -e ." in r)
    for path in re.findall(r"^COPY (\S+) ", text, flags=re.M):
        assert (ROOT / path).exists(), f"Dockerfile copies missing {path}"
    cmd = re.search(r"^CMD (.+)$", text, flags=re.M).group(1)
    assert shlex.split(cmd.replace('"', "").strip("[]").replace(",", " "))[:2] == [
        "exotune",
        "serve",
    ]
