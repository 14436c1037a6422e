"""Execute a teleop stream through the analytic IK and the transform lock, recording an episode.

Per teleop tick: unlocked, each arm solves `SewIK.ik_nearest` for its target and psi (a failed
solve holds that arm); locked, `TransformLock.step` solves the control arm and derives the
subordinate, so the *commanded* relative pose stays at the latch to round-off. The joint
command then goes to the env for one teleop period (first-order hold to physics).

Recording at the policy rate (10 Hz): observation o_k at t_k = k / 10 s, and action a_k = the
command in force at t_{k+1} (joint targets + grippers), so replaying a_k through
`env.apply(a_k)` from o_k reproduces the demo's command stream at the knots.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from worker.demos.stream import TeleopStream
from worker.robot import model
from worker.robot.geometry import inverse, pose_error
from worker.robot.ik import SewIK
from worker.robot.kinematics import X_LR
from worker.robot.lock import TransformLock
from worker.sim.env import BimanualBoxEnv

MAX_STEP = 0.3  # rad per teleop tick: larger IK jumps are refused (branch flips)


def ik_dry_run(stream: TeleopStream, q14: np.ndarray, ik: tuple[SewIK, SewIK]) -> int:
    """Failed unlocked solves if `stream` were executed from q14 (planning check, no physics)."""
    q = np.array(q14, dtype=float)
    fails = 0
    for k in range(len(stream)):
        for a in (model.LEFT, model.RIGHT):
            sl = slice(7 * a, 7 * a + 7)
            X_BG = inverse(model.X_WB[a]) @ stream.X_WG[k, a]
            r = ik[a].ik_nearest(X_BG, stream.psi[k, a], q[sl], MAX_STEP)
            if r.ok:
                q[sl] = r.q
            else:
                fails += 1
    return fails


@dataclass
class Recorder:
    """Accumulates 10 Hz samples and the 100 Hz command stream across phases."""

    obs: dict[str, list] = field(default_factory=dict)
    actions: list[np.ndarray] = field(default_factory=list)
    q_cmd: list[np.ndarray] = field(default_factory=list)
    streams: list[TeleopStream] = field(default_factory=list)
    lock_intervals: list[list[float]] = field(default_factory=list)
    ik_failures: int = 0
    failures_by_phase: dict[str, int] = field(default_factory=dict)
    lock_holds: int = 0
    cmd_lock_err: list[tuple[float, float]] = field(default_factory=list)
    meas_lock_err: list[tuple[float, float]] = field(default_factory=list)

    def add_obs(self, o: dict[str, np.ndarray]) -> None:
        for k, v in o.items():
            self.obs.setdefault(k, []).append(v)

    def lock_error_attrs(self) -> dict:
        """Episode attributes of the lock errors: commanded (FK of the joint commands) and
        measured in simulation at the policy rate, both against the latched X_LR."""
        cmd = np.asarray(self.cmd_lock_err) if self.cmd_lock_err else np.zeros((1, 2))
        meas = np.asarray(self.meas_lock_err) if self.meas_lock_err else np.zeros((1, 2))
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


class Executor:
    """Stateful: the commanded q14 and lock carry over from one stream (phase) to the next."""

    def __init__(
        self, env: BimanualBoxEnv, policy_hz: float = 10.0, teleop_hz: float = 100.0,
        images: bool = True,
    ) -> None:  # fmt: skip
        self.env = env
        self.ik = (SewIK(), SewIK())
        self.q = env.command[:14].copy()
        self.lock: TransformLock | None = None
        self.X_LR_latch: np.ndarray | None = None
        self.rec = Recorder()
        self.policy_hz = policy_hz
        self.teleop_dt = 1.0 / teleop_hz
        self.images = images
        self._next_obs_t = env.time

    def _solve_free(self, X_WG: np.ndarray, psi: np.ndarray, phase: str) -> np.ndarray:
        q = self.q.copy()
        for a in (model.LEFT, model.RIGHT):
            sl = slice(7 * a, 7 * a + 7)
            r = self.ik[a].ik_nearest(inverse(model.X_WB[a]) @ X_WG[a], psi[a], q[sl], MAX_STEP)
            if r.ok:
                q[sl] = r.q
            else:
                self.rec.ik_failures += 1
                key = f"{phase}:{'LR'[a]}:{r.status.name}"
                self.rec.failures_by_phase[key] = self.rec.failures_by_phase.get(key, 0) + 1
        return q

    def run(self, s: TeleopStream) -> None:
        env, rec = self.env, self.rec
        dt = 1.0 / self.policy_hz
        for k in range(len(s)):
            t_tick = env.time
            if t_tick >= self._next_obs_t - 1e-9:
                if rec.obs:  # close the previous window: its action is the command now
                    rec.actions.append(env.command)
                rec.add_obs(env.observe(images=self.images))
                self._next_obs_t += dt
                if self.lock is not None:
                    Xl, Xr = env.scene.tool_poses_measured()
                    rec.meas_lock_err.append(pose_error(self.X_LR_latch, inverse(Xl) @ Xr))
            if s.lock[k] and self.lock is None:
                c = int(s.control_arm[k])
                self.lock = TransformLock(c, ik_left=self.ik[0], ik_right=self.ik[1])
                self.lock.engage(self.q)
                self.X_LR_latch = X_LR(self.q)
                rec.lock_intervals.append([t_tick, float("nan")])
            elif not s.lock[k] and self.lock is not None:
                self.lock.release()
                self.lock = None
                rec.lock_intervals[-1][1] = t_tick
            if self.lock is not None:
                c = self.lock.control_arm
                st = self.lock.step(s.X_WG[k, c], float(s.psi[k, c]), float(s.psi[k, 1 - c]),
                                    self.q)  # fmt: skip
                if not st.ok:
                    rec.lock_holds += 1
                    key = f"{s.phase[k]}:lock:{st.status.name}"
                    rec.failures_by_phase[key] = rec.failures_by_phase.get(key, 0) + 1
                self.q = st.q14
                rec.cmd_lock_err.append(pose_error(self.X_LR_latch, X_LR(self.q)))
            else:
                self.q = self._solve_free(s.X_WG[k], s.psi[k], str(s.phase[k]))
            rec.q_cmd.append(self.q.copy())
            env.apply(np.concatenate([self.q, s.grip[k]]), self.teleop_dt)
        rec.streams.append(s)

    def finish(self) -> None:
        """Close the last 10 Hz window and any open lock interval."""
        rec = self.rec
        if len(rec.actions) < len(rec.obs.get("joints", [])):
            rec.actions.append(self.env.command)
        if self.lock is not None:
            self.lock.release()
            self.lock = None
            rec.lock_intervals[-1][1] = self.env.time
