"""PolicyRunner: a checkpoint's EMA policy as a function of the last observations.

    runner = PolicyRunner.from_checkpoint(path, expected_spec=env_spec)
    chunk = runner.predict({"joints": (2, 14), "prev_grip": (2, 2), "box_pose": (2, 7)})
    todo = chunk[runner.action_window]   # the n_action_steps actions to execute now

`chunk` is (horizon, 16): row i is the target for time t - (n_obs_steps - 1) + i, so the
executable actions start at row n_obs_steps - 1 (Diffusion Policy's convention).
"""

from __future__ import annotations

from collections.abc import Mapping
from pathlib import Path

import numpy as np
import torch

from worker.policy.checkpoint import Checkpoint, load_policy
from worker.policy.guidance import ConstraintGuidance
from worker.policy.policy import DiffusionPolicy, ObsActionSpec
from worker.policy.train import resolve_device


class PolicyRunner:
    def __init__(
        self,
        policy: DiffusionPolicy,
        checkpoint: Checkpoint | None = None,
        num_inference_steps: int | None = None,
        sampler: str | None = None,
        seed: int | None = 0,
    ) -> None:
        self.policy = policy.eval()
        self.checkpoint = checkpoint
        self.num_inference_steps = num_inference_steps
        self.sampler = sampler
        self.generator = torch.Generator().manual_seed(seed) if seed is not None else None
        cfg = policy.cfg
        start = cfg.n_obs_steps - 1
        self.action_window = slice(start, start + cfg.n_action_steps)

    @classmethod
    def from_checkpoint(
        cls,
        path: str | Path,
        expected_spec: ObsActionSpec | None = None,
        device: str = "auto",
        num_inference_steps: int | None = None,
        sampler: str | None = None,
        seed: int | None = 0,
    ) -> PolicyRunner:
        """EMA weights; refuses a checkpoint whose spec differs from `expected_spec`."""
        policy, ckpt = load_policy(path, expected_spec, "ema", resolve_device(device))
        return cls(policy, ckpt, num_inference_steps, sampler, seed)

    @property
    def spec(self) -> ObsActionSpec:
        return self.policy.spec

    @property
    def n_obs_steps(self) -> int:
        return self.policy.cfg.n_obs_steps

    def predict(
        self, obs: Mapping[str, np.ndarray], guidance: ConstraintGuidance | None = None
    ) -> np.ndarray:
        """(n_obs_steps, ...) per key (oldest first) -> (horizon, action_dim) float32 chunk;
        `guidance`: sample toward the grasp constraint (guidance.py)."""
        batch = {}
        keys = [k for k, _ in self.spec.lowdim] + [k for k, _ in self.spec.cameras]
        missing = [k for k in keys if k not in obs]
        if missing:
            raise ValueError(f"observation lacks {missing}; the policy needs {keys}")
        for k in keys:
            v = np.asarray(obs[k])
            if v.shape[0] != self.n_obs_steps:
                raise ValueError(f"{k}: need the last {self.n_obs_steps} steps, got {v.shape}")
            batch[k] = torch.from_numpy(np.ascontiguousarray(v))[None]
        return self.predict_batch(batch, guidance)[0]

    def predict_batch(
        self, obs: Mapping[str, torch.Tensor], guidance: ConstraintGuidance | None = None
    ) -> np.ndarray:
        """Batched variant: obs[key] (B, n_obs_steps, ...) -> (B, horizon, action_dim)."""
        out = self.policy.predict_action(
            obs, self.num_inference_steps, self.sampler, generator=self.generator,
            guidance=guidance,
        )  # fmt: skip
        return out.cpu().numpy().astype(np.float32)
