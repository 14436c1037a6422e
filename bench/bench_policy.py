"""Diffusion Policy speed on this machine: training samples/s, per-chunk inference latency,
parameter counts, with the reference-width U-Net (128/256/512, the issue's ~17 M baseline)
measured in the same run. Prints the load average: on a shared 2-core machine the absolute
figures swing by 5-15x; compare the ratios within one run.

    .venv/bin/python bench/bench_policy.py [--threads N] [--full]

State mode uses the `cpu` preset; image mode the `cpu-image` preset (4 cameras at 96x96 area-
downsampled in the encoder, a shared 4-layer conv-GN trunk, the `cpu` U-Net: the CPU image
policy, measured beside `cpu` at batch 64) and the `paper` preset (ResNet-18 GN per camera,
U-Net 512/1024/2048). To stay within ~2-3 minutes, `paper` training runs one step at batch 8
(64 and 256 with --full), and image DDPM-100 is reported as the measured observation
encoding + 100 x the measured denoiser step (measured end to end with --full). A policy must
produce a chunk well inside its 0.8 s action horizon (8 actions at 10 Hz) to run in real time.
"""

from __future__ import annotations

import argparse
import os
import sys
import time
from pathlib import Path

import torch

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from control.policy_config import PolicyConfig, make_config  # noqa: E402
from control.vocab import CAMERA_NAMES as CAMERAS  # noqa: E402
from worker.policy.ema import EMA  # noqa: E402
from worker.policy.nets import count_parameters  # noqa: E402
from worker.policy.normalize import FieldStats, LinearNormalizer  # noqa: E402
from worker.policy.policy import DiffusionPolicy, ObsActionSpec  # noqa: E402

HW = (96, 96)
ACTION_HORIZON_S = 0.8


def _spec(cfg: PolicyConfig) -> ObsActionSpec:
    dims = {"joints": 14, "prev_grip": 2, "box_pose": 7}
    return ObsActionSpec(
        tuple((k, dims[k]) for k in cfg.obs.lowdim_keys),
        tuple((c, HW) for c in cfg.obs.cameras),
    )


def _policy(cfg: PolicyConfig) -> DiffusionPolicy:
    spec = _spec(cfg)
    g = torch.Generator().manual_seed(0)
    data = {k: torch.randn(100, d, generator=g).numpy() for k, d in spec.lowdim}
    data["actions"] = torch.randn(100, 16, generator=g).numpy()
    norm = LinearNormalizer({k: FieldStats.fit(v) for k, v in data.items()})
    torch.manual_seed(0)
    return DiffusionPolicy(cfg, spec, norm)


def _batch(policy: DiffusionPolicy, B: int) -> dict:
    To = policy.cfg.n_obs_steps
    obs = {k: torch.randn(B, To, d) for k, d in policy.spec.lowdim}
    for c, (h, w) in policy.spec.cameras:
        obs[c] = torch.randint(0, 256, (B, To, h, w, 3), dtype=torch.uint8)
    return {"obs": obs, "action": torch.randn(B, policy.cfg.horizon, 16)}


def train_rate(cfg: PolicyConfig, B: int, steps: int) -> tuple[float, float]:
    """(samples/s, s/step) of full steps: loss, backward, clip, AdamW, EMA (one warm-up)."""
    policy = _policy(cfg).train()
    ema = EMA(policy)
    opt = torch.optim.AdamW(policy.parameters(), lr=1e-4)
    batch = _batch(policy, B)

    def step() -> None:
        loss = policy.compute_loss(batch)
        opt.zero_grad(set_to_none=True)
        loss.backward()
        torch.nn.utils.clip_grad_norm_(policy.parameters(), 1.0)
        opt.step()
        ema.update(policy)

    step()
    t0 = time.perf_counter()
    for _ in range(steps):
        step()
    dt = (time.perf_counter() - t0) / steps
    return B / dt, dt


