"""`evaluate`: the entry point the evaluation job calls.

    summary = evaluate(policy_factory("checkpoint", path=ckpt), n_trials=200, seed=0,
                       processes=2, out_dir=run_dir, world=WORLDS["firm-16N"],
                       on_progress=cb, should_cancel=f)
    summary.to_dict()  # JSON: counts, rates, Wilson intervals, error table, histograms, trials

Writes `out_dir/trials/trial_NNNNN.{npz,json}` (record.py) and `out_dir/summary.json`. With
`resume=True`, trials already committed under `out_dir` by the same (seed, distribution) are
loaded instead of re-run, so a retried job continues where the dead one stopped.
`on_progress(done, total, message)` is called after each trial; if it raises (a job layer's
cancellation), running trials are stopped and the exception propagates. `should_cancel()`
returning True ends the run early with `status == "cancelled"` over the finished trials.
"""

from __future__ import annotations

import dataclasses
import json
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from control.vocab import OUTCOMES
from control.world import DEFAULT_WORLD, WORLDS, WorldConfig
from worker.data.artifacts import write_atomic
from worker.evaluation.constraint import error_stats, error_summary
from worker.evaluation.interface import Policy
from worker.evaluation.internal_force import run_force, trial_force
from worker.evaluation.outcomes import outcome_stats
from worker.evaluation.parallel import TrialResult, TrialRunner, run_trials
from worker.evaluation.record import load_meta, load_trial
from worker.evaluation.rollout import FORMAT_VERSION, RolloutConfig

ProgressFn = Callable[[int, int, str], None]


@dataclass
class RunSummary:
    status: str  # "completed" | "cancelled"
    n_trials: int
    n_done: int
    seed: int
    processes: int
    policy: str
    outcomes: dict
    errors: dict
    error_table: dict
    trials: list[dict]
    timing: dict
    artifacts: dict
    restarts: int = 0
    resumed: int = 0
    config: dict = field(default_factory=dict)
    execution: dict = field(default_factory=dict)
    command_errors: dict = field(default_factory=dict)
    projection: dict = field(default_factory=dict)
    force: dict = field(default_factory=dict)

    def to_dict(self) -> dict[str, Any]:
        return _jsonable(dataclasses.asdict(self))


def _jsonable(x: Any) -> Any:
    if isinstance(x, dict):
        return {str(k): _jsonable(v) for k, v in x.items()}
    if isinstance(x, list | tuple):
        return [_jsonable(v) for v in x]
    if isinstance(x, np.generic):
        return x.item()
    if isinstance(x, float) and not np.isfinite(x):
        return None
    return x


def trial_row(meta: dict) -> dict:
    """The per-trial line of the results table."""
    v = meta["verdict"]
    e = meta["errors"]
    pick = ("n", "mean", "std", "q50", "max")
    return {
        "index": meta["index"],
        "seed": meta["seed"],
        "box_start": meta["box_start"],
        "outcome": meta["outcome"],
        "success": meta["success"],
        "reason": v["reason"],
        "t_lift": v["t_lift"],
        "t_placed": v["t_placed"],
        "t_contact_lost": v["t_contact_lost"],
        "t_end": meta["t_end"],
        "stop_reason": meta["stop_reason"],
        "n_chunks": meta["n_chunks"],
        "n_held_chunks": meta["n_held_chunks"],
        "position_cm": {k: e["position_cm"][k] for k in pick},
        "orientation_deg": {k: e["orientation_deg"][k] for k in pick},
        "command_position_cm": {k: meta["command_errors"]["position_cm"][k] for k in pick},
        "command_orientation_deg": {k: meta["command_errors"]["orientation_deg"][k] for k in pick},
        "force": meta["force"],
        "projection": meta["projection"],
        "artifact": meta.get("artifact"),
        "bytes": meta.get("bytes"),
        "wall_s": meta["timing"]["wall_s"],
        "infer_s": meta["timing"]["infer_s"],
    }


def _timing_parts(metas: list[dict], trial_wall: float) -> dict[str, float | int | None]:
    """Sums and trial-wall shares of observe_s and step_s over the trials that record them
    (records written before the split lack the keys and are left out, counted in `n_split`)."""
    split = [m["timing"] for m in metas if "observe_s" in m["timing"] and "step_s" in m["timing"]]
    wall = float(sum(t["wall_s"] for t in split))
    out: dict[str, float | int | None] = {"n_split": len(split)}
    for key in ("observe_s", "step_s"):
        total = float(sum(t[key] for t in split)) if split else None
        out[key] = total
        out[key.removesuffix("_s") + "_share"] = (
            total / wall if total is not None and wall > 0 else None
        )
    return out


