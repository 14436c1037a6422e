"""The robot the episode loop drives: the simulated arms today, the hardware next.

Kept as small as the loop needs (like LeRobot's Robot): read the observation, send a command
for a duration (first-order hold from the previous one), the clock, the command in force, the
measured tool frames (lock error), and the episode outcome over a recording.
"""

from __future__ import annotations

from abc import ABC, abstractmethod

import numpy as np

from worker.sim.env import BimanualBoxEnv
from worker.sim.outcome import OutcomeMonitor


class Robot(ABC):
    @property
    @abstractmethod
    def time(self) -> float:
        """Robot clock (s) at the end of the last command."""

    @property
    @abstractmethod
    def command(self) -> np.ndarray:
        """The command in force (16,): q_left(7), q_right(7), grip_left, grip_right."""

    @abstractmethod
    def observe(self, images: bool = False) -> dict[str, np.ndarray]:
        """joints (14,), prev_grip (2,), box_pose (7,) where known, camera images if asked."""

    @abstractmethod
    def apply(self, command: np.ndarray, duration: float) -> None:
        """Move to `command` (16,) over `duration` s, interpolating from the previous one."""

    @abstractmethod
    def tool_poses_measured(self) -> tuple[np.ndarray, np.ndarray]:
        """(X_WGl, X_WGr) of the tool frames from the measured joint state."""

    @abstractmethod
    def start_outcome(self) -> None:
        """Judge the episode's outcome from now on (a recording's start)."""

    @abstractmethod
    def verdict(self) -> dict:
        """The outcome since `start_outcome` (Verdict.to_dict, times relative to its start)."""


class SimRobot(Robot):
    """The PyBullet arms of a `BimanualBoxEnv` (reset and box placement stay the env's)."""

    def __init__(self, env: BimanualBoxEnv) -> None:
        self.env = env
        self._t0 = env.scene.sim_time

    @property
    def time(self) -> float:
        return self.env.time

    @property
    def command(self) -> np.ndarray:
        return self.env.command

    def observe(self, images: bool = False) -> dict[str, np.ndarray]:
        return self.env.observe(images=images)

    def apply(self, command: np.ndarray, duration: float) -> None:
        self.env.apply(command, duration)

    def tool_poses_measured(self) -> tuple[np.ndarray, np.ndarray]:
        return self.env.scene.tool_poses_measured()

    def start_outcome(self) -> None:
        env = self.env
        env.monitor = OutcomeMonitor(env.scene)
        env.monitor.sample()
        self._t0 = env.scene.sim_time

    def verdict(self) -> dict:
        v = self.env.verdict().to_dict()
        t0 = self._t0
        for key in ("t_lift", "t_placed"):
            if v[key] is not None:
                v[key] -= t0
        v["t_contact_lost"] = [None if t is None else t - t0 for t in v["t_contact_lost"]]
        return v
