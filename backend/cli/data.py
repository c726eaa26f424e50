"""Data commands: ``demo``, ``simulate``, ``import``, ``outcomes``, ``db upgrade``, ``db copy``."""

from __future__ import annotations

import argparse
import hashlib
import json
import sys
from pathlib import Path

from backend.cli.common import (
    CliError,
    database,
    progress,
    refresh_outcomes,
    run,
    settings,
    where,
)


def cmd_demo(args: argparse.Namespace) -> None:
    from backend.demo import DEMO_CODE, seed_demo

    conf, db = database()
    created = seed_demo(db, conf.data_dir, progress=progress("loading demo patient"))
    print(f"demo patient {DEMO_CODE} {'created' if created else 'already present'}")


def cmd_simulate(args: argparse.Namespace) -> None:
    from backend.demo import ANNOTATED_FORMAT, FORMATS, pair_files, truth_summary, write_format
    from models.simulator import PROFILES, paper_grid, simulate_episodes

    if args.profile not in PROFILES:
        raise CliError(
            f"unknown profile {args.profile!r}; choose one of {', '.join(sorted(PROFILES))}"
        )
    out = Path(args.out)
    tasks = args.task or ["vertical", "horizontal"]
    formats = FORMATS if args.format == "all" else (args.format,)
    annotate = args.annotate or args.format == ANNOTATED_FORMAT
    chosen = parse_pairs(args.pairs) if args.pairs else None
    pairs = chosen or paper_grid()
    if args.episodes < 1:
        raise CliError(f"--episodes must be at least 1, got {args.episodes}")
    out.mkdir(parents=True, exist_ok=True)
    episodes = simulate_episodes(
        tasks,
        pairs,
        profile=args.profile,
        episodes_per_pair=args.episodes,
        duration_s=args.duration,
        seed=args.seed,
        annotate=annotate,
    )
    for fmt in formats:
        ext = "log" if fmt == "raw" else "csv"
        for task in tasks:
            if chosen:  # one file per pair, as a fitting round records them
                files = pair_files(
                    episodes, chosen, task=task, fmt=fmt, prefix=args.profile, seed=args.seed
                )
            else:
                eps = [e for e in episodes if e.task == task]
                name = f"{args.profile}-{task}-{fmt}.{ext}"
                files = [(name, write_format(eps, fmt, seed=args.seed), len(eps))]
            for name, data, n in files:
                path = out / name
                path.write_bytes(data)
                print(f"{path}  ({n} episodes)")
    (out / f"{args.profile}-truth.json").write_text(json.dumps(truth_summary(episodes), indent=1))
    print(f"{out / f'{args.profile}-truth.json'}  (ground truth, not for upload)")


def cmd_outcomes_check(args: argparse.Namespace) -> None:
    from backend.outcomes_check import check_folder

    min_s = settings().min_episode_s
    res = run(lambda: check_folder(Path(args.dir), min_episode_s=min_s))
    if args.json:
        print(json.dumps(res, indent=1))
        return
    for f in res["files"]:
        what = f.get("problem") or f"{f['episodes']} episodes, {f['annotated']} annotated"
        print(f"{f['file']}: {what}")
    fs, ia = res["fighting_share"], res["intention_agreement"]
    print(
        f"{res['episodes']} annotated episodes; fighting share mean {_num(fs['mean'])} "
        f"({_num(fs['min'])}-{_num(fs['max'])}), intention agreement mean {_num(ia['mean'])}"
    )
    print("Spearman per episode, 95% interval (Fisher z), episodes:")
    print(f"{'measure':24} {'with fighting share':>28} {'with intention agreement':>28}")
    for m in res["measures"]:
        cells = []
        for key in ("fighting", "intention_agreement"):
            c = m[key]
            cells.append(
                f"{_num(c['rho'])} ({_num(c['ci_low'])} to {_num(c['ci_high'])}) n={c['n']}"
            )
        print(f"{m['metric']:24} {cells[0]:>28} {cells[1]:>28}")


def _num(x: float | None) -> str:
    return "-" if x is None else f"{x:.2f}"


def parse_pairs(text: str) -> list[tuple[float, float]]:
    """``"36-10,37-19"`` as ``[(36, 10), (37, 19)]`` (biceps-triceps, device units 0..100)."""
    pairs: list[tuple[float, float]] = []
    for item in text.split(","):
        parts = item.strip().split("-")
        try:
            b, t = (float(x) for x in parts)
        except ValueError:
            raise CliError(
                f"--pairs: {item.strip()!r} is not BICEPS-TRICEPS (e.g. 36-10,37-19)"
            ) from None
        if not (0 <= b <= 100 and 0 <= t <= 100):
            raise CliError(f"--pairs: {item.strip()!r} lies outside the device's 0..100")
        if (b, t) not in pairs:
            pairs.append((b, t))
    return pairs


