"""Job engine commands: ``worker``, ``train``, ``recommend``, ``propose``.

``train`` and ``recommend`` print recommendations in one shape
(``common.recommendation_lines``; ``--json``: ``Recommendation.to_dict()``).
"""

from __future__ import annotations

import argparse
import json
import re
import textwrap
import threading
import time
from typing import Any

from backend.cli.common import (
    CliError,
    as_json,
    database,
    patient,
    progress,
    recommendation_lines,
    run,
    settings,
)
from backend.schemas import PROPOSAL_COUNT, PROPOSAL_COUNT_MAX


def _config_epilog() -> str:
    from models.config import SAMPLE_OVERHEAD, WORK_MAX, MQFConfig, config_bounds, config_help

    defaults = MQFConfig()
    bounds = config_bounds()
    lines = ["settings for --set KEY=VALUE (default; allowed; meaning):"]
    for key, text in config_help().items():
        allowed = f"; {bounds[key]}" if bounds[key] else ""
        lines.append(f"  {key} ({getattr(defaults, key)!r}{allowed})")
        lines.extend(textwrap.wrap(text, 88, initial_indent="      ", subsequent_indent="      "))
    lines += textwrap.wrap(
        "and altogether: max_steps x batch_size x networks (replicates, + fqe_replicates with "
        "estimator=fqe) x (hidden_layers x hidden_width^2 + n_action_samples x n_basis when "
        f"actions are sampled + {SAMPLE_OVERHEAD:,}) at most {WORK_MAX:.3g} (about half an "
        "hour of one thread)",
        88,
    )
    return "\n".join(lines)


