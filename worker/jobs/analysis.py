"""`analyze_run`: Kretschmann scalar at every predicted knot made while both grippers held the
box, correlated with that knot's constraint error, and the per-outcome JS divergence.

Each knot's configuration is the predicted joint vector (the policy's action); its curvature is
that of the level set of X_LR through it (docs/specs/curvature.md §7). The result is stored on the
EvalRun row (`summary["analysis"]`), with a sample of (K, error) pairs for the scatter plot.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from control.db import session_scope
from control.job_kinds import AnalyzeRunParams
from control.models import EvalRun
from control.results import AnalysisReport
from worker.jobs.context import JobContext

SCATTER_POINTS = 4000


def trial_knots(arrays: dict[str, np.ndarray]) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Predicted knot joints (M, 14), pos error (m), rot error (rad) of the held chunks."""
    held = np.asarray(arrays["chunk_held"], dtype=bool)
    if not held.any():
        return np.zeros((0, 14)), np.zeros(0), np.zeros(0)
    chunks = np.asarray(arrays["chunks"], dtype=np.float64)[held]  # (C', H, 16)
    pos = np.asarray(arrays["chunk_pos_cm"], dtype=np.float64)[held].reshape(-1) / 100.0
    rot = np.radians(np.asarray(arrays["chunk_rot_deg"], dtype=np.float64)[held].reshape(-1))
    return chunks[..., :14].reshape(-1, 14), pos, rot


def run_analyze_run(ctx: JobContext, params: AnalyzeRunParams) -> dict[str, Any]:
    from worker.analysis.constraint_manifold import kretschmann_task
    from worker.analysis.report import AnalysisConfig, analyze_rollouts
    from worker.evaluation.record import load_trial

    with session_scope(ctx.sessions) as s:
        run = s.get(EvalRun, params.run_id)
        out_dir = ctx.data_dir / Path(run.params["out_dir"])
        trials = [(t.index, t.outcome) for t in run.trials]
    records, pairs = [], []
    for j, (index, outcome) in enumerate(trials):
        q, pos, rot = trial_knots(load_trial(out_dir, index).arrays)
        K = kretschmann_task(q).K if len(q) else np.zeros(0)
        ok = np.isfinite(K) & np.isfinite(pos) & np.isfinite(rot)
        records.append(
            {"rollout_id": index, "outcome": outcome, "K": K[ok], "pos_err": pos[ok],
             "rot_err": rot[ok]}
        )  # fmt: skip
        pairs.append(np.stack([K[ok], pos[ok] * 100, np.degrees(rot[ok])], axis=1))
        ctx.progress(0.8 * (j + 1) / len(trials), f"curvature of trial {j + 1}/{len(trials)}")
    config = AnalysisConfig(
        n_boot=params.n_boot, n_perm=params.n_perm, seed=params.seed, kde_scale=params.kde_scale
    )
    ctx.progress(0.85, "correlations, KDE, JS divergence, permutations")
    result = analyze_rollouts(records, config)
    allpairs = np.concatenate(pairs) if pairs else np.zeros((0, 3))
    if len(allpairs) > SCATTER_POINTS:
        pick = np.random.default_rng(params.seed).choice(len(allpairs), SCATTER_POINTS, False)
        allpairs = allpairs[np.sort(pick)]
    result["scatter"] = {
        "K": allpairs[:, 0].tolist(),
        "pos_cm": allpairs[:, 1].tolist(),
        "rot_deg": allpairs[:, 2].tolist(),
    }
    with session_scope(ctx.sessions) as s:
        run = s.get(EvalRun, params.run_id)
        report = AnalysisReport.model_validate(result).model_dump(mode="json")
        run.summary = {**run.summary, "analysis": report}
    return {
        "run_id": params.run_id,
        "n_pairs": result["n_pairs"],
        "pearson_pos": result["correlation"]["pos_err"]["pearson"]["statistic"],
        "js_K_mean": result["divergence"]["K_mean"].get("js"),
    }
