"""Teleop command stream: what a teleoperator (or the scripted expert) sends at the teleop rate.

Per tick k (at `t[k]`, teleop rate 100 Hz): an end-effector target X_WG per arm (top-down tool
frame G, worker.robot.model), the SEW angle psi per arm, the transform-lock flag with its
control arm, and the gripper command per arm (0 open .. 1 closed). While `lock[k]` is True
the subordinate arm's target is ignored: the TransformLock derives it from the control arm's
target and the relative pose frozen when the lock engaged.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from worker.episode.intent import Intent


@dataclass
class TeleopStream:
    """Arrays over N ticks: t (N,), X_WG (N, 2, 4, 4), psi (N, 2), lock (N,) bool,
    control_arm (N,) int (0 left, 1 right; meaningful while locked), grip (N, 2), phase (N,) str.
    """

    t: np.ndarray
    X_WG: np.ndarray
    psi: np.ndarray
    lock: np.ndarray
    control_arm: np.ndarray
    grip: np.ndarray
    phase: np.ndarray

    def __len__(self) -> int:
        return len(self.t)

    def intent(self, k: int) -> Intent:
        """Tick k as an operator intent."""
        return Intent(
            self.X_WG[k], self.psi[k], self.grip[k], bool(self.lock[k]),
            int(self.control_arm[k]), str(self.phase[k]), float(self.t[k]),
        )  # fmt: skip
