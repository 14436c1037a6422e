"""Browser teleop on the real-arm connector (in-process on memq://, the simulated drivers
behind it): the session's lock, dead-man and e-stop on an `LcmRobot`, a recording saved into a
dataset marked hardware with its LCM window, and the session log replayed in the viewer."""

from __future__ import annotations

import threading
import time

import numpy as np
import pytest

from tests.hardware.conftest import ROBOT_CONFIG
from worker.hardware import protocol as proto
from worker.hardware import session_log
from worker.hardware.lcm_robot import LcmRobot
from worker.hardware.safety import EStopped
from worker.robot.geometry import pose_error
from worker.robot.kinematics import X_LR_batch

LEFT = 0


class Clock:
    t = 50.0

    def __call__(self) -> float:
        return self.t


@pytest.fixture
def ctx(settings, queue):
    from worker.jobs.context import JobContext

    return JobContext(0, "test", queue, settings, threading.Event())


def test_teleop_lock_deadman_record_and_log_replay(cell, ctx, settings) -> None:
    from control.db import session_scope
    from control.models import Dataset
    from control.world import WORLDS
    from worker.data.store import EpisodeStore
    from worker.jobs.teleop import save_teleop_episode
    from worker.teleop.session import SessionConfig, TeleopSession

    clock = Clock()
    robot = LcmRobot(ROBOT_CONFIG, bus=cell.bus).connect()
    s = TeleopSession(robot, SessionConfig(teleop_hz=200.0, deadman_s=0.5), halt_on=(EStopped,),
                      mark=lambda: {"utime": robot.utime}, clock=clock)  # fmt: skip
    assert s.env is None
    with pytest.raises(RuntimeError, match="by hand"):
        s.reset_box()
    s.enable()
    s.record_start()
    s.set_lock(True, LEFT)
    assert s.step() and s.status().locked
    X = s.intent_pose(LEFT)
    X[:3, 3] += [0.0, 0.01, 0.02]
    s.set_target(LEFT, X)
    for _ in range(60):  # 0.3 s at 200 Hz, locked, the left arm leading
        assert s.step()
    robot.drain()
    held_cmd = robot.command
    clock.t += 0.6  # the dead-man lapses: the operator's next drag must not reach the arms
    X[:3, 3] += [0.0, 0.0, 0.02]
    s.set_target(LEFT, X)
    u_released = robot.utime
    for _ in range(20):
        assert not s.step()
        time.sleep(0.005)  # the loop's period: the stream goes on meanwhile
    u_enabled = robot.utime
    assert np.array_equal(robot.command, held_cmd) and s.holds == 20
    s.enable()
    for _ in range(20):
        assert s.step()
    ep = s.record_stop()
    robot.drain()
    window = [ep.attrs["marks"]["start"]["utime"], ep.attrs["marks"]["stop"]["utime"]]
    assert window[0] < u_released < u_enabled < window[1]
    assert ep.attrs["outcome"]["outcome"] is None and ep.attrs["box_start"] is None

    hw = {"job_id": 0, "lcm_log": "hardware/session_000000.lcmlog", "simulated": True}
    ep.attrs["hardware"] = {**hw, "lcm_window_utime": window}
    ds_id, idx = save_teleop_episode(ctx, "hw-teleop", ep, None, WORLDS["tight-9N"], hardware=hw)
    with pytest.raises(ValueError, match="not recorded on the simulation"):
        save_teleop_episode(ctx, "hw-teleop", ep, None, WORLDS["tight-9N"])
    with session_scope(ctx.sessions) as ses:
        ds = ses.get(Dataset, ds_id)
        assert ds.kind == "teleop" and ds.params["hardware"] == hw
        store = EpisodeStore.open(settings.data_dir / ds.store_path)
    assert store.attrs.get("hardware") is True
    assert store.episode_attrs(idx)["hardware"]["lcm_window_utime"] == window

    robot.estop("operator pressed e-stop")
    assert not s.step() and s.halted.startswith("operator pressed e-stop")
    robot.wait_hold(1.0)
    robot.close()
    cell.bus.close()

    # The wire: locked commands keep the latched relative pose; nothing new while released.
    log = session_log.read(cell.bus.log_path)
    u, q = session_log.paired_commands(log)
    locked = q[(u > window[0]) & (u <= window[1])]
    latch = X_LR_batch(locked[:1])[0]
    pos, rot = pose_error(latch, X_LR_batch(locked))
    assert pos.max() <= 1e-9 and rot.max() <= 1e-9
    during_hold = q[(u > u_released) & (u <= u_enabled)]
    assert len(during_hold) >= 10 and np.all(during_hold == held_cmd[:14])
    assert robot.stats["limited"] == 0

    # The log replays: measured joints of the episode's window, placed in the viewer's scene.
    from worker.jobs.teleop import start_viser
    from worker.teleop.replay import EpisodeReplay, session_replay_data

    traj = session_log.measured_trajectory(log, hz=50.0, window_utime=tuple(window))
    assert traj["joints"].shape[1] == 14 and len(traj["t"]) >= 0.3 * 50
    for a, ch in enumerate(proto.channels()):  # each row is a status the driver sent
        sent = {tuple(m.joint_position_measured) for m in log.stream(ch.iiwa_status).messages}
        assert all(tuple(r) in sent for r in traj["joints"][:, 7 * a : 7 * a + 7])
    assert np.ptp(traj["joints"], axis=0).max() > 1e-3  # the arms moved in that window
    server, _ = start_viser((18300, 18399))
    replay = EpisodeReplay(server, session_replay_data(traj), {"policy_hz": 50.0}, "log")
    try:
        replay.show(replay.T - 1)
        measured = replay.scene.joints()
        np.testing.assert_allclose(measured, traj["joints"][-1], atol=1e-9)
    finally:
        replay.close()
        server.stop()
