"""The connector's side of the cross-process tests: run one scenario against the drivers on
`--lcm-url` with the same episode-loop code as in simulation, and write its figures as JSON
(`python -m tests.hardware.cell_client ...`)."""

from __future__ import annotations

import argparse
import json
import math
import time
from dataclasses import replace
from pathlib import Path

import lcm
import numpy as np

from control.vocab import ACTIONS, LEFT, OBS_JOINTS
from control.world import DEFAULT_WORLD, WORLDS
from worker.data.store import EpisodeStore
from worker.episode.commander import ENGAGED, Commander
from worker.episode.live import LiveSource, RateLimits
from worker.episode.loop import EpisodeLoop
from worker.episode.recorder import Recorder
from worker.episode.sources import JointCommandSource
from worker.evaluation.baselines import ScriptedPolicy
from worker.evaluation.policy_source import PolicySource
from worker.hardware.fake_driver import FAULT_CHANNEL
from worker.hardware.isolated import IsolatedLcmRobot
from worker.hardware.lcm_robot import LcmRobotConfig
from worker.hardware.motion import move_to
from worker.hardware.safety import EStopped
from worker.robot import fastse3
from worker.robot.geometry import rot_z
from worker.robot.kinematics import fk_world
from worker.sim import layout
from worker.sim.scene import Q_HOME

Q_START = np.asarray(Q_HOME * 2)


def motion_then_fault(robot: IsolatedLcmRobot, args: argparse.Namespace) -> dict:
    """Both arms sweep joint 1 for 1.5 s at 100 Hz, then the right arm's driver goes silent."""
    q0 = robot.command
    t0 = time.monotonic()
    for k in range(150):
        target = q0.copy()
        target[[0, 7]] += 0.15 * np.sin(np.pi * (k + 1) / 150)
        robot.apply(target, 0.01)
    moved_s = time.monotonic() - t0
    t_fault = time.time()
    lcm.LCM(args.lcm_url).publish(
        FAULT_CHANNEL, json.dumps({"arm": "right", "fault": "drop"}).encode()
    )
    try:
        while True:
            robot.apply(robot.command, 0.01)
    except EStopped:
        pass
    state = robot.state()
    ev = state["estop"]
    right = next(d for d in state["watchdog"]["devices"] if d["name"] == "iiwa right")
    return {
        "moved_s": moved_s,
        "estop_reason": ev["reason"],
        "estop_after_fault_s": ev["t_wall"] - t_fault,
        "estop_after_last_status_s": ev["t_mono"] - right["t_recv"],
        "hold": ev["hold"],
    }


def teleop_lock(robot: IsolatedLcmRobot, args: argparse.Namespace) -> dict:
    """Teleop with the lock on (left controls), recorded; the episode goes through the store
    and back, then its actions are replayed to the robot from its start."""
    tick = robot.config.dt  # the driver's rate: every command on the wire is a loop tick
    robot.apply(robot.command, 0.1)  # hold a moment: the drivers are executing our commands
    robot.begin_episode(Q_START)
    commander = Commander(robot.command, tick)
    source = LiveSource(commander.q, tick, RateLimits(v_max=0.1, w_max=0.5, psi_rate=0.5))
    loop = EpisodeLoop(robot, commander, tick)
    loop.start_recording(Recorder(robot, policy_hz=10.0, teleop_hz=1.0 / tick))
    source.set_lock(True, LEFT)
    result = loop.tick(source)
    assert result.event == ENGAGED, result
    u_lock = robot.utime
    X0 = fk_world(commander.q)[LEFT]
    n = 400  # 2 s: lift 5 cm, slide 3 cm, turn 5 degrees
    for k in range(1, n + 1):
        s = 0.5 - 0.5 * math.cos(math.pi * k / n)
        X = X0.copy()
        X[:3, :3] = rot_z(math.radians(5.0) * s) @ X0[:3, :3]
        X[:3, 3] += np.array([0.0, 0.03, 0.05]) * s
        source.set_target(LEFT, fastse3.from_matrix(X))
        loop.tick(source)
    robot.drain()
    u_end = robot.utime
    ep = loop.stop_recording().episode({"source": "teleop", "hardware": True})

    store = EpisodeStore.create(args.store)
    store.append_episode(ep.data, ep.attrs)
    back = EpisodeStore.open(args.store)
    data = back.episode(0)
    same = sorted(data) == sorted(ep.data) and all(
        np.array_equal(data[k], ep.data[k]) for k in ep.data
    )

    actions = data[ACTIONS]
    move_to(robot, data[OBS_JOINTS][0], 1.5)
    robot.begin_episode(data[OBS_JOINTS][0], tolerance=0.01)
    u_replay = robot.utime
    replay = EpisodeLoop(robot, Commander(robot.command, 0.1), 0.1)
    replay.run(JointCommandSource(actions[:, :14], actions[:, 14:]))
    robot.drain()
    return {
        "latch": commander.latch.tolist(),
        "u_lock": u_lock,
        "u_end": u_end,
        "cmd_lock_error_max": ep.attrs["cmd_lock_error_max"],
        "meas_lock_error": ep.attrs["meas_lock_error"],
        "outcome": ep.attrs["outcome"],
        "store_round_trip": same,
        "stored_attrs": back.episode_attrs(0),
        "n_samples": len(actions),
        "lift_m": float(fk_world(commander.q)[LEFT][2, 3] - X0[2, 3]),
        "replay": {"u0": u_replay, "u1": robot.utime, "actions": actions.tolist()},
        "replay_final_error": float(np.max(np.abs(robot.measured_joints() - actions[-1, :14]))),
    }


