"""`evaluate`: seeded rollouts of a checkpoint or the scripted baseline -> EvalRun + EvalTrials.

Trial artifacts live in `<data>/evals/job_<id>/trials/`; a retried job (dead worker) resumes
from the trials already committed there. The run summary keeps the study's numbers (counts,
binary success, Wilson 95 % interval on the full-success count, constraint-error table and
fixed-edge histograms) in the shape the pages read.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

from sqlalchemy import delete, select

from control.db import session_scope
from control.job_kinds import EvaluateParams
from control.models import EvalRun, EvalTrial, Policy
from control.results import RunSummary
from control.world import WorldConfig
from worker.jobs.context import JobCancelled, JobContext, JobInterrupted

INTERVAL_NOTE = (
    "Bars: share of trials per outcome. Whisker: two-sided 95% Wilson score interval (z = 1.96, "
    "no continuity correction) on the proportion of full-success (I) trials."
)


def page_summary(s: dict[str, Any]) -> dict[str, Any]:
    """The evaluation's full summary -> the typed `control.results.RunSummary` stored on the
    run row (what the run page, the comparison view and the tables read)."""
    o, e = s["outcomes"], s["errors"]
    return RunSummary.model_validate(
        {
            "status": s["status"],
            "n": o["n"],
            "counts": o["counts"],
            "rates": o["rates"],
            "binary_success_rate": o["binary_success"]["rate"],
            "full_success_rate": o["full_success"]["rate"],
            "wilson_full_success": o["full_success"]["wilson"],
            "wilson_binary_success": o["binary_success"]["wilson"],
            "interval_note": INTERVAL_NOTE,
            "errors": {
                "pos_cm": e["position_cm"],
                "rot_deg": e["orientation_deg"],
                "per_trial_means": e["per_trial_means"],
                "by_outcome": e["by_outcome"],
                "n_knots": e["n_knots"],
                "n_predictions": e["n_predictions"],
            },  # fmt: skip
            "histograms": {
                "pos_cm": e["histogram_position_cm"],
                "rot_deg": e["histogram_orientation_deg"],
            },  # fmt: skip
            "timing": s["timing"],
            "execution": s["execution"],
            "command_errors": s["command_errors"],
            "projection": s["projection"],
            "force": s["force"],
            "artifacts": {k: v for k, v in s["artifacts"].items() if k != "dir"},
            "restarts": s["restarts"],
            "resumed": s["resumed"],
        }
    ).model_dump(mode="json")


def _policy_factory(ctx: JobContext, params: EvaluateParams):  # noqa: ANN202
    from worker.evaluation.policies import policy_factory

    if params.baseline == "scripted":
        return policy_factory("scripted"), "scripted"
    with session_scope(ctx.sessions) as s:
        policy = s.get(Policy, params.policy_id)
        if policy is None or not policy.checkpoint_path:
            raise ValueError(f"policy {params.policy_id} has no checkpoint yet")
        path = (ctx.data_dir / policy.checkpoint_path).resolve()
        if ctx.data_dir.resolve() not in path.parents:  # a row must not open files elsewhere
            raise ValueError(f"policy {policy.id}: checkpoint path is outside the data dir")
        label = f"policy {policy.id} ({policy.name})"
    kwargs: dict[str, Any] = {"path": str(path)}
    if params.num_inference_steps:
        kwargs["num_inference_steps"] = params.num_inference_steps
    if params.execution == "guide":
        kwargs["guidance"] = {
            "scale": params.guidance_scale, "schedule": params.guidance_schedule
        }  # fmt: skip
    return policy_factory("checkpoint", **kwargs), label


def execution_config(params: EvaluateParams):  # noqa: ANN201
    """The rollout's `ExecutionConfig` from the evaluation options."""
    from worker.evaluation.execution import ExecutionConfig
    from worker.evaluation.projection import ProjectionConfig
    from worker.policy.guidance import GuidanceConfig

    return ExecutionConfig(
        mode=params.execution,
        projection=ProjectionConfig(params.leader, params.project_interpolation),
        guide=GuidanceConfig(params.guidance_scale, params.guidance_schedule),
    )


