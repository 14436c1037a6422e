"""The sweep behind the `cpu-image` preset: training step time of image encoders (4 cameras,
the `cpu` U-Net behind them) against the `cpu` state preset measured just before each row.

    .venv/bin/python bench/sweep_image_encoder.py [--threads 1] [--only conv,48px]

Each row: a full batch-64 training step on random 96-px frames (loss, backward, clip, AdamW,
EMA; bench_policy.train_rate), the DDIM-25 chunk latency and the parameter counts. On a shared
machine compare the ratios, not the seconds (docs/results.md, "The image preset").
"""

from __future__ import annotations

import argparse
import os
import sys
from pathlib import Path
from typing import Any

import torch

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
sys.path.insert(0, str(Path(__file__).resolve().parent))

from bench_policy import _policy, chunk_latency, train_rate  # noqa: E402

from control.policy_config import PolicyConfig, make_config  # noqa: E402
from control.vocab import CAMERA_NAMES, OBS_JOINTS, OBS_PREV_GRIP  # noqa: E402
from worker.policy.nets import count_parameters  # noqa: E402

GRID: list[tuple[str, dict[str, Any]]] = [
    ("resnet18 w8 96px shared", {"trunk": "resnet18", "width": 8, "shared": True}),
    ("resnet18 w8 64px shared", {"trunk": "resnet18", "width": 8, "shared": True, "resize": 64}),
    ("resnet18 w8 48px shared", {"trunk": "resnet18", "width": 8, "shared": True, "resize": 48}),
    ("conv w8 96px shared", {"trunk": "conv", "width": 8, "shared": True}),
    ("conv w8 64px shared", {"trunk": "conv", "width": 8, "shared": True, "resize": 64}),
    ("conv w16 64px per-camera", {"trunk": "conv", "width": 16, "resize": 64}),
    ("conv w8 48px shared", {"trunk": "conv", "width": 8, "shared": True, "resize": 48}),
    ("conv w16 48px per-camera (cpu-image)", {"trunk": "conv", "width": 16, "resize": 48}),
]


def image_config(encoder: dict[str, Any]) -> PolicyConfig:
    obs = {"mode": "image", "lowdim_keys": [OBS_JOINTS, OBS_PREV_GRIP], "cameras": CAMERA_NAMES}
    return make_config("cpu", {"obs": obs, "encoder": encoder})


def row(name: str, cfg: PolicyConfig, steps: int) -> float:
    _, dt = train_rate(cfg, 64, steps)
    policy = _policy(cfg)
    latency = chunk_latency(policy, "ddim", 25, 3)
    enc = count_parameters(policy.obs_encoder) / 1e6
    print(f"{name:40s} {dt:6.3f} s/step  DDIM-25 {1e3 * latency:5.0f} ms  "
          f"{count_parameters(policy) / 1e6:5.2f} M params ({enc:.3f} M encoder)  "
          f"load {os.getloadavg()[0]:.1f}", flush=True)  # fmt: skip
    return dt


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--threads", type=int, default=1)
    ap.add_argument("--only", default="", help="comma-separated substrings of row names")
    args = ap.parse_args()
    torch.set_num_threads(args.threads)
    only = [s for s in args.only.split(",") if s]
    for name, encoder in GRID:
        if only and not any(s in name for s in only):
            continue
        base = row("  cpu state (adjacent baseline)", make_config("cpu"), 3)
        dt = row(name, image_config(encoder), 3)
        print(f"  ratio to the adjacent state step: {dt / base:.2f}x", flush=True)


if __name__ == "__main__":
    main()
