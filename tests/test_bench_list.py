"""``make bench`` (``bench/run_all.py``) runs every benchmark under bench/ but those it
leaves out with a reason: a new script is put in one list or the other."""

from __future__ import annotations

from pathlib import Path

from bench import run_all

BENCH = Path(__file__).resolve().parents[1] / "bench"
#: modules under bench/ that are not scripts: the package and its shared helpers
NOT_SCRIPTS = {"__init__.py", "common.py", "run_all.py"}


def test_every_script_under_bench_is_run_or_left_out_with_a_reason():
    scripts = {p.name for p in BENCH.glob("*.py")} - NOT_SCRIPTS
    listed = set(run_all.SCRIPTS) | set(run_all.LEFT_OUT)
    assert sorted(scripts - listed) == []  # a script in neither list
    assert sorted(listed - scripts) == []  # a list naming a script that is gone
    assert not set(run_all.SCRIPTS) & set(run_all.LEFT_OUT)
    assert len(run_all.SCRIPTS) == len(set(run_all.SCRIPTS))
    assert all(reason.strip() for reason in run_all.LEFT_OUT.values())


def test_the_left_out_scripts_are_named_in_the_docstring():
    doc = run_all.__doc__ or ""
    assert all(f"``{name}``" in doc for name in run_all.LEFT_OUT)
