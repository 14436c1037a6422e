"""Policy implementations behind `interface.Policy`: the trained checkpoint, and the factory.

Policies are built inside each worker process by a picklable factory (`policy_factory`), so a
spawn-context pool can construct them; `reset(seed)` makes every trial a function of its seed.
"""

from __future__ import annotations

import dataclasses
import functools
from collections.abc import Callable, Sequence
from pathlib import Path

import numpy as np

from control.vocab import OBS_BOX_POSE, OBS_JOINTS, OBS_PREV_GRIP
from worker.evaluation import baselines
from worker.evaluation.execution import OBS_HELD
from worker.evaluation.interface import Chunk, Obs, Policy
from worker.robot.kinematics import X_LR

STATE_KEYS = {OBS_JOINTS: 14, OBS_PREV_GRIP: 2, OBS_BOX_POSE: 7}  # the env's state widths


class CheckpointPolicy:
    """A trained checkpoint through `PolicyRunner` (EMA weights, DDIM as configured).

    torch runs with `torch_threads` threads (1 by default: the process also runs physics, and
    two busy threads on a shared core collapse, docs/pitfalls.md). The sampler's generator is
    re-seeded from the trial seed at `reset`, so a trial re-runs identically.

    `guidance` (GuidanceConfig fields): predictions made from a held observation (`OBS_HELD`)
    are sampled toward X_LR_ref = X_LR of that observation's joints (worker/policy/guidance.py).
    """

    def __init__(
        self,
        path: str | Path,
        device: str = "cpu",
        num_inference_steps: int | None = None,
        torch_threads: int = 1,
        guidance: dict | None = None,
    ) -> None:
        import torch

        from worker.policy.guidance import GuidanceConfig
        from worker.policy.infer import PolicyRunner

        if torch_threads > 0:
            torch.set_num_threads(torch_threads)
        self.runner = PolicyRunner.from_checkpoint(
            path, device=device, num_inference_steps=num_inference_steps, seed=0
        )
        spec = self.runner.spec
        bad = [
            f"{k} ({w})" for k, w in spec.lowdim if STATE_KEYS.get(k) != w
        ]  # the env's state observations and their widths
        if bad:
            raise ValueError(f"checkpoint {path} needs observations the env lacks: {bad}")
        cfg = self.runner.policy.cfg
        self.name = f"checkpoint:{Path(path).name}"
        self.path = str(path)
        self.n_obs_steps = cfg.n_obs_steps
        self.n_action_steps = cfg.n_action_steps
        self.horizon = cfg.horizon
        self.cameras = tuple((k, tuple(hw)) for k, hw in spec.cameras)
        self._keys = [k for k, _ in spec.lowdim] + [k for k, _ in spec.cameras]
        self.guidance = GuidanceConfig(**guidance) if guidance else None
        self.n_guided = 0

    @property
    def trial_info(self) -> dict:
        if self.guidance is None:
            return {}
        return {"guidance": dataclasses.asdict(self.guidance), "n_guided": self.n_guided}

    def reset(self, seed: int) -> None:
        self.runner.generator.manual_seed(int(seed))
        self.n_guided = 0

    def predict(self, obs_history: Sequence[Obs]) -> Chunk:
        from worker.policy.guidance import ConstraintGuidance

        obs = {k: np.stack([o[k] for o in obs_history]) for k in self._keys}
        last = obs_history[-1]
        guide = None
        if self.guidance is not None and self.guidance.scale > 0 and bool(last.get(OBS_HELD)):
            guide = ConstraintGuidance(self.guidance, X_LR(last[OBS_JOINTS]))
            self.n_guided += 1
        chunk = self.runner.predict(obs, guide)
        return Chunk(np.asarray(chunk), float(last["t"]))


def policy_factory(kind: str, **kwargs) -> Callable[[], Policy]:
    """Picklable zero-argument factory: "checkpoint" (path=...), "scripted", or "hold"."""
    classes: dict[str, type] = {
        "checkpoint": CheckpointPolicy,
        "scripted": baselines.ScriptedPolicy,
        "hold": baselines.HoldPolicy,
    }
    if kind not in classes:
        raise ValueError(f"unknown policy kind {kind!r}; choose from {sorted(classes)}")
    return functools.partial(classes[kind], **kwargs)