def profiles_help() -> str:
    """The simulated patients' profiles, each with its description, for ``simulate --help``."""
    import textwrap

    from models.simulator import PROFILES

    return "profiles (--profile):\n" + "\n".join(
        textwrap.fill(
            p.description, width=88, initial_indent=f"  {name:<16} ", subsequent_indent=" " * 19
        )
        for name, p in PROFILES.items()
    )


def cmd_import(args: argparse.Namespace) -> None:
    from backend import patients, sessions
    from backend.ingest import IngestError, UploadMeta
    from backend.labels import check_code, check_task

    try:
        args.code = check_code(args.code)  # stripped, in NFC
        if args.task is not None:
            check_task(args.task)
    except ValueError as exc:
        raise CliError(str(exc)) from exc
    conf, db = database()
    failed = 0
    for name in args.files:
        path = Path(name)
        if not path.is_file():
            print(f"{name}: no such file", file=sys.stderr)
            failed += 1
            continue
        data = path.read_bytes()
        if len(data) > conf.max_upload_bytes:
            print(f"{name}: larger than the limit of {conf.max_upload_mb:g} MB", file=sys.stderr)
            failed += 1
            continue
        meta = UploadMeta.given(args, min_episode_s=conf.min_episode_s)
        try:
            with db.session() as s:
                patient = run(lambda: patients.get_patient_by_code(args.code, db=s)) or run(
                    lambda: patients.create_patient(args.code, db=s)
                )
                sess, duplicate = sessions.import_session(patient, path.name, data, meta, db=s)
                if duplicate:
                    again = (
                        ""
                        if sess.sha256 == hashlib.sha256(data).hexdigest()
                        else (" (the same recording in another file)")
                    )
                    print(f"{name}: duplicate of session {sess.id}; nothing stored{again}")
                    continue
                pairs = {(e.biceps_threshold, e.triceps_threshold) for e in sess.episodes}
                print(
                    f"{name}: session {sess.id} for {args.code}: {len(sess.episodes)} episodes, "
                    f"{len(pairs)} threshold pairs, format {sess.format}"
                )
                warnings = list(sess.warnings)
        except IngestError as exc:
            failed += 1
            print(f"{name}: invalid, nothing stored:", file=sys.stderr)
            for p in exc.problems:
                print(f"  - [{p.code}] {p.message}{where(p.row, p.column)}", file=sys.stderr)
            continue
        for w in warnings:
            print(f"  warning [{w['code']}] {w['message']}", file=sys.stderr)
    if failed:
        raise CliError(f"{failed} of {len(args.files)} files were not imported")


def _fmt(v: float | None) -> str:
    return "-" if v is None else f"{v:.3g}"


def outcome_lines(answer: dict) -> list[str]:
    """The outcomes answer as text: per pair, its objective score and each metric's mean
    and 95% interval."""
    units = {m["name"]: m["unit"] for m in answer["metrics"]}
    lines = [f"task {answer['task']}: {len(answer['pairs'])} pairs"]
    for p in answer["pairs"]:
        gains = ""
        if p["biceps_gain"] is not None or p["triceps_gain"] is not None:
            gains = f", gains {_fmt(p['biceps_gain'])}/{_fmt(p['triceps_gain'])}"
        rating = p["rating"]
        rated = f", rating {rating['mean']:.1f} ({rating['count']})" if rating["count"] else ""
        lines.append(
            f"{p['biceps_threshold']:g}/{p['triceps_threshold']:g}{gains}: "
            f"{p['episodes']} episodes{rated}"
        )
        for name, m in [("score", p.get("score")), *p["metrics"].items()]:
            if m is None:
                continue
            ci = f" [{_fmt(m['ci_low'])}, {_fmt(m['ci_high'])}]" if m["ci_low"] is not None else ""
            lines.append(f"   {name:22} {_fmt(m['mean']):>8}{ci} {units.get(name, '')}")
    return lines


def cmd_outcomes(args: argparse.Namespace) -> None:
    from backend import sessions
    from backend.cli.common import patient, run
    from backend.recommendations.answer import outcomes_with_scores

    _conf, db = database()
    with db.session() as s:
        p = patient(args.code, db=s)
        task = run(lambda: sessions.resolve_task(p, args.task, db=s))
        answer = outcomes_with_scores(p, task, db=s)
    if args.json:
        print(json.dumps(answer, indent=1))
        return
    for line in outcome_lines(answer):
        print(line)


