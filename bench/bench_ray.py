"""Evaluation throughput, local process pool vs Ray, on the same 2 CPUs and the same trials.

Both run the scripted baseline on trials 0..N-1 of one run seed: the pool with 2 spawned
processes, Ray as one task per trial on `ray.init(num_cpus=2)` (its start is not timed; the
pool's process start is, as in a job). Prints trials/min of each and the ratio Ray/pool: Ray's
overhead on one machine. The two runs must give the same outcomes (checked). BENCH_RAY_TRIALS
(default 8) sets N.
"""

from __future__ import annotations

import os
import sys
import tempfile
import time
from pathlib import Path

REPO = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(REPO))

import ray  # noqa: E402

from worker.evaluation.evaluate import evaluate  # noqa: E402
from worker.evaluation.policies import policy_factory  # noqa: E402
from worker.evaluation.ray_trials import run_trials_ray  # noqa: E402
from worker.evaluation.rollout import RolloutConfig  # noqa: E402

CPUS = 2
SEED = 0
CFG = RolloutConfig(time_limit=20.0)  # the demonstrator finishes (12-14 s of sim time)


def timed(runner, out: Path, n: int):  # noqa: ANN001, ANN201
    t0 = time.perf_counter()
    s = evaluate(policy_factory("scripted"), n, SEED, CPUS, out, config=CFG, runner=runner,
                 resume=False)  # fmt: skip
    wall = time.perf_counter() - t0
    assert s.status == "completed" and s.n_done == n
    return 60.0 * n / wall, wall, [t["outcome"] for t in s.trials]


def main() -> None:
    n = int(os.environ.get("BENCH_RAY_TRIALS", "8"))
    root = Path(tempfile.mkdtemp(prefix="clab-bench-ray-"))
    pool_rate, pool_wall, pool_out = timed(None, root / "pool", n)
    ray.init(num_cpus=CPUS, include_dashboard=False, log_to_driver=False)
    try:
        ray_rate, ray_wall, ray_out = timed(run_trials_ray, root / "ray", n)
    finally:
        ray.shutdown()
    assert ray_out == pool_out, (ray_out, pool_out)
    print(f"evaluation throughput, scripted baseline, {n} trials, {CPUS} CPUs")
    print(f"  local pool ({CPUS} processes): {pool_rate:7.1f} trials/min ({pool_wall:.1f} s)")
    print(f"  Ray ({CPUS} CPUs, task/trial): {ray_rate:7.1f} trials/min ({ray_wall:.1f} s)")
    print(f"  ratio Ray/pool: {ray_rate / pool_rate:.2f}  (outcomes identical: {pool_out})")


if __name__ == "__main__":
    main()
