"""Cost per chunk of the constraint-respecting execution options (issue 18) on this machine:
constraint guidance inside the `cpu` preset's DDIM sampler (each schedule, against plain
sampling in the same run) and the analytic-IK projection of a chunk's knots and of its
first-order-hold commands. One torch thread, batch 1, like an evaluation process. Prints the
load average: on the shared 2-core machine compare ratios within one run.

    .venv/bin/python bench/bench_guidance.py [--steps 25] [--repeats 20]

The policy is untrained (weights do not change the cost); its action normalizer spans
+-0.2 rad around a carry posture with closed grippers, so every knot is guided.
"""

from __future__ import annotations

import argparse
import os
import statistics
import sys
import time
from pathlib import Path

import numpy as np
import torch

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from control.policy_config import make_config  # noqa: E402
from worker.evaluation.projection import ProjectionConfig, Projector  # noqa: E402
from worker.policy.guidance import ConstraintGuidance, GuidanceConfig  # noqa: E402
from worker.policy.normalize import LinearNormalizer  # noqa: E402
from worker.policy.policy import DiffusionPolicy, ObsActionSpec  # noqa: E402
from worker.robot.kinematics import X_LR  # noqa: E402

Q_CARRY = np.array([0.9347, 0.498, -1.6479, -1.4393, 0.5026, 1.7229, -2.2114,
                    -0.9367, 0.4846, 1.6337, -1.4393, -0.489, 1.7162, 2.1989])  # fmt: skip
SUBSTEPS = 24  # physics steps per knot (240 Hz / 10 Hz)


def _policy() -> tuple[DiffusionPolicy, dict]:
    rng = np.random.default_rng(0)
    n = 400
    acts = np.concatenate([Q_CARRY + rng.uniform(-0.2, 0.2, (n, 14)), np.ones((n, 2))], axis=1)
    obs = {"joints": acts[:, :14], "prev_grip": acts[:, 14:], "box_pose": rng.normal(size=(n, 7))}
    spec = ObsActionSpec((("joints", 14), ("prev_grip", 2), ("box_pose", 7)), ())
    torch.manual_seed(0)
    pol = DiffusionPolicy(make_config("cpu"), spec, LinearNormalizer.fit({"actions": acts, **obs}))
    o = {k: torch.as_tensor(v[:2][None], dtype=torch.float32) for k, v in obs.items()}
    return pol.eval(), o


def _time(fn, repeats: int) -> float:  # noqa: ANN001
    fn()  # warm-up
    out = []
    for _ in range(repeats):
        t = time.perf_counter()
        fn()
        out.append(time.perf_counter() - t)
    return statistics.median(out)


def _interleaved(fns: dict, repeats: int) -> dict[str, float]:
    """Median wall time of each variant, run in turns so that load swings hit all alike."""
    times: dict[str, list[float]] = {k: [] for k in fns}
    for f in fns.values():
        f()  # warm-up
    for _ in range(repeats):
        for k, f in fns.items():
            t = time.perf_counter()
            f()
            times[k].append(time.perf_counter() - t)
    return {k: statistics.median(v) for k, v in times.items()}


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--steps", type=int, default=25)
    ap.add_argument("--repeats", type=int, default=20)
    args = ap.parse_args()
    torch.set_num_threads(1)
    print(f"load average {os.getloadavg()}; DDIM-{args.steps}, one thread, median of "
          f"{args.repeats}")  # fmt: skip
    pol, o = _policy()
    X_ref = X_LR(Q_CARRY)

    def sample(g: ConstraintGuidance | None) -> None:
        pol.predict_action(o, args.steps, "ddim", torch.Generator().manual_seed(0), guidance=g)

    fns = {"plain": lambda: sample(None)}
    for schedule in ("all", "late", "last"):
        g = ConstraintGuidance(GuidanceConfig(scale=0.1, schedule=schedule), X_ref)
        fns[schedule] = lambda g=g: sample(g)
    t = _interleaved(fns, args.repeats)
    plain = t.pop("plain")
    print(f"plain sampling                 {1e3 * plain:7.1f} ms per chunk")
    for schedule, dt in t.items():
        print(f"guided, schedule {schedule:<5}         {1e3 * dt:7.1f} ms per chunk "
              f"(+{1e3 * (dt - plain):.1f} ms, x{dt / plain:.2f})")  # fmt: skip

    rng = np.random.default_rng(1)
    chunk = Q_CARRY + np.cumsum(rng.normal(0.0, 0.003, (16, 14)), axis=0)
    for leader in ("left", "right", "symmetric"):
        P = Projector(ProjectionConfig(leader=leader))
        knots = _time(lambda P=P: [P.project(q, X_ref) for q in chunk], args.repeats)
        seg = chunk[1:9]
        interp = [seg[0] + a * (seg[1] - seg[0]) for a in np.arange(1, SUBSTEPS) / SUBSTEPS]
        per = _time(lambda P=P, interp=interp: [P.project(q, X_ref) for q in interp], args.repeats)
        print(f"projection, leader {leader:<9}  16 knots {1e3 * knots:5.2f} ms; first-order "
              f"hold of the 8 executed knots {8 * 1e3 * per:6.2f} ms per chunk")  # fmt: skip


if __name__ == "__main__":
    main()
