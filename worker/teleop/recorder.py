"""Record a live teleop session as an episode with exactly the scripted demos' schema.

The timing mirrors `worker.demos.execute.Executor.run` tick for tick: before a tick, if a
10 Hz knot is due, the previous window's action (the command in force now) is closed and the
observation taken; lock changes of the tick open/close lock intervals; after the solve the
joint command and the tick's teleop row are appended; then the env runs the tick. The episode
(`worker.demos.expert.Episode`: data, stream, attrs) is built like `Demonstrator._episode`,
with times relative to the recording start and the outcome classified over the recording.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from worker.demos.execute import Recorder
from worker.demos.expert import Episode
from worker.robot.geometry import inverse, matrix_to_quat_xyzw, pose_error
from worker.sim.env import BimanualBoxEnv
from worker.sim.outcome import OutcomeMonitor, classify

STREAM_KEYS = ("p_WG", "quat_WG", "psi", "lock", "control_arm", "grip")


@dataclass
class TickRow:
    """The teleop command of one tick: targets X_WG (2, 4, 4) sent to IK/lock, psi, grip."""

    X_WG: np.ndarray
    psi: tuple[float, float]
    lock: bool
    control_arm: int
    grip: tuple[float, float]


@dataclass
class EpisodeRecorder:
    """Accumulates one recording; `finish` returns the Episode."""

    env: BimanualBoxEnv
    policy_hz: float = 10.0
    teleop_hz: float = 100.0
    images: bool = False
    rec: Recorder = field(default_factory=Recorder)
    rows: list[TickRow] = field(default_factory=list)
    t_ticks: list[float] = field(default_factory=list)
    latch: np.ndarray | None = None

    def __post_init__(self) -> None:
        self.t0 = self.env.time
        self.sim_t0 = self.env.scene.sim_time
        self.box_start = self.env.scene.box_pose()
        self._next_obs_t = self.t0
        self.env.monitor = OutcomeMonitor(self.env.scene)  # classify this recording only
        self.env.monitor.sample()

    @property
    def n_samples(self) -> int:
        return len(self.rec.obs.get("joints", []))

    def before_tick(self, X_LR_latch: np.ndarray | None) -> None:
        """Close the due 10 Hz window and observe (Executor.run's order)."""
        env, rec = self.env, self.rec
        if env.time >= self._next_obs_t - 1e-9:
            if rec.obs:
                rec.actions.append(env.command)
            rec.add_obs(env.observe(images=self.images))
            self._next_obs_t += 1.0 / self.policy_hz
            if X_LR_latch is not None:
                Xl, Xr = env.scene.tool_poses_measured()
                rec.meas_lock_err.append(pose_error(X_LR_latch, inverse(Xl) @ Xr))

    def lock_on(self) -> None:
        self.rec.lock_intervals.append([self.env.time - self.t0, math.nan])

    def lock_off(self) -> None:
        if self.rec.lock_intervals and math.isnan(self.rec.lock_intervals[-1][1]):
            self.rec.lock_intervals[-1][1] = self.env.time - self.t0

    def after_solve(self, q14: np.ndarray, row: TickRow, held: bool, lock_err=None) -> None:  # noqa: ANN001
        rec = self.rec
        rec.q_cmd.append(np.array(q14, dtype=float))
        self.rows.append(row)
        # the tick's end on the ideal teleop grid, as StreamBuilder stamps scripted ticks
        self.t_ticks.append(len(self.rows) / self.teleop_hz)
        if held:
            if row.lock:
                rec.lock_holds += 1
            else:
                rec.ik_failures += 1
        if lock_err is not None:
            rec.cmd_lock_err.append(tuple(lock_err))

    def finish(self) -> Episode:
        """Close the last window and any open lock interval; build the episode."""
        env, rec = self.env, self.rec
        if len(rec.actions) < self.n_samples:
            rec.actions.append(env.command)
        self.lock_off()
        if not self.rows:
            raise ValueError("nothing recorded")
        data = {k: np.asarray(v) for k, v in rec.obs.items()}
        data["actions"] = np.asarray(rec.actions)
        X = np.stack([r.X_WG for r in self.rows])
        st = {
            "t": np.asarray(self.t_ticks),
            "p_WG": X[:, :, :3, 3].copy(),
            "quat_WG": matrix_to_quat_xyzw(X[:, :, :3, :3]),
            "psi": np.array([r.psi for r in self.rows]),
            "lock": np.array([r.lock for r in self.rows], dtype=bool),
            "control_arm": np.array([r.control_arm for r in self.rows], dtype=np.int8),
            "grip": np.array([r.grip for r in self.rows]),
            "q_cmd": np.asarray(rec.q_cmd),
            "phase": np.full(len(self.rows), "teleop"),
        }
        T = len(data["joints"])
        idx = np.searchsorted(st["t"], np.arange(T) / self.policy_hz + 1e-9)
        idx = np.minimum(idx, len(st["t"]) - 1)
        for k in STREAM_KEYS:
            data[f"teleop_{k}"] = st[k][idx]
        return Episode(data, st, self._attrs(st))

    def _attrs(self, st: dict[str, np.ndarray]) -> dict:
        env, rec = self.env, self.rec
        verdict = classify(env.monitor.record(), env.config.outcome).to_dict()
        for key in ("t_lift", "t_placed"):
            if verdict[key] is not None:
                verdict[key] -= self.sim_t0
        verdict["t_contact_lost"] = [
            None if t is None else t - self.sim_t0 for t in verdict["t_contact_lost"]
        ]
        ctrl = st["control_arm"][st["lock"]]
        x, y, _, qx, qy, qz, qw = self.box_start
        theta = math.atan2(2 * (qw * qz + qx * qy), 1 - 2 * (qy * qy + qz * qz))
        return {
            "seed": None,
            "distribution": "teleop",
            "box_start": {"x": float(x), "y": float(y), "theta": float(theta)},
            "pushed": False,
            "outcome": verdict,
            "lock_intervals": [[float(a), float(b)] for a, b in rec.lock_intervals],
            "control_arm": int(ctrl[0]) if len(ctrl) else None,
            "policy_hz": self.policy_hz,
            "teleop_hz": self.teleop_hz,
            "duration": float(env.time - self.t0),
            **rec.lock_error_attrs(),
            "source": "teleop",
        }
