"""Scripted demonstrator: plans each episode from the box pose and performs it through the
teleop interface (EE targets + psi + transform lock + gripper -> SEW IK / lock -> joints).

Like the study's teleoperator it first pushes a box that lies far off-centre or rotated
(`PlanConfig.x_threshold`, `theta_threshold`; re-planned stroke by stroke from the observed box
pose), then approaches, closes both grippers, locks, lifts, carries to the second-highest shelf,
places, releases, unlocks and retreats. Randomness (timing, waypoints, psi, control arm) comes
from the episode seed only, so an episode is reproducible from (seed, distribution).
"""

from __future__ import annotations

import copy
import math
from dataclasses import dataclass, field

import numpy as np

from worker.demos.execute import Executor, ik_dry_run
from worker.demos.plan import PlanConfig, needs_push, next_strokes, plan_pick_place, plan_stroke
from worker.demos.stream import StreamBuilder, TeleopStream
from worker.robot.kinematics import fk_world
from worker.sim.env import BimanualBoxEnv
from worker.sim.scene import BoxPose2D


@dataclass
class Episode:
    """One recorded demonstration.

    data (policy rate, T samples at t = k / policy_hz; key -> array):
      actions (T, 16) float64   [q_left(7), q_right(7), grip_left, grip_right]; action k is the
                                command in force at t_{k+1} (absolute joint targets, rad; grip
                                0 open .. 1 closed)
      joints (T, 14) float64    measured joint angles at t_k
      prev_grip (T, 2) float64  gripper command in force at t_k
      box_pose (T, 7) float64   x y z qx qy qz qw of the box centre in W at t_k
      cam_front, cam_side, cam_wrist_left, cam_wrist_right (T, H, W, 3) uint8 (if rendered)
      teleop_p_WG (T, 2, 3), teleop_quat_WG (T, 2, 4) xyzw, teleop_psi (T, 2),
      teleop_lock (T,) bool, teleop_control_arm (T,) int8, teleop_grip (T, 2)
                                the teleop command of the tick that starts at t_k
    stream (teleop rate, N ticks): t (N,), p_WG (N, 2, 3), quat_WG (N, 2, 4), psi (N, 2),
      lock (N,), control_arm (N,), grip (N, 2), q_cmd (N, 14) joint commands from IK/lock,
      phase (N,) str
    attrs (JSON-able): seed, distribution, box_start {x, y, theta}, box_after_push, pushed,
      push_strokes, outcome {outcome: I..IV, reason, t_lift, t_placed, t_contact_lost},
      lock_intervals [[t_on, t_off], ...] (s), control_arm, policy_hz, teleop_hz, duration,
      ik_failures, lock_holds, failures_by_phase {"phase:arm:STATUS": count},
      cmd_lock_error_max {pos, rot} (FK of the commanded joints vs the latch, every locked
      tick), meas_lock_error {pos_max, rot_max, pos_mean, rot_mean} (simulated tool frames vs
      the latch, 10 Hz while locked)
    """

    data: dict[str, np.ndarray]
    stream: dict[str, np.ndarray]
    attrs: dict = field(default_factory=dict)

    @property
    def outcome(self) -> str:
        return self.attrs["outcome"]["outcome"]


@dataclass(frozen=True)
class ExpertConfig:
    plan: PlanConfig = field(default_factory=PlanConfig)
    policy_hz: float = 10.0
    max_strokes: int = 6
    images: bool = True


def builder_at(q14: np.ndarray, t0: float, cfg: ExpertConfig) -> StreamBuilder:
    """A stream builder that starts from the tool poses and psi of the command q14."""
    Xl, Xr = fk_world(q14)
    p = np.stack([Xl[:3, 3], Xr[:3, 3]])
    yaw = np.array([math.atan2(X[1, 0], X[0, 0]) for X in (Xl, Xr)])
    from worker.robot.sew import psi

    ps = np.array([psi(q14[:7]), psi(q14[7:])])
    return StreamBuilder(p, yaw, ps, t0, cfg.plan.teleop_hz)


def _box_xyth(pose7: np.ndarray) -> tuple[float, float, float]:
    x, y, _, qx, qy, qz, qw = pose7
    th = math.atan2(2 * (qw * qz + qx * qy), 1 - 2 * (qy * qy + qz * qz))
    # the box is symmetric under a half turn: report the yaw in (-pi/2, pi/2]
    th = math.remainder(th, math.pi)
    return float(x), float(y), th


