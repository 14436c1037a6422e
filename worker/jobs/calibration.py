"""`calibrate_grasp`: the grasp calibration grid of one world (worker/evaluation/calibration.py).

The result (stored on the job row, read by the /calibration page) holds the world, one summary
per cell (failure rate with its Wilson interval, outcome counts, internal force) and the
trials themselves; nothing is written to the data dir.
"""

from __future__ import annotations

from typing import Any

from control.job_kinds import CalibrateGraspParams
from worker.evaluation.calibration import calibrate, grid
from worker.jobs.context import JobContext


def run_calibrate_grasp(ctx: JobContext, params: CalibrateGraspParams) -> dict[str, Any]:
    cells = grid(params.families.split(","), params.modes.split(","), params.magnitudes())
    seeds = range(params.seed_start, params.seed_start + params.n_seeds)
    ctx.progress(0.0, f"{len(cells)} cells x {params.n_seeds} carries")
    return calibrate(
        params.resolved_world(), list(seeds), cells, params.distribution, progress=ctx.progress
    )
