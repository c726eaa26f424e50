"""``exotune propose``: the same answer as the API, in words or JSON."""

from __future__ import annotations

import json

from tests.backend.test_cli import run, simulated  # noqa: F401 - simulated is a fixture


def test_propose_from_nothing_then_from_the_grid(cli_env, simulated, capsys):  # noqa: F811
    rc, _, err = run(capsys, "propose", "P-CLI", "--task", "vertical")
    assert rc == 1 and "no patient with code 'P-CLI'" in err
    assert run(capsys, "import", "P-CLI", str(simulated / "typical-vertical-canonical.csv"))[0] == 0

    # a task with no sessions yet: a space-filling start
    rc, out, err = run(capsys, "propose", "P-CLI", "--task", "horizontal", "--count", "3", "--json")
    assert rc == 0, err
    start = json.loads(out)
    assert start["method"] == "space-filling start" and len(start["proposals"]) == 3
    assert start["best_so_far"] is None and start["episodes_recorded"] == 0

    rc, out, err = run(
        capsys, "propose", "P-CLI", "--task", "vertical", "--count", "2", "--bounds", "20-50,20-50"
    )
    assert rc == 0, err
    lines = out.splitlines()
    assert lines[0] == (
        "P-CLI vertical: 49 episodes recorded; thresholds biceps 20-50, triceps 20-50 (request)"
    )
    assert lines[1].startswith("best so far: biceps ") and "95% " in lines[1]
    rc, js, _ = run(
        capsys,
        "propose",
        "P-CLI",
        "--task",
        "vertical",
        "--count",
        "2",
        "--bounds",
        "20-50,20-50",
        "--json",
    )
    answer = json.loads(js)
    best = answer["best_so_far"]
    assert f"biceps {best['biceps_threshold']} / triceps {best['triceps_threshold']}" in lines[1]
    numbered = [ln for ln in lines if ln.startswith(("  1. ", "  2. "))]
    assert [ln.split(":")[0].strip() for ln in numbered] == [
        f"{i}. biceps {p['biceps_threshold']} / triceps {p['triceps_threshold']}"
        for i, p in enumerate(answer["proposals"], 1)
    ]
    assert all(20 <= p["biceps_threshold"] <= 50 for p in answer["proposals"])


def test_propose_refuses_bad_arguments(cli_env, simulated, capsys):  # noqa: F811
    assert run(capsys, "import", "P-CLI", str(simulated / "typical-vertical-canonical.csv"))[0] == 0
    rc, _, err = run(capsys, "propose", "P-CLI", "--task", "vertical", "--count", "11")
    assert rc == 1 and "--count must be 1..10, got 11" in err
    rc, _, err = run(capsys, "propose", "P-CLI", "--task", "vertical", "--bounds", "20,50")
    assert rc == 1 and "--bounds must look like 20-50,20-50" in err
    rc, _, err = run(capsys, "propose", "P-CLI", "--task", "vertical", "--bounds", "50-20,20-50")
    assert rc == 1 and "bounds for biceps: lo must be below hi, got [50, 20]" in err
    rc, _, err = run(capsys, "propose", "P-CLI", "--task", " ")
    assert rc == 1 and "--task: the task label must not be blank" in err
    rc, _, err = run(capsys, "propose", "P-CLI", "--task", "=cmd")
    assert rc == 1 and "--task: a task label must not begin with '='" in err