class Demonstrator:
    def __init__(self, env: BimanualBoxEnv, config: ExpertConfig | None = None) -> None:
        self.env = env
        self.config = config or ExpertConfig()

    def run(
        self,
        seed: int,
        distribution: str = "train",
        box: BoxPose2D | None = None,
        offset: tuple[float, float] = (0.0, 0.0),
        edit=None,
    ) -> Episode:
        """One episode. offset: see plan_pick_place (experiments); edit: optional function
        applied to the pick-and-place stream before execution (constructed test episodes)."""
        cfg = self.config
        env = self.env
        env.reset(seed=seed, distribution=distribution, box=box)
        rng = np.random.default_rng([seed, 7919])
        ex = Executor(env, cfg.policy_hz, cfg.plan.teleop_hz, images=cfg.images)
        start = env.box_start
        strokes: list[str] = []
        obs_box = _box_xyth(env.scene.box_pose())
        pushed = needs_push(obs_box, cfg.plan)
        while needs_push(obs_box, cfg.plan) and len(strokes) < cfg.max_strokes:
            stream = self._feasible_stroke(ex, obs_box, rng)
            if stream is None:
                break
            ex.run(stream)
            strokes.append(str(stream.phase[-1]).split("_")[1])
            obs_box = _box_xyth(env.scene.box_pose())
        stream = self._pick_place_stream(ex, obs_box, rng, offset)
        ex.run(stream if edit is None else edit(stream))
        ex.finish()
        return self._episode(ex, seed, distribution, start, obs_box, pushed, strokes)

    def _pick_place_stream(self, ex: Executor, box, rng: np.random.Generator, offset):
        """Plan with tower-clearing elbows; if the IK cannot follow that plan (dry run), plan
        again with the default elbows from the same random state and keep the better one."""
        cfg = self.config
        t0 = self.env.command_time
        rng_b = copy.deepcopy(rng)
        s = plan_pick_place(builder_at(ex.q, t0, cfg), box, rng, cfg.plan, offset)
        fails = ik_dry_run(s, ex.q, ex.ik)
        if fails == 0:
            return s
        s_b = plan_pick_place(builder_at(ex.q, t0, cfg), box, rng_b, cfg.plan, offset, False)
        return s_b if ik_dry_run(s_b, ex.q, ex.ik) < fails else s

    def _feasible_stroke(self, ex: Executor, box, rng: np.random.Generator):
        """First candidate stroke whose plan the IK can follow (dry run); None if none can:
        a stroke the arm cannot follow would shove the box somewhere unplanned."""
        cfg = self.config
        for stroke in next_strokes(box, rng, cfg.plan):
            stream = plan_stroke(
                builder_at(ex.q, self.env.command_time, cfg), stroke, rng, cfg.plan
            )
            if ik_dry_run(stream, ex.q, ex.ik) == 0:
                return stream
        return None

    def _episode(self, ex: Executor, seed, distribution, start, after, pushed, strokes):
        env, rec, cfg = self.env, ex.rec, self.config
        data = {k: np.asarray(v) for k, v in rec.obs.items()}
        data["actions"] = np.asarray(rec.actions)
        stream = TeleopStream.concat(rec.streams)
        st = stream.arrays()
        st["q_cmd"] = np.asarray(rec.q_cmd)
        st["phase"] = stream.phase.astype(str)
        # teleop command at the start of each 10 Hz window
        T = len(data["joints"])
        idx = np.minimum(
            np.searchsorted(st["t"], np.arange(T) / cfg.policy_hz + 1e-9), len(st["t"]) - 1
        )
        for k in ("p_WG", "quat_WG", "psi", "lock", "control_arm", "grip"):
            data[f"teleop_{k}"] = st[k][idx]
        verdict = env.verdict()
        ctrl = stream.control_arm[stream.lock]
        attrs = {
            "seed": int(seed),
            "distribution": distribution,
            "box_start": {"x": start.x, "y": start.y, "theta": start.theta},
            "box_after_push": dict(zip(("x", "y", "theta"), after, strict=True)),
            "pushed": bool(pushed),
            "push_strokes": strokes,
            "outcome": verdict.to_dict(),
            "lock_intervals": [[float(a), float(b)] for a, b in rec.lock_intervals],
            "control_arm": int(ctrl[0]) if len(ctrl) else None,
            "policy_hz": cfg.policy_hz,
            "teleop_hz": cfg.plan.teleop_hz,
            "duration": float(env.time),
            "failures_by_phase": dict(rec.failures_by_phase),
            **rec.lock_error_attrs(),
        }
        return Episode(data, st, attrs)
