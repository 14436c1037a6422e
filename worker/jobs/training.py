"""`train_policy`: Diffusion Policy on a dataset, reporting loss/ETA, resumable, cancellable.

The run directory is keyed by the job id, so a retried job (its worker died) finds its own
checkpoints and resumes; a cancelled job keeps its last checkpoint and its Policy row. With
CLAB_RAY_ADDRESS set the training itself runs as a Ray task (worker/jobs/ray_training.py).
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

from control.db import session_scope
from control.job_kinds import TrainPolicyParams
from control.models import Policy
from control.policy_config import make_config
from worker.data.catalog import open_dataset
from worker.jobs.context import JobCancelled, JobContext, JobInterrupted


def _fmt_eta(seconds: float | None) -> str:
    if seconds is None:
        return "?"
    m, s = divmod(int(seconds), 60)
    return f"{m}m{s:02d}s"


def run_train_policy(ctx: JobContext, params: TrainPolicyParams) -> dict[str, Any]:
    import torch

    from worker.policy.train import train_policy

    cfg = make_config(params.preset, params.overrides)
    run_rel = Path("policies") / f"job_{ctx.job_id:06d}"
    run_dir = ctx.data_dir / run_rel
    with session_scope(ctx.sessions) as s:
        ds, view, rows = open_dataset(s, ctx.data_dir, params.dataset_id)
        policy = s.query(Policy).filter(Policy.job_id == ctx.job_id).one_or_none()
        if policy is None:
            policy = Policy(
                name=params.name or f"{ds.name}-{params.preset}-{ctx.job_id}",
                dataset_id=ds.id,
                job_id=ctx.job_id,
                preset=params.preset,
                config=cfg.to_dict(),
                checkpoint_path=None,
                metrics={"run_dir": str(run_rel), "episodes": len(rows)},
                world=ds.world,  # evaluations default to the world it learned in
            )
            s.add(policy)
            s.flush()
        policy_id = policy.id
    torch.set_num_threads(max(1, cfg.train.torch_threads or 1))

    def on_progress(step: int, total: int, metrics: dict[str, Any]) -> None:
        loss = metrics.get("loss")
        msg = f"step {step}/{total} loss {loss:.4f} ETA {_fmt_eta(metrics.get('eta_s'))}"
        ctx.progress(step / total, msg)

    def should_cancel() -> bool:
        return ctx.cancelled.is_set() or ctx.stop_event.is_set()

    try:
        if ctx.settings.ray_address:  # the training runs as a Ray task (GPU when there is one)
            from worker.jobs.ray_training import train_on_ray

            result = train_on_ray(ctx.settings.ray_address, cfg, view, run_dir, ds.id,
                                  on_progress, should_cancel)  # fmt: skip
        else:
            result = train_policy(cfg, view, run_dir, dataset_id=ds.id,
                                  on_progress=on_progress, should_cancel=should_cancel,
                                  resume=True)  # fmt: skip
    except (JobCancelled, JobInterrupted):
        _record_latest(ctx, policy_id, run_dir)  # the loop saved a checkpoint before raising
        raise
    if result is None:  # cancelled on Ray: the task saved its checkpoint and ended
        _record_latest(ctx, policy_id, run_dir)
    else:
        _record(ctx, policy_id, result.checkpoint, result.step, result.metrics)
    if result is None or result.status == "cancelled":
        if ctx.stop_event.is_set() and not ctx.cancelled.is_set():
            raise JobInterrupted("worker shutting down; training resumes from its checkpoint")
        step = result.step if result is not None else "its last step"
        raise JobCancelled(f"cancelled at step {step}; checkpoint kept")
    return {
        "policy_id": policy_id,
        "step": result.step,
        "checkpoint": str(result.checkpoint.relative_to(ctx.data_dir)),
        "resumed_from": result.resumed_from,
        "metrics": _jsonable(result.metrics),
    }


def _record(ctx: JobContext, policy_id: int, ckpt: Path, step: int, metrics: dict) -> None:
    with session_scope(ctx.sessions) as s:
        policy = s.get(Policy, policy_id)
        policy.checkpoint_path = str(ckpt.relative_to(ctx.data_dir))
        policy.step = step
        policy.metrics = {**policy.metrics, **_jsonable(metrics)}


def _record_latest(ctx: JobContext, policy_id: int, run_dir: Path) -> None:
    from worker.policy.checkpoint import list_checkpoints, read_checkpoint

    ckpts = list_checkpoints(run_dir)
    if ckpts:
        latest = read_checkpoint(ckpts[-1])
        _record(ctx, policy_id, ckpts[-1], latest.step, latest.meta.get("metrics", {}))


def _jsonable(d: dict[str, Any]) -> dict[str, Any]:
    return {k: (float(v) if isinstance(v, int | float) else v) for k, v in d.items()}