def summarize(
    results: list[TrialResult], *, n_trials: int, seed: int, processes: int, policy: str,
    status: str, wall_s: float, restarts: int = 0, resumed: int = 0, config: dict | None = None,
    out_dir: Path | None = None,
) -> RunSummary:  # fmt: skip
    """Aggregate trial results (any order) into the run summary."""
    results = sorted(results, key=lambda r: r.meta["index"])
    metas = [r.meta for r in results]
    pos = np.concatenate([r.pos_cm for r in results]) if results else np.zeros(0)
    rot = np.concatenate([r.rot_deg for r in results]) if results else np.zeros(0)
    errors = error_summary(pos, rot)
    trial_means = {
        "position_cm": error_stats([m["errors"]["position_cm"]["mean"] for m in metas
                                    if m["errors"]["position_cm"]["mean"] is not None]),
        "orientation_deg": error_stats([m["errors"]["orientation_deg"]["mean"] for m in metas
                                        if m["errors"]["orientation_deg"]["mean"] is not None]),
    }  # fmt: skip
    errors["per_trial_means"] = trial_means
    errors["n_predictions"] = int(sum(m["n_held_chunks"] for m in metas))
    errors["n_knots"] = int(pos.size)
    errors["by_outcome"] = {
        o: {
            "position_cm": error_stats(np.concatenate(
                [r.pos_cm for r in results if r.meta["outcome"] == o] or [np.zeros(0)])),
            "orientation_deg": error_stats(np.concatenate(
                [r.rot_deg for r in results if r.meta["outcome"] == o] or [np.zeros(0)])),
        }
        for o in OUTCOMES
    }  # fmt: skip
    table = {
        k: {"mean": errors[k]["mean"], "std": errors[k]["std"], "n_knots": errors[k]["n"]}
        for k in ("position_cm", "orientation_deg")
    }
    cmd_pos = np.concatenate([r.cmd_pos_cm for r in results]) if results else np.zeros(0)
    cmd_rot = np.concatenate([r.cmd_rot_deg for r in results]) if results else np.zeros(0)
    infer = float(sum(m["timing"]["infer_s"] for m in metas))
    trial_wall = float(sum(m["timing"]["wall_s"] for m in metas))
    parts = _timing_parts(metas, trial_wall)
    n_chunks = int(sum(m["n_chunks"] for m in metas))
    nbytes = [int(m.get("bytes") or 0) for m in metas]
    return RunSummary(
        status=status,
        n_trials=n_trials,
        n_done=len(results),
        seed=seed,
        processes=processes,
        policy=policy,
        outcomes=outcome_stats(m["outcome"] for m in metas),
        errors=errors,
        error_table=table,
        trials=[trial_row(m) for m in metas],
        timing={
            "wall_s": wall_s,
            "trials_per_minute": 60.0 * (len(results) - resumed) / wall_s if wall_s > 0 else None,
            "trial_wall_s": trial_wall,
            "infer_s": infer,
            "infer_share": infer / trial_wall if trial_wall > 0 else None,
            "infer_per_chunk_s": infer / n_chunks if n_chunks else None,
            "sim_s": float(sum(m["timing"]["sim_s"] for m in metas)),
            **parts,
        },
        artifacts={
            "dir": str(out_dir) if out_dir is not None else None,
            "bytes_total": int(sum(nbytes)),
            "bytes_per_trial": float(np.mean(nbytes)) if nbytes else None,
        },
        restarts=restarts,
        resumed=resumed,
        config=config or {},
        execution=metas[0]["execution"] if metas else {},
        command_errors={
            "position_cm": error_stats(cmd_pos),
            "orientation_deg": error_stats(cmd_rot),
            "n_segments": int(cmd_pos.size),
        },  # fmt: skip
        projection=_projection_totals(metas),
        force=run_force([m["force"] for m in metas]),
    )


def _projection_totals(metas: list[dict]) -> dict:
    """Projected and fallen-back commands of all trials (knots and interpolated)."""
    out: dict = {}
    for w in ("knot", "interpolated"):
        reasons: dict[str, int] = {}
        for m in metas:
            for k, v in m["projection"][w]["reasons"].items():
                reasons[k] = reasons.get(k, 0) + v
        out[w] = {
            "projected": int(sum(m["projection"][w]["projected"] for m in metas)),
            "fallback": int(sum(reasons.values())),
            "reasons": reasons,
        }
    return out