def add_commands(sub: argparse._SubParsersAction) -> None:
    s = sub.add_parser("worker", help="run a worker that trains queued jobs")
    s.add_argument("--concurrency", type=int, default=1, help="jobs at once (1: in this process)")
    s.add_argument("--embedded", action="store_true", help=argparse.SUPPRESS)  # started by serve
    s.add_argument("--loglevel", default="INFO")
    s.set_defaults(func=cmd_worker)

    s = sub.add_parser(
        "train",
        help="train models on a patient's stored sessions",
        epilog=_config_epilog(),
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    s.add_argument("code", help="patient code")
    which = s.add_mutually_exclusive_group()
    which.add_argument("--task", help="train this task's model")
    which.add_argument(
        "--combined", action="store_true", help="train the combined model over all tasks"
    )
    which.add_argument(
        "--all", action="store_true", help="one model per task plus the combined one (default)"
    )
    s.add_argument(
        "--set",
        action="append",
        default=[],
        metavar="KEY=VALUE",
        help="config override, e.g. --set gamma=0 (repeatable; the settings are listed below)",
    )
    s.add_argument("--json", action="store_true", help="print JSON")
    s.add_argument("--save", action="store_true", help="store the models in the registry")
    s.add_argument(
        "--background",
        action="store_true",
        help="queue jobs for the workers and follow their progress (stores the models)",
    )
    s.set_defaults(func=cmd_train)

    s = sub.add_parser("recommend", help="print a patient's current recommendations")
    s.add_argument("code")
    s.add_argument("--task")
    s.add_argument("--json", action="store_true")
    s.set_defaults(func=cmd_recommend)

    s = sub.add_parser(
        "propose", help="the next threshold pairs to record for a task, and whether to stop"
    )
    s.add_argument("code", help="patient code")
    s.add_argument("--task", required=True, help="task label (it may have no sessions yet)")
    s.add_argument(
        "--count",
        type=int,
        default=PROPOSAL_COUNT,
        help=f"pairs to propose, 1..{PROPOSAL_COUNT_MAX} (default {PROPOSAL_COUNT})",
    )
    s.add_argument("--seed", type=int, default=0, help="same seed and data: same answer")
    s.add_argument(
        "--bounds",
        metavar="BLO-BHI,TLO-THI",
        help="thresholds to stay inside, e.g. 20-50,20-50 (default: the objective's, else 10-65)",
    )
    s.add_argument("--json", action="store_true", help="print the API's JSON answer")
    s.set_defaults(func=cmd_propose)


def cmd_worker(args: argparse.Namespace) -> None:
    from backend.training.worker import run_worker

    run_worker(settings(), concurrency=args.concurrency, loglevel=args.loglevel)


def _scope(args: argparse.Namespace) -> str:
    from backend.labels import check_task

    if args.task:
        try:
            return check_task(args.task)
        except ValueError as exc:
            raise CliError(str(exc)) from exc
    return "combined" if args.combined else "all"


def cmd_train(args: argparse.Namespace) -> None:
    from backend.training import service as jobs
    from models.config import ConfigError, parse_set_args

    conf, db = database()
    try:
        overrides = parse_set_args(args.set)
    except ConfigError as exc:
        raise CliError(f"--set {exc}") from exc
    scope = _scope(args)
    if args.save or args.background:
        with db.session() as s:
            p = patient(args.code, db=s)
            created = run(
                lambda: jobs.create_jobs(
                    p, scope, overrides, db=s, requested_by="cli", limit=conf.jobs_per_requester
                )
            )
            ids = [j.id for j in created]
        results = _run_jobs(conf, db, ids, background=args.background)
    else:
        results = run(lambda: _train_foreground(db, args.code, scope, overrides))
    if args.json:
        print(json.dumps({"models": as_json(results)}, indent=1, default=str))
    else:
        for r in results:
            _print_result(r)
    failed = [r for r in results if r["status"] != "succeeded"]
    if failed:
        raise CliError(", ".join(f"{r['scope']}: {r['status']} ({r.get('error')})" for r in failed))


def _model_result(model: Any) -> dict[str, Any]:  # noqa: ANN401 - a models.train.TrainedModel
    m = model.manifest
    return {
        "training": m["training"],
        "reward": m["reward"],
        "trained_range": m["trained_range"],
        "recommendations": model.recommendations(),
    }


def _train_foreground(db, code: str, scope: str, overrides: dict[str, str]) -> list[dict[str, Any]]:  # noqa: ANN001
    """Train in this process without storing anything."""
    from backend.training import dataset
    from backend.training import service as jobs
    from models.train import TrainingUnhealthy, iter_fit

    config = jobs.parse_config(overrides)
    with db.session() as s:
        p = patient(code, db=s)
        data = [
            (plan.name, plan.task, dataset.training_set(p, plan.task, db=s))
            for plan in dataset.plan(p, scope, db=s)
        ]
    results = []
    for name, task, episodes in data:
        bar = progress(f"training {name}")
        training = iter_fit(episodes, config, task=task)
        step = 0
        try:
            for step, _metrics in training:
                bar(step, config.max_steps, f"step {step}")
            model = training.finish()
        except TrainingUnhealthy as exc:
            bar(config.max_steps, config.max_steps, f"failed at step {step}")
            results.append({"scope": name, "task": task, "status": "failed", "error": str(exc)})
            continue
        bar(config.max_steps, config.max_steps, f"done at step {step}")
        results.append({"scope": name, "task": task, "status": "succeeded", **_model_result(model)})
    return results


def _run_jobs(conf, db, ids: list[int], *, background: bool) -> list[dict[str, Any]]:  # noqa: ANN001
    """Run (or enqueue and follow) jobs, with one progress bar each, then read their models."""
    from backend.db import JOB_FINAL, JobRow, ModelRow
    from backend.training import registry
    from backend.training import service as jobs
    from backend.training.runner import run_job
    from models.train import TrainedModel

    if background:
        jobs.enqueue(conf, ids, db_factory=db.session)
    results = []
    for job_id in ids:
        with db.session() as s:
            scope = s.get(JobRow, job_id).scope
        bar = progress(f"training {scope} (job {job_id})")
        if not background:
            threading.Thread(target=run_job, args=(db, conf, job_id), daemon=True).start()
        while True:
            with db.session() as s:
                job = s.get(JobRow, job_id)
                total = job.max_steps or 1
                final = job.status in JOB_FINAL
                bar(total if final else min(job.steps_done, total - 1), total, job.status)
                if final:
                    model = s.query(ModelRow).filter(ModelRow.job_id == job_id).one_or_none()
                    out: dict[str, Any] = {
                        "scope": job.scope,
                        "task": job.task,
                        "status": job.status,
                        "error": job.error,
                        "job_id": job_id,
                    }
                    if model is not None:
                        out["model_id"] = model.id
                        out.update(_model_result(TrainedModel.from_bytes(model.artifact)))
                        # what the model recorded it recommends (the estimator's answer)
                        out["recommendations"] = [
                            r
                            for t in model.tasks
                            if (r := registry.recommendation_item(model, t, stale=False))
                        ]
                    break
            time.sleep(0.5)
        results.append(out)
    return results


def _print_result(r: dict[str, Any]) -> None:
    print(f"== {r['scope']} model" + (f" (model {r['model_id']})" if r.get("model_id") else ""))
    if r["status"] != "succeeded":
        print(f"   {r['status']}: {r.get('error')}")
        return
    t = r["training"]
    print(
        f"   trained {t.get('steps')} steps, stopped by {t.get('stop_reason')}"
        f" (converged: {t.get('converged')}); reward {r['reward']['name']} {r['reward']['params']}"
    )
    for rec in r["recommendations"]:
        for line in recommendation_lines(rec):
            print(f"   {line}")


def cmd_recommend(args: argparse.Namespace) -> None:
    from backend.recommendations import answer

    _conf, db = database()
    with db.session() as s:
        items = run(lambda: answer.recommendations(patient(args.code, db=s), db=s, task=args.task))
    if not items:
        raise CliError(
            f"{args.code} has no usable episodes of {args.task or 'any task'}: import sessions first"
        )
    if args.json:
        print(json.dumps({"items": as_json(items)}, indent=1, default=str))
        return
    for it in items:
        for line in recommendation_lines(it):
            print(line)
        if it.model_id is None:
            print(f"   data of {it.created_at:%Y-%m-%d %H:%M}; no trained model yet")
        else:
            print(
                f"   data of {it.created_at:%Y-%m-%d %H:%M}; newest model {it.model_id} "
                f"({it.model_scope})"
                + ("  [STALE: data changed since training]" if it.stale else "")
            )


def _parse_bounds(text: str | None) -> dict[str, list[int]] | None:
    """``20-50,10-40`` -> ``{"biceps": [20, 50], "triceps": [10, 40]}`` (checked by the use case)."""
    if text is None:
        return None
    m = re.fullmatch(r"\s*(\d+)\s*-\s*(\d+)\s*,\s*(\d+)\s*-\s*(\d+)\s*", text)
    if m is None:
        raise CliError(
            f"--bounds must look like 20-50,20-50 (biceps lo-hi, triceps lo-hi), got {text!r}"
        )
    b_lo, b_hi, t_lo, t_hi = (int(x) for x in m.groups())
    return {"biceps": [b_lo, b_hi], "triceps": [t_lo, t_hi]}


def cmd_propose(args: argparse.Namespace) -> None:
    from backend.labels import check_task
    from backend.proposals import proposals_for

    try:
        task = check_task(args.task)
    except ValueError as exc:
        raise CliError(f"--task: {exc}") from exc
    if not 1 <= args.count <= 10:
        raise CliError(f"--count must be 1..10, got {args.count}")
    bounds = _parse_bounds(args.bounds)
    _conf, db = database()
    with db.session() as s:
        p = patient(args.code, db=s)
        out = run(
            lambda: proposals_for(p, task, db=s, count=args.count, bounds=bounds, seed=args.seed)
        ).as_dict()
    if args.json:
        print(json.dumps(out, indent=1))
        return
    b = out["bounds"]
    print(
        f"{args.code} {task}: {out['episodes_recorded']} episodes recorded"
        + (
            f" ({out['episodes_outside_bounds']} outside the bounds)"
            if out["episodes_outside_bounds"]
            else ""
        )
        + f"; thresholds biceps {b['biceps'][0]}-{b['biceps'][1]},"
        f" triceps {b['triceps'][0]}-{b['triceps'][1]} ({out['bounds_source']})"
    )
    best = out["best_so_far"]
    if best is not None:
        sc = best["score"]
        print(
            f"best so far: biceps {best['biceps_threshold']} / triceps {best['triceps_threshold']},"
            f" score {sc['mean']:.3g} (95% {sc['ci_low']:.3g} to {sc['ci_high']:.3g}),"
            f" predicted gap to the best {out['predicted_gap']:.3g}"
            f" ({out['expected_regret']:.0%} of the best-to-median difference)"
        )
    print(("STOP: " if out["stop"] else "") + out["stop_reason"])
    print("record next:" if not out["stop"] else "if you record more anyway:")
    for i, pr in enumerate(out["proposals"], 1):
        print(
            f"  {i}. biceps {pr['biceps_threshold']} / triceps {pr['triceps_threshold']}: {pr['why']}"
        )
    ask = out.get("compare")
    if ask is not None:
        print(f"ask the patient which felt better: {ask['why']}")
