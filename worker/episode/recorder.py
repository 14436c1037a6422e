"""The one recorder: policy-rate knots, the teleop-rate stream, lock intervals and lock errors.

Knots at the policy rate (10 Hz): observation o_k at t_k = t0 + k / policy_hz, and action
a_k = the command in force at t_{k+1} (joint targets + grippers), so replaying a_k through
`apply(a_k)` from o_k reproduces the episode's command stream at the knots. The knot is taken
before the tick that starts at t_k is commanded. Every tick adds a stream row (the intent as
commanded, and the joint command). Lock errors against the relative pose X_LR latched at
engage: commanded (FK of every locked joint command) and measured (tool frames of the robot at
each locked knot). Times in the episode are relative to the recording's start.
"""

from __future__ import annotations

import math

import numpy as np

from control.vocab import ACTIONS, OBS_JOINTS, TELEOP_PREFIX
from worker.data.episode import Episode
from worker.episode.commander import ENGAGED, RELEASED, Commander, CommandResult
from worker.episode.intent import AnyIntent, Intent
from worker.episode.robot import Robot
from worker.robot import fastse3
from worker.robot.geometry import inverse, matrix_to_quat_xyzw, pose_error
from worker.robot.kinematics import X_LR

KNOT_KEYS = ("p_WG", "quat_WG", "psi", "lock", "control_arm", "grip")  # stream -> teleop_*


def _matrices(X_WG: np.ndarray | tuple) -> np.ndarray:
    return X_WG if isinstance(X_WG, np.ndarray) else np.stack([fastse3.to_matrix(T) for T in X_WG])


