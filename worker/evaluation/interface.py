"""The `Policy` interface the rollout harness drives.

A policy sees the last `n_obs_steps` observations (oldest first; each an env observation dict
plus "t", the simulated time in s) and returns a `Chunk`: `horizon` actions (16,) where row i
is the target for time t_obs - (n_obs_steps - 1) / hz + i / hz (Diffusion Policy's alignment),
so the harness executes rows [n_obs_steps - 1 : n_obs_steps - 1 + n_action_steps].

Kept apart from the implementations (policies.py: checkpoints, baselines.py: scripted, hold) so
that each of them depends on the interface and none on another.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import NamedTuple, Protocol, runtime_checkable

import numpy as np

Obs = Mapping[str, np.ndarray]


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
