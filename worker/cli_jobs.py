"""CLI verbs that mirror the web forms, generated from the job schemas (control/job_kinds.py):
every field of a kind with a `cli_verb` becomes an option with the schema's help, choices and
default, so nothing is repeated here. A verb builds the same params, validated by the same
schema, and either queues the job (a running worker picks it up) or, with --inline, runs it in
this process and prints its result."""

from __future__ import annotations

import argparse
import json
import sys
import time
import types
import typing
from typing import Any, Literal

from pydantic import ValidationError
from pydantic.fields import FieldInfo

from control.db import make_engine, make_session_factory, schema_problem
from control.job_kinds import JOB_KINDS, JobParams
from control.queue import InvalidReference, JobQueue, UnknownJobKind
from control.settings import Settings


def _queue(settings: Settings) -> JobQueue:
    return JobQueue(
        make_session_factory(make_engine(settings.db_url)),
        settings.lease_seconds,
        settings.max_attempts,
    )


def submit(kind: str, params: dict[str, Any], inline: bool, wait: bool) -> int:
    """Queue (and optionally run or wait for) one job; returns a process exit code."""
    settings = Settings()
    settings.ensure_dirs()
    if problem := schema_problem(settings.db_url):
        print(f"error: {problem}", file=sys.stderr)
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


def _key_values(pairs: list[str]) -> dict[str, Any]:
    """`key=value` pairs; values parsed as JSON when they parse (numbers, true, lists)."""
    out: dict[str, Any] = {}
    for pair in pairs:
        key, sep, raw = pair.partition("=")
        if not sep:
            raise ValueError(f"expected key=value, got {pair!r}")
        try:
            out[key] = json.loads(raw)
        except json.JSONDecodeError:
            out[key] = raw
    return out


def _scalar(annotation: Any) -> tuple[Any, list | None]:
    """(argparse type, choices) of a field's annotation; None-able unions unwrap."""
    origin = typing.get_origin(annotation)
    if origin in (typing.Union, types.UnionType):
        args = [a for a in typing.get_args(annotation) if a is not type(None)]
        return _scalar(args[0]) if len(args) == 1 else (str, None)
    if origin is Literal:
        choices = list(typing.get_args(annotation))
        return type(choices[0]), choices
    if origin is typing.Annotated:
        return _scalar(typing.get_args(annotation)[0])
    return (annotation if annotation in (int, float, str) else str), None


def _flags(name: str, info: FieldInfo) -> list[str]:
    extra = info.json_schema_extra if isinstance(info.json_schema_extra, dict) else {}
    long = "--" + name.replace("_", "-")
    return [*extra.get("cli", []), long]


def _help(info: FieldInfo) -> str:
    text = info.description or ""
    if not info.is_required() and info.default_factory is None and info.default not in (None, ""):
        text = f"{text} (default: {info.default})".strip()
    return text


def add_params_options(p: argparse.ArgumentParser, schema: type[JobParams]) -> None:
    """One option per schema field; dict fields take repeated KEY=VALUE pairs."""
    for name, info in schema.model_fields.items():
        flags = _flags(name, info)
        if typing.get_origin(info.annotation) is dict or info.annotation is dict:
            p.add_argument(*flags, action="append", default=None, metavar="KEY=VALUE",
                           dest=name, help=info.description)  # fmt: skip
            continue
        if info.annotation is bool:
            p.add_argument(*flags, action=argparse.BooleanOptionalAction, default=None,
                           dest=name, help=_help(info))  # fmt: skip
            continue
        tp, choices = _scalar(info.annotation)
        p.add_argument(*flags, type=tp, choices=choices, default=None, dest=name,
                       required=info.is_required(), help=_help(info))  # fmt: skip


def params_from_args(args: argparse.Namespace, schema: type[JobParams]) -> dict[str, Any]:
    """The options the user gave (the schema supplies every default)."""
    params: dict[str, Any] = {}
    for name, info in schema.model_fields.items():
        value = getattr(args, name, None)
        if value is None:
            continue
        is_dict = typing.get_origin(info.annotation) is dict or info.annotation is dict
        params[name] = _key_values(value) if is_dict else value
    return params


def add_job_commands(sub: argparse._SubParsersAction) -> None:
    """A verb per job kind with a `cli_verb`; two-word verbs share a group (`datasets …`)."""
    groups: dict[str, argparse._SubParsersAction] = {}
    for schema in JOB_KINDS.values():
        if not schema.cli_verb:
            continue
        *group, verb = schema.cli_verb
        parent = sub
        if group:
            if group[0] not in groups:
                g = sub.add_parser(group[0], help=f"{group[0]} jobs")
                groups[group[0]] = g.add_subparsers(dest="verb", required=True)
            parent = groups[group[0]]
        doc = " ".join((schema.__doc__ or "").split())
        p = parent.add_parser(verb, help=doc.split(". ")[0], description=doc)
        add_params_options(p, schema)
        mode = p.add_mutually_exclusive_group()
        mode.add_argument("--inline", action="store_true", help="run the job in this process")
        mode.add_argument("--wait", action="store_true", help="wait for a worker to finish it")
        p.set_defaults(func=_cmd_submit, schema=schema)


def _cmd_submit(args: argparse.Namespace) -> int:
    params = params_from_args(args, args.schema)
    return submit(args.schema.kind, params, inline=args.inline, wait=args.wait)
