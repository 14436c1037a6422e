"""Job kind -> handler, imported lazily so a worker only loads what it runs."""

from __future__ import annotations

import importlib
from collections.abc import Callable
from typing import Any, Literal

from control.job_kinds import INTERACTIVE_KINDS, JOB_KINDS
from worker.jobs.context import JobContext

Handler = Callable[[JobContext, Any], dict]

# kind (control/job_kinds.py) -> "module:function"; tests/test_layers.py checks both name the
# same kinds, so a kind the API accepts always has a worker that claims it
HANDLERS: dict[str, str] = {
    "noop": "worker.jobs.noop:run_noop",
    "selftest": "worker.jobs.selftest:run_selftest",
    "train_policy": "worker.jobs.training:run_train_policy",
    "generate_demos": "worker.jobs.datasets:run_generate_demos",
    "perturb_dataset": "worker.jobs.datasets:run_perturb_dataset",
    "evaluate": "worker.jobs.evaluation:run_evaluate",
    "analyze_run": "worker.jobs.analysis:run_analyze_run",
    "study_subsets": "worker.jobs.studies:run_study_subsets",
    "teleop_session": "worker.jobs.teleop:run_teleop_session",
    "teleop_replay": "worker.jobs.teleop:run_teleop_replay",
    "hardware_session": "worker.jobs.hardware:run_hardware_session",
    "calibrate_grasp": "worker.jobs.calibration:run_calibrate_grasp",
    "export_lerobot": "worker.jobs.interop:run_export_lerobot",
    "import_lerobot": "worker.jobs.interop:run_import_lerobot",
    "export_episode_video": "worker.jobs.interop:run_export_episode_video",
}


Pool = Literal["all", "batch", "interactive"]
POOLS: tuple[Pool, ...] = ("all", "batch", "interactive")


def pool_kinds(pool: Pool) -> list[str]:
    """The kinds a worker of `pool` claims: every kind, the batch ones, or the interactive
    ones (`app serve`'s session slots), so a batch worker never takes a session and back."""
    if pool == "all":
        return sorted(HANDLERS)
    if pool == "interactive":
        return sorted(k for k in HANDLERS if k in INTERACTIVE_KINDS)
    return sorted(k for k in HANDLERS if k not in INTERACTIVE_KINDS)


def resolve(kind: str) -> Handler:
    try:
        target = HANDLERS[kind]
    except KeyError:
        raise LookupError(f"no handler for job kind {kind!r}") from None
    module, func = target.split(":")
    return getattr(importlib.import_module(module), func)


def run_job(ctx: JobContext, kind: str, params: dict[str, Any]) -> dict:
    """Re-validate params with the kind's schema and call its handler."""
    schema = JOB_KINDS[kind]
    return resolve(kind)(ctx, schema.model_validate(params))
