"""Open-loop sweep of the guidance scale: a checkpoint's predictions from held observations of
its training demonstrations, guided at several scales on the same noise, against unguided.
Reports the knot constraint error (all H rows against X_LR of the observation, as the
evaluation measures it), how far guidance moves the joints, and the time per chunk. Cheap
(seconds per scale), so it narrows the scales worth a closed-loop evaluation; it does not
replace one (no feedback, no outcomes).

    .venv/bin/python bench/sweep_guidance.py \
        --checkpoint var/policies/job_000002/checkpoints/<last> \
        --store var/datasets/job_000001/store.zarr [--scales 0 0.01 0.03 0.1] [--schedule all]

Held observations: 2 knots from each of 12 seeded episodes where both gripper commands are
closed and the box is 0.15 m up (the carry).
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numpy as np
import torch

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from worker.data.store import EpisodeStore  # noqa: E402
from worker.evaluation.constraint import knot_errors  # noqa: E402
from worker.policy.guidance import ConstraintGuidance, GuidanceConfig  # noqa: E402
from worker.policy.infer import PolicyRunner  # noqa: E402
from worker.robot.kinematics import X_LR  # noqa: E402

KEYS = ("joints", "prev_grip", "box_pose")


def held_observations(store: EpisodeStore, n_episodes: int = 12, per: int = 2) -> list[dict]:
    rng = np.random.default_rng(0)
    out = []
    for i in rng.choice(store.n_episodes, min(n_episodes, store.n_episodes), replace=False):
        ep = store.episode(int(i), list(KEYS))
        held = np.flatnonzero((ep["prev_grip"].min(1) >= 0.5) & (ep["box_pose"][:, 2] > 0.15))
        held = held[held >= 1]
        for k in rng.choice(held, min(per, len(held)), replace=False):
            out.append({key: ep[key][k - 1 : k + 1] for key in KEYS})
    return out


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--checkpoint", required=True)
    ap.add_argument("--store", required=True)
    ap.add_argument("--scales", nargs="+", type=float, default=[0.0, 0.01, 0.02, 0.03, 0.05])
    ap.add_argument("--schedule", default="all")
    args = ap.parse_args()
    torch.set_num_threads(1)
    runner = PolicyRunner.from_checkpoint(args.checkpoint, device="cpu", seed=0)
    obs = held_observations(EpisodeStore.open(args.store))
    print(f"{len(obs)} held observations; schedule {args.schedule}")
    plain = []
    for o in obs:
        runner.generator.manual_seed(5)
        plain.append(runner.predict(o))
    for s in args.scales:
        pos, rot, dq, dt = [], [], [], []
        for o, a0 in zip(obs, plain, strict=True):
            q_ref = o["joints"][-1]
            cfg = GuidanceConfig(scale=s, schedule=args.schedule)
            g = ConstraintGuidance(cfg, X_LR(q_ref)) if s > 0 else None
            runner.generator.manual_seed(5)
            t = time.perf_counter()
            a = runner.predict(o, g)
            dt.append(time.perf_counter() - t)
            e_p, e_r = knot_errors(q_ref, a)
            pos.append(100 * e_p.mean())
            rot.append(np.degrees(e_r.mean()))
            dq.append(np.abs(a - a0)[:, :14].max())
        print(f"scale {s:<6} knot error {np.mean(pos):6.3f} cm {np.mean(rot):6.3f} deg | "
              f"max |dq| from unguided {np.mean(dq):.4f} rad | "
              f"{1e3 * np.mean(dt):.0f} ms")  # fmt: skip


if __name__ == "__main__":
    main()
