"""Benchmark: evaluation throughput (trials/minute) with 1 and 2 processes, and the share of
each chunk's time spent in policy inference.

Policy: a `cpu`-preset Diffusion Policy (state mode, U-Net 64/128/256, DDIM-10) with random
weights and a normalizer fitted to joint ranges around the home posture: inference costs what
a trained one costs; the arms just wander (outcome IV). Trials are capped at TIME_LIMIT s of
simulated time (10 chunks) so every trial does the same work. Also: the scripted baseline
(plans the demonstrator's episode in a private env, then replays it), 1 process.
Baseline in the same run: physics alone for one chunk (8 knots x 24 physics steps) vs one
inference call, measured back to back in this process.
Each row also splits the trials' wall time: inference, observation (env.observe: renders the
cameras of an image policy) and stepping (physics + IK + commanding). A `cpu-image`-preset
checkpoint (4 cameras rendered at 96 px, random weights) runs N_IMAGE trials, 1 process.
Run: .venv/bin/python bench/bench_eval.py   (about 2 minutes on 2 cores)
"""

from __future__ import annotations

import sys
import tempfile
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

import torch  # noqa: E402

from control.policy_config import make_config  # noqa: E402
from control.world import DEFAULT_WORLD, WORLDS  # noqa: E402
from worker.evaluation.evaluate import evaluate  # noqa: E402
from worker.evaluation.policies import CheckpointPolicy, policy_factory  # noqa: E402
from worker.evaluation.rollout import RolloutConfig, policy_env  # noqa: E402
from worker.policy.checkpoint import save_checkpoint  # noqa: E402
from worker.policy.normalize import LinearNormalizer  # noqa: E402
from worker.policy.policy import DiffusionPolicy, ObsActionSpec  # noqa: E402
from worker.sim.scene import Q_HOME  # noqa: E402

TIME_LIMIT = 8.0
N_TRIALS = 6
N_SCRIPTED = 2
N_IMAGE = 2
IMAGE_HW = (96, 96)  # the lead's datasets store 96-px frames


def random_checkpoint(root: Path, preset: str = "cpu") -> Path:
    """A random-weight checkpoint of `preset` (state keys it observes; cameras at IMAGE_HW)."""
    torch.manual_seed(0)
    rng = np.random.default_rng(0)
    q = np.asarray(Q_HOME * 2) + rng.uniform(-0.2, 0.2, size=(256, 14))
    grip = rng.uniform(0, 1, size=(256, 2))
    box = np.tile([0.0, 0.6, 0.04, 0, 0, 0, 1.0], (256, 1)) + rng.normal(0, 0.01, (256, 7))
    norm = LinearNormalizer.fit(
        {"actions": np.hstack([q, grip]), "joints": q, "prev_grip": grip, "box_pose": box}
    )
    cfg = make_config(preset)
    dims = {"joints": 14, "prev_grip": 2, "box_pose": 7}
    spec = ObsActionSpec(
        tuple((k, dims[k]) for k in cfg.obs.lowdim_keys),
        tuple((c, IMAGE_HW) for c in cfg.obs.cameras),
    )
    policy = DiffusionPolicy(cfg, spec, norm)
    out = root / f"ckpt-{preset}"
    return save_checkpoint(out, policy=policy, ema_model=None, optimizer=None, step=0)


def per_chunk_baseline(ckpt: Path, n: int = 10) -> tuple[float, float]:
    """(median inference s, median physics s for one 8-knot window) in this process."""
    pol = CheckpointPolicy(ckpt)
    env = policy_env(pol, WORLDS[DEFAULT_WORLD])
    obs = env.reset(seed=0, distribution="eval")
    obs["t"] = np.float64(0.0)
    pol.reset(0)
    t_inf, t_sim = [], []
    for _ in range(n):
        t0 = time.perf_counter()
        chunk = pol.predict([obs, obs])
        t1 = time.perf_counter()
        for a in chunk.actions[1:9]:
            env.apply(a)
            env.observe()
        t2 = time.perf_counter()
        t_inf.append(t1 - t0)
        t_sim.append(t2 - t1)
    env.close()
    return float(np.median(t_inf)), float(np.median(t_sim))


def run(label: str, factory, n: int, processes: int, out: Path, cfg: RolloutConfig) -> dict:
    s = evaluate(factory, n, 0, processes, out, config=cfg, resume=False)
    t = s.timing
    t["busy_trials_per_minute"] = 60.0 * n * processes / t["trial_wall_s"]
    print(
        f"{label:<28} procs={processes}  {n} trials in {t['wall_s']:6.1f} s  "
        f"-> {t['trials_per_minute']:6.2f} trials/min ({t['busy_trials_per_minute']:6.2f} without "
        f"start-up)  inference share {t['infer_share']:.2f}  "
        f"({1e3 * t['infer_per_chunk_s']:.1f} ms/chunk)  {s.artifacts['bytes_per_trial'] / 1e3:.1f}"
        " kB/trial"
    )
    print(
        f"{'':<28} trial wall time: inference {t['infer_share']:.2f}, observe "
        f"{t['observe_share']:.2f}, step (physics + IK + commands) {t['step_share']:.2f}"
    )
    return t


def main() -> None:
    torch.set_num_threads(1)
    with tempfile.TemporaryDirectory() as tmp:
        root = Path(tmp)
        ckpt = random_checkpoint(root)
        inf, sim = per_chunk_baseline(ckpt)
        print(f"per chunk (this process): inference {1e3 * inf:.1f} ms, physics for 8 knots "
              f"{1e3 * sim:.1f} ms -> inference share {inf / (inf + sim):.2f}")  # fmt: skip
        cfg = RolloutConfig(time_limit=TIME_LIMIT)
        fac = policy_factory("checkpoint", path=str(ckpt))
        t1 = run("cpu-preset checkpoint", fac, N_TRIALS, 1, root / "p1", cfg)
        t2 = run("cpu-preset checkpoint", fac, N_TRIALS, 2, root / "p2", cfg)
        print(f"speed-up 2 vs 1 processes: {t2['trials_per_minute'] / t1['trials_per_minute']:.2f}x"
              f" end to end, {t2['busy_trials_per_minute'] / t1['busy_trials_per_minute']:.2f}x "
              "without pool start-up (spawn + imports); cores shared with other work")  # fmt: skip
        run("scripted baseline (full)", policy_factory("scripted"), N_SCRIPTED, 1, root / "s1",
            RolloutConfig())  # fmt: skip
        img = policy_factory("checkpoint", path=str(random_checkpoint(root, "cpu-image")))
        run("cpu-image checkpoint", img, N_IMAGE, 1, root / "i1", cfg)


if __name__ == "__main__":
    main()