def chunk_latency(policy: DiffusionPolicy, sampler: str, n: int, reps: int) -> float:
    """Median seconds per (1, 16, 16) chunk, observation encoding included."""
    policy.eval()
    obs = _batch(policy, 1)["obs"]
    g = torch.Generator().manual_seed(0)
    policy.predict_action(obs, n, sampler, g)
    times = []
    for _ in range(reps):
        t0 = time.perf_counter()
        policy.predict_action(obs, n, sampler, g)
        times.append(time.perf_counter() - t0)
    return sorted(times)[len(times) // 2]


def encode_and_step(policy: DiffusionPolicy) -> tuple[float, float]:
    """Measured seconds for the observation encoding and one denoiser call at batch 1."""
    policy.eval()
    obs = _batch(policy, 1)["obs"]
    with torch.no_grad():
        cond = policy.encode_obs(obs)
        t0 = time.perf_counter()
        cond = policy.encode_obs(obs)
        enc = time.perf_counter() - t0
        x = torch.randn(1, policy.cfg.horizon, 16)
        t = torch.tensor([50])
        policy.unet(x, t, cond)
        t0 = time.perf_counter()
        for _ in range(3):
            policy.unet(x, t, cond)
        return enc, (time.perf_counter() - t0) / 3


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--threads", type=int, default=1, help="torch threads (1: shared machine)")
    ap.add_argument("--full", action="store_true", help="also image training at batch 256")
    args = ap.parse_args()
    torch.set_num_threads(args.threads)
    t_start = time.perf_counter()
    print(
        f"torch {torch.__version__}, {args.threads} thread(s), load average "
        f"{os.getloadavg()[0]:.1f} on {os.cpu_count()} cores"
    )

    ref = make_config(
        "cpu", {"unet.down_dims": [128, 256, 512], "unet.step_embed_dim": 256}
    )  # the reference width the issue quotes (~17 M, 0.27 s per batch-64 step)
    cpu = make_config("cpu")
    cpu_image = make_config("cpu-image")  # the cpu U-Net behind a small 4-camera encoder
    paper = make_config("paper")
    configs = {
        "reference 128/256/512 (state)": ref,
        "cpu preset (state)": cpu,
        "cpu-image preset (image)": cpu_image,
        "paper preset (image)": paper,
    }

    print("\n== parameters ==")
    for name, cfg in configs.items():
        p = _policy(cfg)
        print(
            f"{name:32s} total {count_parameters(p):>12,d}   unet {count_parameters(p.unet):>12,d}"
            f"   obs encoder {count_parameters(p.obs_encoder):>11,d}"
        )

    print("\n== training (full step incl. EMA) ==")
    results = {}
    for name, cfg, B, steps in [
        ("reference 128/256/512 (state)", ref, 64, 3),
        ("cpu preset (state)", cpu, 64, 5),
        ("cpu preset (state)", cpu, 256, 3),
        ("cpu-image preset (image)", cpu_image, 64, 3),
        ("paper preset (image)", paper, 8, 1),
    ] + ([("paper preset (image)", paper, B, 1) for B in (64, 256)] if args.full else []):
        rate, dt = train_rate(cfg, B, steps)
        results[(name, B)] = dt
        print(f"{name:32s} batch {B:3d}: {rate:8.1f} samples/s  {dt:7.3f} s/step")
    if not args.full:
        print(f"{'paper preset (image)':32s} batch 64/256: not run (--full)")
    r = results[("reference 128/256/512 (state)", 64)] / results[("cpu preset (state)", 64)]
    print(f"cpu preset step is {r:.1f}x faster than the reference width at batch 64")
    r = results[("cpu-image preset (image)", 64)] / results[("cpu preset (state)", 64)]
    n = cpu_image.train.num_steps
    print(
        f"cpu-image step is {r:.1f}x the cpu preset's at batch 64: its {n} steps take "
        f"{n * results[('cpu-image preset (image)', 64)] / 3600:.1f} h at this rate "
        f"(the preset trains with torch_threads {cpu_image.train.torch_threads})"
    )

    print("\n== inference latency per chunk, batch 1 ==")
    for name, cfg in configs.items():
        p = _policy(cfg)
        image = cfg.obs.mode == "image"
        row = []
        # DDIM-25 is the cpu preset's default (10 steps leave enough noise to drop the box)
        for sampler, n in [("ddim", 10), ("ddim", 16), ("ddim", 25), ("ddpm", 100)]:
            if image and n == 100 and not args.full:
                enc, step = encode_and_step(p)
                lat, how = enc + 100 * step, "*"
            else:
                lat = chunk_latency(p, sampler, n, 1 if image or n == 100 else 5)
                how = ""
            ok = "real-time" if lat < ACTION_HORIZON_S else "TOO SLOW"
            row.append(f"{sampler.upper()}-{n}: {lat * 1e3:8.1f} ms{how} ({ok})")
        print(f"{name:32s} " + "  ".join(row))
    print("* encoder + 100 x denoiser step, both measured")
    print(
        f"\n(action horizon {ACTION_HORIZON_S} s; bench took {time.perf_counter() - t_start:.0f} s;"
        f" load average now {os.getloadavg()[0]:.1f}; cameras {list(CAMERAS)} at {HW[0]}x{HW[1]})"
    )


if __name__ == "__main__":
    main()