def _box_pose7(box: tuple[float, float, float]) -> np.ndarray:
    x, y, theta = box
    return np.array([x, y, layout.BOX_HALF_Z, 0.0, 0.0, math.sin(theta / 2), math.cos(theta / 2)])


def rollout(robot: IsolatedLcmRobot, args: argparse.Namespace) -> dict:
    """The scripted baseline through the policy harness's source, at 10 Hz knots; the box pose
    comes from an external estimate (here: the start both sides were given)."""
    pose7 = _box_pose7(args.box)
    robot.box_pose = lambda: pose7
    policy = ScriptedPolicy(WORLDS[args.world])  # plans at its first prediction, connected
    policy.reset(args.seed)
    robot.begin_episode(Q_START)
    tick = 1.0 / policy.hz
    source = PolicySource(policy)

    def observe() -> None:
        obs = robot.observe()
        obs["t"] = np.float64(robot.time)
        source.observe(obs)

    observe()
    loop = EpisodeLoop(robot, Commander(robot.command, tick), tick)
    u0 = robot.utime
    executed = []
    t0 = time.monotonic()
    while robot.time < args.time_limit - 1e-9:
        executed.append(loop.tick(source).command.tolist())
        observe()
    robot.drain()
    return {
        "u0": u0,
        "u1": robot.utime,
        "executed": executed,
        "robot_time": robot.time,
        "wall_s": time.monotonic() - t0,
        "infer_s": source.infer_s,
        "trial_info": policy.trial_info,
    }


SCENARIOS = {"motion_then_fault": motion_then_fault, "teleop_lock": teleop_lock, "rollout": rollout}


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser()
    ap.add_argument("--lcm-url", required=True)
    ap.add_argument("--log", type=Path, required=True)
    ap.add_argument("--out", type=Path, required=True)
    ap.add_argument("--scenario", choices=sorted(SCENARIOS), required=True)
    ap.add_argument("--realtime-priority", type=int)
    ap.add_argument(
        "--status-timeout", type=float, help="the watchdog's window in s (default: the config's)"
    )
    ap.add_argument("--store", type=Path, help="teleop_lock: where the episode store goes")
    ap.add_argument("--box", type=float, nargs=3, default=(0.0, 0.6, 0.0), help="rollout")
    ap.add_argument("--seed", type=int, default=0, help="rollout: the policy's seed")
    ap.add_argument("--world", default=DEFAULT_WORLD, help="rollout: where the baseline plans")
    ap.add_argument("--time-limit", type=float, default=3.0, help="rollout: commanded seconds")
    args = ap.parse_args(argv)
    config = replace(
        LcmRobotConfig(), lcm_url=args.lcm_url, realtime_priority=args.realtime_priority
    )
    if args.status_timeout is not None:
        config = replace(config, status_timeout=args.status_timeout)
    robot = IsolatedLcmRobot(config, log_path=args.log)  # the stream in its own process
    try:
        with robot:
            result = SCENARIOS[args.scenario](robot, args)
            result["state"] = robot.state()
    finally:
        robot.close()
    args.out.write_text(json.dumps(result, default=float))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