def _progress_message(results: list[TrialResult], total: int) -> str:
    counts = {o: 0 for o in OUTCOMES}
    for r in results:
        counts[r.meta["outcome"]] += 1
    tail = ", ".join(f"{o}: {c}" for o, c in counts.items())
    return f"{len(results)}/{total} trials ({tail})"


def _resumable(out_dir: Path, i: int, seed: int, cfg: RolloutConfig) -> TrialResult | None:
    meta = load_meta(out_dir, i)
    if meta is None or meta.get("format_version") != FORMAT_VERSION:
        return None
    if meta.get("run_seed") != seed or meta.get("distribution") != cfg.distribution:
        return None
    rec = load_trial(out_dir, i)
    return TrialResult.from_arrays({**meta, "force": trial_force(meta, rec.arrays)}, rec.arrays)


def resummarize(out_dir: str | Path) -> RunSummary:
    """Rebuild a finished run's summary from its committed trial records (no rollout), with
    each trial's force as `trial_force` reports it (an older record's recomputed from its
    arrays), and write it to `out_dir/summary.json`:

        .venv/bin/python -c "from worker.evaluation.evaluate import resummarize; \
            resummarize('var/evals/job_000003')"
    """
    out_dir = Path(out_dir)
    old = json.loads((out_dir / "summary.json").read_text())
    results = []
    for p in sorted((out_dir / "trials").glob("trial_*.json")):
        i = int(p.stem.removeprefix("trial_"))
        meta = load_meta(out_dir, i)
        if meta is not None:
            rec = load_trial(out_dir, i)
            results.append(TrialResult.from_arrays(
                {**meta, "force": trial_force(meta, rec.arrays)}, rec.arrays))  # fmt: skip
    summary = summarize(
        results, n_trials=old["n_trials"], seed=old["seed"], processes=old["processes"],
        policy=old["policy"], status=old["status"], wall_s=old["timing"]["wall_s"],
        restarts=old.get("restarts", 0), resumed=old.get("resumed", 0),
        config=old.get("config"), out_dir=out_dir,
    )  # fmt: skip
    text = json.dumps(summary.to_dict(), indent=1, allow_nan=False)
    write_atomic(out_dir / "summary.json", text.encode())
    return summary


def evaluate(
    policy_factory: Callable[[], Policy],
    n_trials: int,
    seed: int,
    processes: int,
    out_dir: str | Path,
    *,
    world: WorldConfig | None = None,
    config: RolloutConfig | None = None,
    on_progress: ProgressFn | None = None,
    should_cancel: Callable[[], bool] | None = None,
    resume: bool = True,
    policy_label: str | None = None,
    max_restarts: int = 3,
    runner: TrialRunner | None = None,
) -> RunSummary:
    """Evaluate a policy on `n_trials` trials of run `seed` in `world` (default: the default
    world); see the module docstring. `runner`: who executes the trials (default
    `parallel.run_trials`; `ray_trials.run_trials_ray` on a Ray cluster)."""
    if n_trials < 1:
        raise ValueError("n_trials must be >= 1")
    world = world or WORLDS[DEFAULT_WORLD]
    cfg = config or RolloutConfig()
    out_dir = Path(out_dir)
    (out_dir / "trials").mkdir(parents=True, exist_ok=True)
    t0 = time.perf_counter()
    results: list[TrialResult] = []
    if resume:
        for i in range(n_trials):
            r = _resumable(out_dir, i, seed, cfg)
            if r is not None:
                results.append(r)
    resumed = len(results)
    done_idx = {r.meta["index"] for r in results}
    if on_progress is not None:
        on_progress(len(results), n_trials, _progress_message(results, n_trials))

    def on_result(r: TrialResult) -> None:
        results.append(r)
        if on_progress is not None:
            on_progress(len(results), n_trials, _progress_message(results, n_trials))

    run = (runner or run_trials)(
        policy_factory, [i for i in range(n_trials) if i not in done_idx], seed, world, cfg,
        out_dir, processes, on_result, should_cancel, max_restarts,
    )  # fmt: skip
    label = policy_label or next((r.meta["policy"]["name"] for r in results), "unknown")
    summary = summarize(
        results, n_trials=n_trials, seed=seed, processes=processes, policy=label,
        status="cancelled" if run.cancelled else "completed",
        wall_s=time.perf_counter() - t0, restarts=run.restarts, resumed=resumed,
        config={**dataclasses.asdict(cfg), "world": world.model_dump(mode="json")},
        out_dir=out_dir,
    )  # fmt: skip
    text = json.dumps(summary.to_dict(), indent=1, allow_nan=False)
    write_atomic(out_dir / "summary.json", text.encode())
    return summary
