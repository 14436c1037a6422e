"""`noop`: sleeps, reporting progress; exercises the queue end to end."""

from __future__ import annotations

import time

from control.job_kinds import NoopParams
from worker.jobs.context import JobContext


def run_noop(ctx: JobContext, params: NoopParams) -> dict:
    dt = params.seconds / params.steps
    for i in range(params.steps):
        ctx.progress(i / params.steps, f"step {i + 1}/{params.steps}")
        deadline = time.monotonic() + dt
        while (left := deadline - time.monotonic()) > 0:
            time.sleep(min(left, 0.05))
            ctx.check()
    if params.fail:
        raise RuntimeError("noop asked to fail")
    return {"slept_s": params.seconds, "steps": params.steps}
