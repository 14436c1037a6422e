"""CLI verbs that mirror the web forms: each builds the same job params, validated by the same
schemas, and either queues the job (a running worker picks it up) or, with --inline, runs it
in this process and prints its result."""

from __future__ import annotations

import argparse
import json
import sys
import time
from typing import Any

from pydantic import ValidationError

from app.config import Settings
from app.db import make_engine, make_session_factory
from app.jobs import InvalidReference, JobQueue, UnknownJobKind


def _queue(settings: Settings) -> JobQueue:
    return JobQueue(
        make_session_factory(make_engine(settings.db_url)),
        settings.lease_seconds,
        settings.max_attempts,
    )


def submit(kind: str, params: dict[str, Any], inline: bool, wait: bool) -> int:
    """Queue (and optionally run or wait for) one job; returns a process exit code."""
    from worker.cli import schema_present

    settings = Settings()
    settings.ensure_dirs()
    if not schema_present(settings.db_url):
        print("error: database not migrated: run `python -m app migrate`", file=sys.stderr)
        return 2
    queue = _queue(settings)
    try:
        job = queue.enqueue(kind, params)
    except (UnknownJobKind, InvalidReference) as err:
        field = getattr(err, "field", "kind")
        print(f"error: {field}: {err}", file=sys.stderr)
        return 2
    except ValidationError as err:
        for e in err.errors():
            loc = ".".join(map(str, e["loc"])) or "params"
            print(f"error: {loc}: {e['msg']}", file=sys.stderr)
        return 2
    print(f"job {job.id} ({kind}) queued", file=sys.stderr)
    if inline:
        from worker.loop import Worker

        worker = Worker(settings, worker_id=f"cli-{job.id}")
        worker.install_signal_handlers()
        claimed = queue.claim(worker.worker_id, job_id=job.id)
        if claimed is not None:
            worker.run_one(claimed.id, claimed.kind, claimed.params)
    elif not wait:
        return 0
    last = ""
    while True:
        j = queue.get(job.id)
        if j.state in ("succeeded", "failed", "cancelled"):
            break
        if j.message != last:
            print(f"  {j.progress * 100:5.1f}%  {j.message}", file=sys.stderr)
            last = j.message
        time.sleep(1.0)
    if j.state == "succeeded":
        print(json.dumps(j.result, indent=2))
        return 0
    print(f"job {j.id} {j.state}: {(j.error or '').strip().splitlines()[-1:]}", file=sys.stderr)
    return 1


def _overrides(pairs: list[str]) -> dict[str, Any]:
    """`key=value` pairs; values parsed as JSON when they parse (numbers, true, lists)."""
    out: dict[str, Any] = {}
    for pair in pairs:
        key, sep, raw = pair.partition("=")
        if not sep:
            raise ValueError(f"--set expects key=value, got {pair!r}")
        try:
            out[key] = json.loads(raw)
        except json.JSONDecodeError:
            out[key] = raw
    return out


def add_job_commands(sub: argparse._SubParsersAction) -> None:
    def common(p: argparse.ArgumentParser) -> None:
        g = p.add_mutually_exclusive_group()
        g.add_argument("--inline", action="store_true", help="run the job in this process")
        g.add_argument("--wait", action="store_true", help="wait for a worker to finish it")

    ds = sub.add_parser("datasets", help="generate or perturb datasets").add_subparsers(
        dest="verb", required=True
    )
    gen = ds.add_parser("generate", help="scripted demonstrations (the Datasets form)")
    gen.add_argument("--name", required=True)
    gen.add_argument("--n", type=int, default=20, dest="n_episodes")
    gen.add_argument("--seed", type=int, default=0)
    gen.add_argument("--distribution", default="train")
    gen.add_argument("--obs-mode", default="state")
    gen.add_argument("--image-size", type=int, default=96)
    gen.add_argument("--processes", type=int, default=1)
    gen.add_argument("--grip-force", type=float, default=None, dest="grip_force_n")
    common(gen)
    gen.set_defaults(kind="generate_demos", keys=("name", "n_episodes", "seed", "distribution",
                     "obs_mode", "image_size", "processes", "grip_force_n"))  # fmt: skip

    per = ds.add_parser("perturb", help="Ornstein-Uhlenbeck perturbed copy of a dataset")
    per.add_argument("--source", type=int, required=True, dest="source_dataset_id")
    per.add_argument("--name", required=True)
    per.add_argument("--eta", type=float, required=True)
    per.add_argument("--seed", type=int, default=0)
    per.add_argument("--arm", default="both")
    per.add_argument("--max-retries", type=int, default=5)
    common(per)
    per.set_defaults(kind="perturb_dataset", keys=("source_dataset_id", "name", "eta", "seed",
                     "arm", "max_retries"))  # fmt: skip

    tr = sub.add_parser("train", help="train a Diffusion Policy (the Training form)")
    tr.add_argument("--dataset", type=int, required=True, dest="dataset_id")
    tr.add_argument("--preset", default="smoke")
    tr.add_argument("--name", default="")
    tr.add_argument("--set", action="append", default=[], metavar="KEY=VALUE",
                    help="config override, e.g. --set train.num_steps=500")  # fmt: skip
    common(tr)
    tr.set_defaults(kind="train_policy", keys=("dataset_id", "preset", "name"))

    ev = sub.add_parser("evaluate", help="evaluate a policy (the Evaluation form)")
    who = ev.add_mutually_exclusive_group(required=True)
    who.add_argument("--policy", type=int, dest="policy_id")
    who.add_argument("--baseline", choices=["scripted"])
    ev.add_argument("--trials", type=int, default=20, dest="n_trials")
    ev.add_argument("--seed", type=int, default=0)
    ev.add_argument("--processes", type=int, default=1)
    ev.add_argument("--time-limit", type=float, default=40.0, dest="max_duration_s")
    ev.add_argument("--inference-steps", type=int, default=None, dest="num_inference_steps",
                    help="DDIM steps (default: the checkpoint's)")  # fmt: skip
    ev.add_argument("--grip-force", type=float, default=None, dest="grip_force_n")
    common(ev)
    ev.set_defaults(kind="evaluate", keys=("policy_id", "baseline", "n_trials", "seed",
                    "processes", "max_duration_s", "num_inference_steps",
                    "grip_force_n"))  # fmt: skip

    an = sub.add_parser("analyze", help="curvature statistics of an evaluation run")
    an.add_argument("--run", type=int, required=True, dest="run_id")
    an.add_argument("--n-perm", type=int, default=999)
    an.add_argument("--n-boot", type=int, default=1000)
    common(an)
    an.set_defaults(kind="analyze_run", keys=("run_id", "n_perm", "n_boot"))

    for p in (gen, per, tr, ev, an):
        p.set_defaults(func=_cmd_submit)


def _cmd_submit(args: argparse.Namespace) -> int:
    params = {k: getattr(args, k) for k in args.keys if getattr(args, k) is not None}
    if args.kind == "train_policy":
        params["overrides"] = _overrides(args.set)
    return submit(args.kind, params, inline=args.inline, wait=args.wait)
