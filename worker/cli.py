"""Command line: `python -m worker [run]` starts a worker; later verbs mirror the web forms."""

from __future__ import annotations

import argparse
import logging
import sys

from control.db import schema_problem, upgrade_to_head
from control.settings import Settings
from worker.cli_analysis import add_analysis_commands
from worker.cli_drops import add_drops_command
from worker.cli_jobs import add_job_commands
from worker.runner import POOLS


def _cmd_run(args: argparse.Namespace) -> int:
    from worker.loop import Worker

    settings = Settings()
    settings.ensure_dirs()
    if args.migrate:
        upgrade_to_head(settings.db_url)
    elif problem := schema_problem(settings.db_url):
        raise ValueError(f"{settings.db_url}: {problem}, or pass --migrate")
    worker = Worker(settings, worker_id=args.worker_id, parent_pid=args.parent_pid, pool=args.pool)
    worker.install_signal_handlers()
    n = worker.run_forever(max_jobs=args.max_jobs, exit_when_idle=args.exit_when_idle)
    logging.getLogger("worker").info("worker %s handled %d jobs", worker.worker_id, n)
    return 0


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="python -m worker", description=__doc__)
    sub = parser.add_subparsers(dest="cmd")
    run = sub.add_parser("run", help="drain the job queue (default)")
    run.add_argument("--worker-id", default=None)
    run.add_argument("--max-jobs", type=int, default=None)
    run.add_argument("--exit-when-idle", action="store_true")
    run.add_argument("--migrate", action="store_true", help="upgrade the DB to head first")
    run.add_argument(
        "--parent-pid", type=int, default=None, help="exit (releasing the job) if it dies"
    )
    run.add_argument(
        "--pool", choices=POOLS, default="all", help="kinds it claims (worker/runner.py)"
    )
    run.set_defaults(func=_cmd_run)
    add_job_commands(sub)
    add_analysis_commands(sub)
    add_drops_command(sub)
    return parser


def main(argv: list[str] | None = None) -> int:
    logging.basicConfig(level=logging.INFO, format="%(asctime)s %(name)s %(message)s")
    argv = list(sys.argv[1:] if argv is None else argv)
    parser = build_parser()
    if not argv or argv[0].startswith("-"):
        argv = ["run", *argv]
    args = parser.parse_args(argv)
    try:
        return args.func(args)
    except ValueError as err:  # settings and params errors: a message, not a traceback
        print(f"error: {err}", file=sys.stderr)
        return 2