def cmd_db_upgrade(args: argparse.Namespace) -> None:
    from backend import migrate

    conf = settings()
    conf.ensure_data_dir()
    migrate.upgrade(conf.database_url)
    from backend.db import Database

    db = Database(conf.database_url)
    try:
        refresh_outcomes(db)
    finally:
        db.dispose()
    print(f"database at revision {migrate.current(conf.database_url)}")


def cmd_db_copy(args: argparse.Namespace) -> None:
    from backend.dbcopy import CopyError, copy_database

    conf = settings()
    try:
        counts = copy_database(conf.database_url, args.to, progress=lambda t, d, n: None)
    except CopyError as exc:
        raise CliError(str(exc)) from exc
    for table, n in counts.items():
        print(f"{table:20} {n:>8} rows copied and verified")


def add_commands(sub: argparse._SubParsersAction) -> None:
    s = sub.add_parser("demo", help="load the demo patient DEMO-001")
    s.set_defaults(func=cmd_demo)

    s = sub.add_parser(
        "simulate",
        help="write simulated session files",
        description=(
            "Write simulated session files of one simulated patient: the paper's 7x7 grid "
            "(20..50) in one file per task and format, or, with --pairs, one file per pair "
            "(what a fitting round records)."
        ),
        epilog=profiles_help(),
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    s.add_argument("--out", required=True, help="directory to write into")
    s.add_argument("--profile", default="typical", help="the simulated patient (see below)")
    s.add_argument(
        "--pairs",
        metavar="B-T,B-T",
        help="threshold pairs to record, e.g. 36-10,37-19 (default: the 7x7 grid 20..50)",
    )
    s.add_argument(
        "--format",
        choices=["canonical", "model-data", "raw", "annotated", "all"],
        default="all",
        help="file layout; annotated: the annotated lab log (implies --annotate); "
        "all: canonical, model-data and raw",
    )
    s.add_argument(
        "--annotate",
        action="store_true",
        help="add a lab's annotations (daq_0, daq_1, intention, fighting) from the "
        "simulator's truth, with sensor-like noise (canonical and annotated carry them)",
    )
    s.add_argument(
        "--task", action="append", help="task (repeatable); default vertical and horizontal"
    )
    s.add_argument("--episodes", type=int, default=2, help="episodes per threshold pair")
    s.add_argument("--duration", type=float, default=20.0, help="seconds per episode")
    s.add_argument("--seed", type=int, default=0)
    s.set_defaults(func=cmd_simulate)

    s = sub.add_parser("import", help="import session files for a patient (created if new)")
    s.add_argument("code", help="pseudonymous patient code")
    s.add_argument("files", nargs="+")
    s.add_argument("--task")
    s.add_argument("--biceps-threshold", type=float)
    s.add_argument("--triceps-threshold", type=float)
    s.add_argument(
        "--on-bad-rows",
        choices=["strict", "skip"],
        default="strict",
        help="damaged rows: refuse the file (strict) or leave them out, at most 1%% (skip)",
    )
    s.set_defaults(func=cmd_import)

    s = sub.add_parser("outcomes", help="outcome metrics per threshold pair of a task")
    s.add_argument("code", help="pseudonymous patient code")
    s.add_argument("--task", help="task label; optional when the patient has one task")
    s.add_argument("--json", action="store_true", help="the REST answer's JSON")
    s.set_defaults(func=cmd_outcomes)

    s = sub.add_parser(
        "outcomes-check",
        help="rank correlation of each outcome measure with a folder's annotations",
        description=(
            "For a folder of annotated logs (real or simulated, any supported format): "
            "each outcome measure's Spearman rank correlation across episodes with the "
            "episode's annotated fighting share and with its intention agreement (the "
            "share of labelled samples whose motion agrees with the intention label), "
            "with 95%% intervals (Fisher z) and the number of episodes. Nothing is stored."
        ),
    )
    s.add_argument("dir", help="folder of session files")
    s.add_argument("--json", action="store_true", help="the answer as JSON")
    s.set_defaults(func=cmd_outcomes_check)

    db = sub.add_parser("db", help="database maintenance")
    dbsub = db.add_subparsers(dest="db_command", required=True, metavar="ACTION")
    s = dbsub.add_parser("upgrade", help="apply migrations")
    s.set_defaults(func=cmd_db_upgrade)
    s = dbsub.add_parser("copy", help="copy every table to another database and verify")
    s.add_argument(
        "--to", required=True, help="target SQLAlchemy URL, e.g. postgresql+psycopg://..."
    )
    s.set_defaults(func=cmd_db_copy)
