"""Kretschmann evaluations per second for the bimanual task constraint, per route.

Routes (all agree to ~1e-14 relative, tests/analysis/test_task_constraint.py):
  bracket   - numpy Lie brackets, batched (worker.analysis.constraint_manifold)
  pinocchio - pinocchio kinematic Hessians, one configuration per call (constraint_pinocchio)
  autodiff  - torch.func forward-over-forward of the 12-entry residual (constraint_autodiff)
Baseline for the ratios: autodiff f12 batched, measured in the same run. Min over repeats
of wall time, and of process CPU time (robust to other work on the shared 2-core box: when
wall >> CPU, the machine was busy). BLAS is pinned to one thread.
Run: .venv/bin/python bench/bench_curvature.py
"""

from __future__ import annotations

import os
import sys
import time
from pathlib import Path

for _var in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_var, "1")
sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

import numpy as np  # noqa: E402
import torch  # noqa: E402

from tests.analysis.grasps import grasp_configurations  # noqa: E402
from worker.analysis.constraint_autodiff import kretschmann_task_autodiff  # noqa: E402
from worker.analysis.constraint_manifold import kretschmann_task, kretschmann_task_one  # noqa: E402
from worker.analysis.constraint_pinocchio import PinocchioTask  # noqa: E402
from worker.analysis.report import AnalysisConfig, analyze_rollouts  # noqa: E402

GOAL_PER_S = 10_000


def per_config(fn, n_cfg: int, repeats: int = 5) -> tuple[float, float]:
    """Best (wall, CPU) seconds per configuration of fn() that processes n_cfg of them."""
    wall = cpu = np.inf
    for _ in range(repeats):
        t, c = time.perf_counter(), time.process_time()
        fn()
        wall = min(wall, time.perf_counter() - t)
        cpu = min(cpu, time.process_time() - c)
    return wall / n_cfg, cpu / n_cfg


def main() -> None:
    torch.set_num_threads(1)
    q = grasp_configurations(2000, seed=0)
    pin_task = PinocchioTask()
    kretschmann_task_autodiff(q[:4])  # warm up torch.func
    auto = kretschmann_task_autodiff

    cases = [  # (route, mode, function, configurations per call, repeats)
        ("autodiff", "f12 single", lambda: [auto(x[None]) for x in q[:20]], 20, 3),
        ("autodiff", "f12 batched 200", lambda: auto(q[:200]), 200, 3),
        ("autodiff", "f6 batched 200", lambda: auto(q[:200], residual="f6"), 200, 3),
        ("pinocchio", "single", lambda: [pin_task.kretschmann_one(x) for x in q[:500]], 500, 5),
        ("pinocchio", "loop 500 + batched algebra", lambda: pin_task.kretschmann(q[:500]), 500, 5),
        ("bracket", "single", lambda: [kretschmann_task_one(x) for x in q[:200]], 200, 5),
        ("bracket", "batched 2000", lambda: kretschmann_task(q), 2000, 5),
    ]  # fmt: skip
    rows = [(route, mode, *per_config(fn, n, reps)) for route, mode, fn, n, reps in cases]
    base = rows[1][2]  # baseline: autodiff f12 batched (wall)

    print(f"Kretschmann scalar of the bimanual constraint (n = 14, rank 6, d = 8), {len(q)} grasps")
    print(f"load average at start: {os.getloadavg()[0]:.1f} (2 cores)")
    print(
        f"{'route':<10} {'mode':<28} {'us/config':>10} {'config/s':>10} {'x baseline':>11}"
        f" {'CPU us/cfg':>11} {'cfg/CPU-s':>10}"
    )
    for route, mode, s, c in rows:
        print(
            f"{route:<10} {mode:<28} {1e6 * s:10.1f} {1 / s:10.0f} {base / s:11.1f}"
            f" {1e6 * c:11.1f} {1 / c:10.0f}"
        )
    fastest = min(rows, key=lambda r: r[2])
    for label, t in (("wall", fastest[2]), ("CPU", fastest[3])):
        verdict = "met" if 1 / t >= GOAL_PER_S else "NOT met"
        print(
            f"fastest: {fastest[0]} {fastest[1]}: {1 / t:.0f} config/s by {label} time"
            f" (goal {GOAL_PER_S}: {verdict})"
        )
    knots = 200 * 40 * 16  # 200 trials x ~40 predictions x 16 knots
    print(f"a 200-trial run (~{knots} knots) with the fastest route: {knots * fastest[2]:.1f} s")

    # The statistics of one run: 200 rollouts, ~60 knots each, 1000 bootstraps, 999 perms.
    rng = np.random.default_rng(0)
    outcomes = rng.choice(["I", "II", "III", "IV"], size=200, p=[0.6, 0.15, 0.15, 0.1])
    recs = []
    for i, o in enumerate(outcomes):
        T = 0 if o == "IV" else 60
        K = np.exp(rng.normal(0.3, 0.3, T))
        recs.append({"rollout_id": i, "outcome": o, "K": K, "pos_err": rng.lognormal(-7, 1, T),
                     "rot_err": rng.lognormal(-5, 1, T)})  # fmt: skip
    t = time.perf_counter()
    analyze_rollouts(recs, AnalysisConfig())
    n_knots = sum(r["K"].size for r in recs)
    print(
        f"analyze_rollouts (200 rollouts, {n_knots} knots, 1000 bootstraps x 2 errors, "
        f"999 permutations x 2 stats): {time.perf_counter() - t:.1f} s"
    )


if __name__ == "__main__":
    main()
