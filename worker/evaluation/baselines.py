"""Baseline policies behind the same `Policy` interface as a trained checkpoint.

`ScriptedPolicy` checks the harness itself: at a trial's first prediction it reads the box start
from the observation, runs the scripted demonstrator for that box and the trial seed in a
private planning env (the demonstrator's pushes are closed-loop on physics, so its command
stream cannot be planned without it), and then serves the recorded 10 Hz joint/gripper commands
as chunks aligned like a policy's: row i of the chunk predicted at t_k is the command for
t_{k-1+i} (the demo's action a_{k-1+i}, padded with its last/first command at the ends). If the
harness executes windows and holds correctly, the trial replays the demonstration.

Adapter note: `Demonstrator` only runs whole episodes, so this plans the whole episode up front
rather than stepping the demonstrator one policy tick at a time.

`HoldPolicy` keeps the initial posture with open grippers: the trivial lower bound (outcome IV)
and a cheap policy for harness tests.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from control.vocab import ACTIONS, OBS_BOX_POSE, OBS_JOINTS
from control.world import DEFAULT_WORLD, WORLDS, WorldConfig
from worker.evaluation.interface import Chunk, Obs


class ScriptedPolicy:
    name = "scripted"
    n_obs_steps = 2
    n_action_steps = 8
    horizon = 16
    cameras: tuple = ()

    def __init__(self, world: WorldConfig | None = None) -> None:
        """`world`: where the demonstrator plans (default: the default world, whatever world
        the trial runs in)."""
        from worker.demos.expert import Demonstrator, ExpertConfig
        from worker.sim.world import make_env

        world = world or WORLDS[DEFAULT_WORLD]
        self.hz = world.rates.policy_hz
        self._demo = Demonstrator(
            make_env(world, images=False), ExpertConfig(policy_hz=self.hz, images=False)
        )
        self._seed = 0
        self._actions: np.ndarray | None = None
        self.trial_info: dict = {}

    def reset(self, seed: int) -> None:
        self._seed = int(seed)
        self._actions = None
        self.trial_info = {}

    def _plan(self, box_pose7: np.ndarray) -> np.ndarray:
        from worker.sim.scene import BoxPose2D

        ep = self._demo.run(seed=self._seed, box=BoxPose2D.from_pose7(box_pose7))
        self.trial_info = {
            "plan_outcome": ep.outcome,
            "plan_steps": int(len(ep.data[ACTIONS])),
            "pushed": bool(ep.attrs["pushed"]),
        }
        return np.asarray(ep.data[ACTIONS], dtype=np.float64)

    def predict(self, obs_history: Sequence[Obs]) -> Chunk:
        last = obs_history[-1]
        if OBS_BOX_POSE not in last:
            raise ValueError(f"the scripted baseline needs state observations ({OBS_BOX_POSE})")
        if self._actions is None:
            self._actions = self._plan(obs_history[0][OBS_BOX_POSE])
        t = float(last["t"])
        k = round(t * self.hz)
        first = k - (self.n_obs_steps - 1)
        rows = np.clip(np.arange(first, first + self.horizon), 0, len(self._actions) - 1)
        return Chunk(self._actions[rows].copy(), t)

    def close(self) -> None:
        self._demo.env.close()


class HoldPolicy:
    """Every knot is the first observed posture with both grippers open."""

    name = "hold"
    n_obs_steps = 2
    n_action_steps = 8
    horizon = 16
    cameras: tuple = ()

    def __init__(self) -> None:
        self._q0: np.ndarray | None = None

    def reset(self, seed: int) -> None:
        self._q0 = None

    def predict(self, obs_history: Sequence[Obs]) -> Chunk:
        if self._q0 is None:
            self._q0 = np.asarray(obs_history[0][OBS_JOINTS], dtype=np.float64).copy()
        row = np.concatenate([self._q0, np.zeros(2)])
        return Chunk(np.tile(row, (self.horizon, 1)), float(obs_history[-1]["t"]))
