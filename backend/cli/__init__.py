"""The ``exotune`` command line. Every command exits non-zero with a readable message on failure.

Commands live in ``data`` (demo, simulate, import, db), ``jobs`` (worker, train,
recommend) and ``users`` (users, apikey); ``common`` holds what they share.
"""

from __future__ import annotations

import argparse
import logging
import sys
from collections.abc import Sequence

from backend import __version__
from backend.cli import data, jobs, users, validate
from backend.cli.common import CliError, database, progress, refresh_outcomes


def cmd_serve(args: argparse.Namespace) -> None:
    import uvicorn

    from backend.app import create_app
    from backend.auth.bootstrap import PASSWORD_FILE, ensure_admin
    from backend.auth.web import proxy_options
    from backend.demo import seed_demo
    from backend.ingest import preload
    from backend.memory import tune_allocator
    from backend.training.reaper import Reaper
    from backend.training.worker import WorkerSupervisor

    tune_allocator()
    # SQLite: checkpoints after commits, in a thread, not in the requests (backend.db)
    settings, db = database(background_checkpoints=True)
    refresh_outcomes(db)
    if args.demo and seed_demo(db, settings.data_dir, progress=progress("loading demo patient")):
        print("demo patient DEMO-001 loaded", file=sys.stderr)
    # the first admin now, announced last (create_app then finds it made)
    password = ensure_admin(db, settings, announce=False)
    app = create_app(settings, db)
    preload()  # the parser, for uploads: not in the first upload's time and memory
    reaper = Reaper(db, settings)
    supervisor = WorkerSupervisor(settings.workers, log_path=settings.data_dir / "worker.log")
    reaper.start()
    if settings.workers:
        supervisor.start()
    print(
        f"\nexotune {__version__}: {settings.workers} embedded worker(s), data in "
        f"{settings.data_dir}, API docs at /api/docs",
        file=sys.stderr,
    )
    if password is not None:
        print(
            f"  First start: the administrator account was created (the password is also in "
            f"{settings.data_dir / PASSWORD_FILE}; change it with "
            "`exotune users reset-password admin`)",
            file=sys.stderr,
        )
    print(f"\n  Open   http://{args.host}:{args.port}/", file=sys.stderr)
    if password is not None:
        print(f"  Sign in as admin with the password {password}\n", file=sys.stderr)
    sys.stderr.flush()
    try:
        uvicorn.run(
            app,
            host=args.host,
            port=args.port,
            log_level="warning",  # its start-up lines would push the address off the screen
            access_log=False,
            **proxy_options(settings),
        )
    finally:
        reaper.stop()
        if settings.workers:
            supervisor.stop()


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="exotune", description=__doc__.splitlines()[0])
    p.add_argument("--version", action="version", version=f"exotune {__version__}")
    sub = p.add_subparsers(dest="command", required=True, metavar="COMMAND")

    s = sub.add_parser("serve", help="migrate, then serve the API and dashboard")
    s.add_argument("--host", default="127.0.0.1")
    s.add_argument("--port", type=int, default=8000)
    s.add_argument("--demo", action="store_true", help="load the demo patient if missing")
    s.set_defaults(func=cmd_serve)
    for module in (data, jobs, users, validate):
        module.add_commands(sub)
    return p


def main(argv: Sequence[str] | None = None) -> int:
    logging.basicConfig(level=logging.WARNING, format="%(levelname)s %(name)s: %(message)s")
    logging.getLogger("exotune").setLevel(logging.INFO)
    args = build_parser().parse_args(argv)
    try:
        args.func(args)
    except CliError as exc:
        print(f"exotune: {exc}", file=sys.stderr)
        return 1
    except KeyboardInterrupt:
        return 130
    except Exception as exc:  # noqa: BLE001 - the last line of defence: no traceback for users
        print(f"exotune: {type(exc).__name__}: {exc}", file=sys.stderr)
        return 1
    return 0


if __name__ == "__main__":
    sys.exit(main())
