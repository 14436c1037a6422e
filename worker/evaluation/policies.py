"""The `Policy` interface the rollout harness drives, and its trained-checkpoint implementation.

A policy sees the last `n_obs_steps` observations (oldest first; each an env observation dict
plus "t", the simulated time in s) and returns a `Chunk`: `horizon` actions (16,) where row i
is the target for time t_obs - (n_obs_steps - 1) / hz + i / hz (Diffusion Policy's alignment),
so the harness executes rows [n_obs_steps - 1 : n_obs_steps - 1 + n_action_steps].

Policies are built inside each worker process by a picklable factory (`policy_factory`), so a
spawn-context pool can construct them; `reset(seed)` makes every trial a function of its seed.
"""

from __future__ import annotations

import functools
from collections.abc import Callable, Mapping, Sequence
from pathlib import Path
from typing import NamedTuple, Protocol, runtime_checkable

import numpy as np

Obs = Mapping[str, np.ndarray]
STATE_KEYS = {"joints": 14, "prev_grip": 2, "box_pose": 7}


class Chunk(NamedTuple):
    """actions (horizon, 16) and the time (s) of the most recent observation it used."""

    actions: np.ndarray
    t_obs: float


@runtime_checkable
class Policy(Protocol):
    name: str
    n_obs_steps: int
    n_action_steps: int
    horizon: int
    cameras: tuple[tuple[str, tuple[int, int]], ...]  # (name, (H, W)) the env must render

    def reset(self, seed: int) -> None: ...

    def predict(self, obs_history: Sequence[Obs]) -> Chunk: ...


class CheckpointPolicy:
    """A trained checkpoint through `PolicyRunner` (EMA weights, DDIM as configured).

    torch runs with `torch_threads` threads (1 by default: the process also runs physics, and
    two busy threads on a shared core collapse, PITFALLS.md). The sampler's generator is
    re-seeded from the trial seed at `reset`, so a trial re-runs identically.
    """

    def __init__(
        self,
        path: str | Path,
        device: str = "cpu",
        num_inference_steps: int | None = None,
        torch_threads: int = 1,
    ) -> None:
        import torch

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

    def reset(self, seed: int) -> None:
        self.runner.generator.manual_seed(int(seed))

    def predict(self, obs_history: Sequence[Obs]) -> Chunk:
        obs = {k: np.stack([o[k] for o in obs_history]) for k in self._keys}
        chunk = self.runner.predict(obs)
        return Chunk(np.asarray(chunk), float(obs_history[-1]["t"]))


def policy_factory(kind: str, **kwargs) -> Callable[[], Policy]:
    """Picklable zero-argument factory: "checkpoint" (path=...), "scripted", or "hold"."""
    from worker.evaluation import baselines

    classes: dict[str, type] = {
        "checkpoint": CheckpointPolicy,
        "scripted": baselines.ScriptedPolicy,
        "hold": baselines.HoldPolicy,
    }
    if kind not in classes:
        raise ValueError(f"unknown policy kind {kind!r}; choose from {sorted(classes)}")
    return functools.partial(classes[kind], **kwargs)
