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

from worker.data.episode import Episode
from worker.demos.plan import PlanConfig, needs_push, next_strokes, plan_pick_place, plan_stroke
from worker.demos.stream import StreamBuilder
from worker.episode.commander import ARM_SLICE, ARMS, Commander
from worker.episode.loop import EpisodeLoop
from worker.episode.recorder import Recorder
from worker.episode.robot import SimRobot
from worker.episode.sources import StreamSource
from worker.robot.kinematics import fk_world
from worker.robot.sew import psi
from worker.sim.env import BimanualBoxEnv
from worker.sim.scene import BoxPose2D


@dataclass(frozen=True)
class ExpertConfig:
    plan: PlanConfig = field(default_factory=PlanConfig)
    policy_hz: float = 10.0
    max_strokes: int = 6
    images: bool = True


def builder_at(q14: np.ndarray, t0: float, cfg: ExpertConfig) -> StreamBuilder:
    """A stream builder that starts from the tool poses and psi of the command q14."""
    X = fk_world(q14)
    p = np.stack([X[a][:3, 3] for a in ARMS])
    yaw = np.array([math.atan2(X[a][1, 0], X[a][0, 0]) for a in ARMS])
    ps = np.array([psi(q14[ARM_SLICE[a]]) for a in ARMS])
    return StreamBuilder(p, yaw, ps, t0, cfg.plan.teleop_hz)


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
        robot = SimRobot(env)
        tick_s = 1.0 / cfg.plan.teleop_hz
        loop = EpisodeLoop(robot, Commander(robot.command, tick_s), tick_s)
        loop.start_recording(Recorder(robot, cfg.policy_hz, cfg.plan.teleop_hz, cfg.images))
        start = env.box_start
        strokes: list[str] = []
        obs_box = BoxPose2D.from_pose7(env.scene.box_pose()).xyth
        pushed = needs_push(obs_box, cfg.plan)
        while needs_push(obs_box, cfg.plan) and len(strokes) < cfg.max_strokes:
            stream = self._feasible_stroke(loop.commander, obs_box, rng)
            if stream is None:
                break
            loop.run(StreamSource(stream))
            strokes.append(str(stream.phase[-1]).split("_")[1])
            obs_box = BoxPose2D.from_pose7(env.scene.box_pose()).xyth
        stream = self._pick_place_stream(loop.commander, obs_box, rng, offset)
        loop.run(StreamSource(stream if edit is None else edit(stream)))
        rec = loop.stop_recording()
        return rec.episode({
            "seed": int(seed),
            "distribution": distribution,
            "box_start": {"x": start.x, "y": start.y, "theta": start.theta},
            "box_after_push": dict(zip(("x", "y", "theta"), obs_box, strict=True)),
            "pushed": bool(pushed),
            "push_strokes": strokes,
            "failures_by_phase": dict(rec.failures_by_phase),
        })  # fmt: skip

    def _pick_place_stream(self, cmd: Commander, box, rng: np.random.Generator, offset):
        """Plan with tower-clearing elbows; if the IK cannot follow that plan (dry run), plan
        again with the default elbows from the same random state and keep the better one."""
        cfg = self.config
        t0 = self.env.command_time
        rng_b = copy.deepcopy(rng)
        s = plan_pick_place(builder_at(cmd.q, t0, cfg), box, rng, cfg.plan, offset)
        fails = cmd.dry_run(s)
        if fails == 0:
            return s
        s_b = plan_pick_place(builder_at(cmd.q, t0, cfg), box, rng_b, cfg.plan, offset, False)
        return s_b if cmd.dry_run(s_b) < fails else s

    def _feasible_stroke(self, cmd: Commander, box, rng: np.random.Generator):
        """First candidate stroke whose plan the IK can follow (dry run); None if none can:
        a stroke the arm cannot follow would shove the box somewhere unplanned."""
        cfg = self.config
        for stroke in next_strokes(box, rng, cfg.plan):
            stream = plan_stroke(
                builder_at(cmd.q, self.env.command_time, cfg), stroke, rng, cfg.plan
            )
            if cmd.dry_run(stream) == 0:
                return stream
        return None