class Recorder:
    def __init__(
        self, robot: Robot, policy_hz: float = 10.0, teleop_hz: float = 100.0, images: bool = False
    ) -> None:
        self.robot = robot
        self.policy_hz = policy_hz
        self.teleop_hz = teleop_hz
        self.images = images
        self._obs: dict[str, list] = {}
        self._actions: list[np.ndarray] = []
        self._rows: list[AnyIntent] = []
        self._locked: list[bool] = []
        self._control_arm: list[int] = []
        self._q_cmd: list[np.ndarray] = []
        self.lock_intervals: list[list[float]] = []
        self.ik_failures = 0
        self.lock_holds = 0
        self.failures_by_phase: dict[str, int] = {}
        self._cmd_lock_err: list[tuple[float, float]] = []
        self._meas_lock_err: list[tuple[float, float]] = []
        self.t0 = 0.0
        self._next_knot = 0.0

    @property
    def n_samples(self) -> int:
        return len(self._obs.get(OBS_JOINTS, []))

    @property
    def n_ticks(self) -> int:
        return len(self._rows)

    def first_observation(self) -> dict[str, np.ndarray]:
        return {k: v[0] for k, v in self._obs.items()}

    # ------------------------------------------------------------------ the loop's calls
    def start(self, commander: Commander) -> None:
        """Recording starts now (the first knot is due at once)."""
        self.t0 = self._next_knot = self.robot.time
        self.robot.start_outcome()
        if commander.locked:
            self.lock_intervals.append([0.0, math.nan])

    def knot(self, latch: np.ndarray | None) -> dict[str, np.ndarray] | None:
        """If a knot is due: close the previous window (its action is the command now) and
        observe; `latch`: the lock's X_LR before this tick (None unlocked)."""
        robot = self.robot
        if robot.time < self._next_knot - 1e-9:
            return None
        if self._obs:
            self._actions.append(robot.command)
        obs = robot.observe(images=self.images)
        for k, v in obs.items():
            self._obs.setdefault(k, []).append(v)
        self._next_knot += 1.0 / self.policy_hz
        if latch is not None:
            Xl, Xr = robot.tool_poses_measured()
            self._meas_lock_err.append(pose_error(latch, inverse(Xl) @ Xr))
        return obs

    def tick(self, intent: AnyIntent, result: CommandResult) -> None:
        """One commanded tick (before the robot runs it)."""
        t = self.robot.time - self.t0
        if result.event == ENGAGED:
            self.lock_intervals.append([t, math.nan])
        elif result.event == RELEASED:
            self._close_interval(t)
        self._rows.append(intent)
        self._locked.append(result.locked)
        self._control_arm.append(result.control_arm)
        self._q_cmd.append(np.array(result.q, dtype=float))
        for where, status in result.failures():
            if where == "lock":
                self.lock_holds += 1
            else:
                self.ik_failures += 1
            key = f"{intent.phase}:{where}:{status.name}"
            self.failures_by_phase[key] = self.failures_by_phase.get(key, 0) + 1
        if result.locked:
            self._cmd_lock_err.append(pose_error(result.latch, X_LR(result.q)))

    def finish(self) -> None:
        """Close the last window and any open lock interval."""
        if len(self._actions) < self.n_samples:
            self._actions.append(self.robot.command)
        self._close_interval(self.robot.time - self.t0)

    def _close_interval(self, t: float) -> None:
        if self.lock_intervals and math.isnan(self.lock_intervals[-1][1]):
            self.lock_intervals[-1][1] = t

    # ------------------------------------------------------------------ the episode
    def lock_error_attrs(self) -> dict:
        """Failure counts and lock errors (commanded and measured) against the latched X_LR."""
        cmd = np.asarray(self._cmd_lock_err) if self._cmd_lock_err else np.zeros((1, 2))
        meas = np.asarray(self._meas_lock_err) if self._meas_lock_err else np.zeros((1, 2))
        return {
            "ik_failures": self.ik_failures,
            "lock_holds": self.lock_holds,
            "cmd_lock_error_max": {"pos": float(cmd[:, 0].max()), "rot": float(cmd[:, 1].max())},
            "meas_lock_error": {
                "pos_max": float(meas[:, 0].max()),
                "rot_max": float(meas[:, 1].max()),
                "pos_mean": float(meas[:, 0].mean()),
                "rot_mean": float(meas[:, 1].mean()),
            },
        }

    def stream(self) -> dict[str, np.ndarray]:
        """The teleop-rate rows; target columns (p_WG, quat_WG, psi) when every intent was
        Cartesian."""
        rows = self._rows
        n = len(rows)
        ts = [r.t for r in rows]
        st: dict[str, np.ndarray] = {
            "t": np.asarray(
                [(k + 1) / self.teleop_hz if t is None else t for k, t in enumerate(ts)]
            )  # fmt: skip
        }
        cartesian = [isinstance(r, Intent) for r in rows]
        if all(cartesian):
            X = np.stack([_matrices(r.X_WG) for r in rows])
            st["p_WG"] = X[:, :, :3, 3].copy()
            st["quat_WG"] = matrix_to_quat_xyzw(X[:, :, :3, :3])
            st["psi"] = np.array([r.psi for r in rows])
        elif any(cartesian):
            raise ValueError("a recording mixes Cartesian and joint intents")
        st["lock"] = np.array(self._locked, dtype=bool)
        st["control_arm"] = np.array(self._control_arm, dtype=np.int8)
        st["grip"] = np.array([r.grip for r in rows]).reshape(n, 2)
        st["q_cmd"] = np.asarray(self._q_cmd)
        st["phase"] = np.array([r.phase for r in rows])
        return st

    def episode(self, attrs: dict | None = None) -> Episode:
        """The recording as an Episode (after `finish`); `attrs`: the source's own (seed,
        distribution, box start, ...), merged under the recorder's."""
        if not self._rows:
            raise ValueError("nothing recorded")
        data = {k: np.asarray(v) for k, v in self._obs.items()}
        data[ACTIONS] = np.asarray(self._actions)
        st = self.stream()
        if "p_WG" in st:  # the operator's command at the start of each knot window
            T = len(data[OBS_JOINTS])
            idx = np.minimum(
                np.searchsorted(st["t"], np.arange(T) / self.policy_hz + 1e-9), len(st["t"]) - 1
            )
            for k in KNOT_KEYS:
                data[f"{TELEOP_PREFIX}{k}"] = st[k][idx]
        ctrl = st["control_arm"][st["lock"]]
        common = {
            "outcome": self.robot.verdict(),
            "lock_intervals": [[float(a), float(b)] for a, b in self.lock_intervals],
            "control_arm": int(ctrl[0]) if len(ctrl) else None,
            "policy_hz": self.policy_hz,
            "teleop_hz": self.teleop_hz,
            "duration": float(self.robot.time - self.t0),
            **self.lock_error_attrs(),
        }
        return Episode(data, st, {**(attrs or {}), **common})
