"""Run every benchmark in turn (what ``make bench`` does); each prints its own markdown table.

The numbers recorded in docs/benchmarks.md come from these scripts; copy a
run's tables there together with the command and the machine line.

``SCRIPTS`` run with their defaults, each setting up what it measures itself (simulated
files, a temporary database, a server on a loopback port).  Left out (``LEFT_OUT``, each
with its reason; run them by hand):

- ``bench_proposals_load.py``: uploads about 20,000 simulated episodes first (minutes of
  setup before the first request), and is meant to compare two source trees;
- ``bench_report_fonts.py``: a before/after comparison against one past revision's
  report code (``--before``), read from the git history;
- ``backend_refactor_check.py``, ``models_refactor_check.py``: before/after checks of a
  refactor (the same answers, bit for bit), run in an old checkout and this one;
- ``choose_objective.py``, ``validate_outcomes.py``, ``closed_loop_policy.py``: studies on
  simulated populations (they choose or validate settings: tens of minutes), not timings;
- ``bench_guard.py``, ``choose_preference_sd.py``, ``validate_unintended.py``,
  ``truth_components.py``, ``objective_floor.py``, ``confidence_check.py``,
  ``undriven_steps.py``: studies too;
  ``annotated_population.py`` writes the annotated population ``exotune outcomes-check`` reads;
- ``dashboard_ab.py``, ``bench_report_ab.py``: compare two source trees, alternated;
- ``plot_adaptive.py``: draws a figure from ``exotune validate --json`` output;
  ``fitting_screenshots.py`` makes the fitting view's screenshots.

``tests/test_bench_list.py`` keeps the two lists complete: every script under bench/ is
in one of them.
"""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

HERE = Path(__file__).resolve().parent
SCRIPTS = [
    "bench_ingest.py",
    "bench_recording_digest.py",
    "bench_outcomes.py",
    "bench_outcomes_store.py",
    "bench_serve.py",
    "bench_upload_stages.py",
    "bench_limits.py",
    "bench_json_memory.py",
    "bench_patient_codes.py",
    "bench_mqf.py",
    "bench_train_limits.py",
    "bench_surrogate_fit.py",
    "bench_proposals.py",
    "bench_dashboard.py",
    "bench_report.py",
    "bench_rounds.py",
    "bench_guard_train.py",
]
#: scripts under bench/ that ``make bench`` does not run, and why (the docstring, above)
LEFT_OUT = {
    "bench_proposals_load.py": "about 20,000 episodes uploaded first; compares two trees",
    "bench_report_fonts.py": "a comparison against one past revision's report code",
    "backend_refactor_check.py": "a before/after check of a refactor, in two checkouts",
    "models_refactor_check.py": "a before/after check of a refactor, in two checkouts",
    "choose_objective.py": "a study on a simulated population that chooses settings",
    "validate_outcomes.py": "a study on a simulated population, not a timing",
    "closed_loop_policy.py": "a study on a simulated population, not a timing",
    "plot_adaptive.py": "draws a figure from exotune validate --json output",
    "bench_guard.py": "a study of the guard on simulated populations, not a timing",
    "choose_preference_sd.py": "a study on a simulated population that chooses settings",
    "validate_unintended.py": "a study on simulated populations that validates measures",
    "annotated_population.py": "writes a simulated annotated population for outcomes-check",
    "dashboard_ab.py": "compares the task view of two source trees, load by load",
    "bench_report_ab.py": "compares the report of two source trees, call by call",
    "fitting_screenshots.py": "makes docs/screenshots' fitting views, not a timing",
    "truth_components.py": "a study of the simulator's truth and the measures, not a timing",
    "objective_floor.py": "a study of the regret the recording noise leaves, not a timing",
    "confidence_check.py": "a study of the card's confidence on a simulated population",
    "undriven_steps.py": "a study of a learned measure on a simulated population",
}


def main() -> int:
    failed = []
    for name in SCRIPTS:
        print(f"\n## {name}\n", flush=True)
        if subprocess.call([sys.executable, str(HERE / name)], cwd=HERE.parent) != 0:
            failed.append(name)
    if failed:
        print(f"failed: {', '.join(failed)}", file=sys.stderr)
    return 1 if failed else 0


if __name__ == "__main__":
    sys.exit(main())
