"""Writing teleop streams (`worker.episode.stream.TeleopStream`) for the scripted expert.

`StreamBuilder` writes streams from waypoints with minimum-jerk timing; everything planned is
top-down with a yaw, which keeps the plan readable (`top_down`).
"""

from __future__ import annotations

import math

import numpy as np

from control.vocab import LEFT, RIGHT
from worker.episode.stream import TeleopStream


def top_down(p: np.ndarray, yaw: float) -> np.ndarray:
    """X_WG with G z pointing down and G x along (cos yaw, sin yaw, 0)."""
    c, s = math.cos(yaw), math.sin(yaw)
    X = np.eye(4)
    X[:3, :3] = [[c, s, 0.0], [s, -c, 0.0], [0.0, 0.0, -1.0]]  # columns x, y = z cross x, z
    X[:3, 3] = p
    return X


def min_jerk(s: np.ndarray) -> np.ndarray:
    return s * s * s * (10.0 - 15.0 * s + 6.0 * s * s)


class StreamBuilder:
    """Appends ticks; state = per-arm (position, yaw), psi, grip, lock. Moves are min-jerk."""

    def __init__(self, p: np.ndarray, yaw: np.ndarray, psi: np.ndarray, t0: float, hz: float):
        self.p = np.array(p, dtype=float).reshape(2, 3)
        self.yaw = np.array(yaw, dtype=float).reshape(2)
        self.psi = np.array(psi, dtype=float).reshape(2)
        self.grip = np.zeros(2)
        self.lock = False
        self.control_arm = LEFT
        self.dt = 1.0 / hz
        self.t = t0
        self._rows: list[tuple] = []

    def _emit(self, p: np.ndarray, yaw: np.ndarray, psi: np.ndarray, grip: np.ndarray, phase: str):
        self.t += self.dt
        X = np.stack([top_down(p[a], float(yaw[a])) for a in (LEFT, RIGHT)])
        self._rows.append((self.t, X, psi.copy(), self.lock, self.control_arm, grip.copy(), phase))

    def move(self, p1, yaw1, duration: float, phase: str, psi1=None, grip1=None) -> None:
        """Both arms to (p1 (2, 3), yaw1 (2,)) in `duration` s; psi and grip blend along."""
        p0, y0, s0, g0 = self.p.copy(), self.yaw.copy(), self.psi.copy(), self.grip.copy()
        p1 = np.array(p1, dtype=float).reshape(2, 3)
        dy = np.array(
            [math.remainder(float(a - b), 2 * math.pi) for a, b in zip(yaw1, y0, strict=True)]
        )
        s1 = s0 if psi1 is None else np.array(psi1, dtype=float)
        g1 = g0 if grip1 is None else np.array(grip1, dtype=float)
        n = max(1, round(duration / self.dt))
        for k in range(1, n + 1):
            s = float(min_jerk(np.asarray(k / n)))
            self._emit(p0 + s * (p1 - p0), y0 + s * dy, s0 + s * (s1 - s0), g0 + s * (g1 - g0),
                       phase)  # fmt: skip
        self.p, self.yaw, self.psi, self.grip = p1, y0 + dy, s1, g1  # own copies

    def move_rigid(self, centre1, yaw1: float, duration: float, phase: str, psi1=None) -> None:
        """Move both grippers as one rigid body (the held box): the midpoint frame M goes to
        (centre1, yaw1) with min-jerk timing, rotating about M's z; grippers keep their
        offsets in M. Used for locked transport (the lock overrides the subordinate)."""
        m0 = self.p.mean(axis=0)
        d = self.p[1] - self.p[0]
        a0 = math.atan2(d[1], d[0])  # M's x axis: left -> right gripper
        half = 0.5 * np.linalg.norm(d[:2])
        off_z = d[2] / 2
        rel = self.yaw - a0  # gripper yaws relative to M
        dyaw = math.remainder(yaw1 - a0, 2 * math.pi)
        c1 = np.asarray(centre1, dtype=float)
        s0, s1 = self.psi.copy(), (self.psi if psi1 is None else np.asarray(psi1, dtype=float))
        n = max(1, round(duration / self.dt))
        for k in range(1, n + 1):
            s = float(min_jerk(np.asarray(k / n)))
            m = m0 + s * (c1 - m0)
            a = a0 + s * dyaw
            u = np.array([math.cos(a), math.sin(a), 0.0])
            p = np.stack([m - half * u - [0, 0, off_z], m + half * u + [0, 0, off_z]])
            self._emit(p, a + rel, s0 + s * (s1 - s0), self.grip, phase)
        u = np.array([math.cos(a0 + dyaw), math.sin(a0 + dyaw), 0.0])
        self.p = np.stack([c1 - half * u - [0, 0, off_z], c1 + half * u + [0, 0, off_z]])
        self.yaw = a0 + dyaw + rel
        self.psi = s1

    def hold(self, duration: float, phase: str, grip1=None) -> None:
        self.move(self.p, self.yaw, duration, phase, grip1=grip1)

    def set_lock(self, on: bool, control_arm: int = LEFT) -> None:
        self.lock = on
        self.control_arm = control_arm

    def build(self) -> TeleopStream:
        r = self._rows
        return TeleopStream(
            t=np.array([x[0] for x in r]),
            X_WG=np.array([x[1] for x in r]).reshape(-1, 2, 4, 4),
            psi=np.array([x[2] for x in r]).reshape(-1, 2),
            lock=np.array([x[3] for x in r], dtype=bool),
            control_arm=np.array([x[4] for x in r], dtype=np.int8),
            grip=np.array([x[5] for x in r]).reshape(-1, 2),
            phase=np.array([x[6] for x in r]),
        )
