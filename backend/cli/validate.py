"""``exotune validate``: the validation harness on simulated patients (``backend.validate``)."""

from __future__ import annotations

import argparse
import json
import sys

from backend.cli.common import CliError
from backend.validate import MQF_SETTINGS
from models.ground_truth import REPORT_SEED


def add_commands(sub: argparse._SubParsersAction) -> None:
    s = sub.add_parser(
        "validate",
        help="score the recommendations on simulated patients by their ground truth",
        description=(
            "Draws simulated patients, records them (the paper's grid, or round by round "
            "as the proposals say), sends the data through the real pipeline on a "
            "temporary database and prints normalised regret per method (0 = the best "
            "grid pair, 1 = the median pair). Never touches the clinic's database."
        ),
    )
    s.add_argument("--profiles", type=int, default=8, help="simulated patients (default 8)")
    s.add_argument(
        "--episodes", type=int, default=4, help="episodes per pair on the grid (default 4)"
    )
    s.add_argument("--design", choices=("grid", "adaptive"), default="grid")
    s.add_argument(
        "--budget", type=int, default=20, help="episodes to record per task, adaptive design"
    )
    s.add_argument("--per-round", type=int, default=4, help="proposals per round, adaptive")
    s.add_argument("--duration", type=float, default=40.0, help="seconds per episode")
    s.add_argument(
        "--seed",
        type=int,
        default=REPORT_SEED,
        help=f"population seed (default {REPORT_SEED}, the reporting population)",
    )
    s.add_argument(
        "--mqf",
        action="store_true",
        help="also train MQF per patient-task (two training jobs, 1-3 minutes together on "
        "this machine) and score its "
        "FQE pair, the paper reward's legacy pair and the closed-loop policy (grid design)",
    )
    s.add_argument(
        "--set",
        action="append",
        default=[],
        metavar="KEY=VALUE",
        help="training setting of the --mqf jobs (repeatable; default "
        + ", ".join(f"{k}={v}" for k, v in MQF_SETTINGS.items())
        + " on the shipped config; see exotune train --help)",
    )
    s.add_argument(
        "--noise-seed",
        type=int,
        default=0,
        help="the recordings' noise (0 to 99, default 0): another value records the same "
        "patients again, to see how much of a figure is one recording's noise",
    )
    s.add_argument(
        "--preferences",
        type=int,
        default=0,
        help="adaptive design: record that many of the simulated patient's choices between "
        "two recorded pairs (what the proposals ask to compare), spread over the rounds",
    )
    s.add_argument(
        "--annotate",
        action="store_true",
        help="the recordings carry a lab's annotations and pressure sensors (the "
        "simulator's), so the objective's sensor terms count",
    )
    s.add_argument(
        "--oracle",
        action="store_true",
        help="rank by each episode's true score (the simulator's, which no log shows) "
        "instead of the objective: the regret the recording design leaves with a perfect "
        "objective, the floor for the objective's",
    )
    s.add_argument("--json", action="store_true", help="print the whole result as JSON")
    s.set_defaults(func=cmd_validate)


def cmd_validate(args: argparse.Namespace) -> None:
    from backend import validate
    from models.config import ConfigError, parse_set_args

    def say(line: str) -> None:
        if not args.json:
            print(line, file=sys.stderr, flush=True)

    try:
        overrides = parse_set_args(args.set)
    except ConfigError as exc:
        raise CliError(f"--set {exc}") from exc
    try:
        result = validate.run(
            profiles=args.profiles,
            episodes=args.episodes,
            design=args.design,
            seed=args.seed,
            budget=args.budget,
            per_round=args.per_round,
            duration_s=args.duration,
            mqf=args.mqf,
            mqf_overrides=overrides,
            progress=say,
            noise_seed=args.noise_seed,
            preferences=args.preferences,
            annotate=args.annotate,
            oracle=args.oracle,
        )
    except ValueError as exc:
        raise CliError(str(exc)) from exc
    if args.json:
        print(json.dumps(result, indent=2, default=float))
    else:
        print(validate.render(result))