def evaluation_world(ctx: JobContext, params: EvaluateParams) -> WorldConfig:
    """The world to evaluate in: the policy's training world (stored on the policy row)
    unless the params name one; fields the params set go on top."""
    training = None
    if params.policy_id is not None:
        with session_scope(ctx.sessions) as s:
            policy = s.get(Policy, params.policy_id)
            if policy is not None and policy.world:
                training = WorldConfig.model_validate(policy.world)
    return params.evaluation_world(training)


def trial_runner(ctx: JobContext):  # noqa: ANN201
    """The Ray runner when CLAB_RAY_ADDRESS is set (ray is imported only then), else None:
    `evaluate` runs the trials in this process or its local pool."""
    if not ctx.settings.ray_address:
        return None
    from worker.evaluation.ray_trials import ray_trial_runner

    return ray_trial_runner(ctx.settings.ray_address)


def run_evaluate(ctx: JobContext, params: EvaluateParams) -> dict[str, Any]:
    from worker.evaluation.evaluate import evaluate
    from worker.evaluation.rollout import RolloutConfig

    factory, label = _policy_factory(ctx, params)
    world = evaluation_world(ctx, params)
    rel = Path("evals") / f"job_{ctx.job_id:06d}"
    out_dir = ctx.data_dir / rel
    cfg = RolloutConfig(
        distribution=params.distribution,
        time_limit=params.max_duration_s,
        execution=execution_config(params),
    )
    summary = evaluate(
        factory,
        params.n_trials,
        params.seed,
        params.processes,
        out_dir,
        world=world,
        config=cfg,
        on_progress=lambda done, total, msg: ctx.progress(done / total, msg),
        should_cancel=lambda: ctx.cancelled.is_set() or ctx.stop_event.is_set(),
        policy_label=label,
        runner=trial_runner(ctx),
    ).to_dict()
    if summary["status"] == "cancelled":
        if ctx.stop_event.is_set() and not ctx.cancelled.is_set():
            raise JobInterrupted("worker shutting down; committed trials are kept")
        raise JobCancelled("evaluation cancelled; committed trials are kept")
    with session_scope(ctx.sessions) as s:
        run = s.scalar(select(EvalRun).where(EvalRun.job_id == ctx.job_id))
        if run is None:
            run = EvalRun(job_id=ctx.job_id, n_trials=params.n_trials, seed=params.seed)
            s.add(run)
        run.policy_id = params.policy_id
        run.baseline = params.baseline
        run.world = world.model_dump(mode="json")
        run.params = {
            **params.model_dump(),
            "out_dir": str(rel),
            "policy": label,
        }
        run.summary = page_summary(summary)
        s.flush()
        s.execute(delete(EvalTrial).where(EvalTrial.run_id == run.id))
        for t in summary["trials"]:
            b = t["box_start"]
            s.add(
                EvalTrial(
                    run_id=run.id,
                    index=t["index"],
                    seed=t["seed"],
                    outcome=t["outcome"],
                    box_pose=[b["x"], b["y"], b["theta"]] if isinstance(b, dict) else list(b),
                    metrics={
                        "pos_cm_mean": t["position_cm"]["mean"],
                        "rot_deg_mean": t["orientation_deg"]["mean"],
                        "n_knots": t["position_cm"]["n"],
                        "reason": t["reason"],
                        "t_lift": t["t_lift"],
                        "t_placed": t["t_placed"],
                        "t_end": t["t_end"],
                        "n_chunks": t["n_chunks"],
                        "f_int_mean": t["force"]["f_mean"],
                        "f_int_max": t["force"]["f_max"],
                        "cmd_pos_cm_max": t["command_position_cm"]["max"],
                    },  # fmt: skip
                    artifact_path=str(rel / "trials" / t["artifact"]) if t["artifact"] else None,
                )
            )
        run_id = run.id
    o = summary["outcomes"]
    return {"run_id": run_id, "counts": o["counts"], "binary_success": o["binary_success"]["rate"]}
