"""LcmRobot's safety behaviour against the simulated drivers, in-process on memq://."""

from __future__ import annotations

import time
from dataclasses import replace

import numpy as np
import pytest

from tests.conftest import wait_until
from tests.hardware.conftest import ROBOT_CONFIG, Probe
from worker.hardware import protocol as proto
from worker.hardware import session_log
from worker.hardware.bus import Bus
from worker.hardware.fake_driver import FakeDriverConfig
from worker.hardware.lcm_robot import LcmRobot
from worker.hardware.lcmtypes.drake import (
    lcmt_iiwa_command,
    lcmt_iiwa_status,
    lcmt_schunk_wsg_command,
)
from worker.hardware.safety import ConnectError, EStopped, StartPoseError, TargetJumpError
from worker.sim.scene import Q_HOME

L, R = proto.channels()
CMD = (L.iiwa_command, R.iiwa_command)
STEP = np.tile(proto.V_MAX, 2) * proto.IIWA_PERIOD


def _commands(probe: Probe, arm: int) -> list:
    return probe.get(CMD[arm], lcmt_iiwa_command)


def _listen(cell) -> Probe:
    return Probe().listen(cell.bus, *CMD, L.iiwa_status, R.iiwa_status, L.wsg_command)


def test_waits_for_valid_status_and_guard_then_starts_from_measured(cell) -> None:
    probe = _listen(cell)
    robot = LcmRobot(ROBOT_CONFIG, bus=cell.bus).connect()
    try:
        wait_until(lambda: _commands(probe, 1), timeout=2, what="first command")
        for arm, ch in enumerate((L, R)):
            statuses = probe.get(ch.iiwa_status, lcmt_iiwa_status)
            first_valid = next(r for r, m in statuses if m.utime != proto.NO_TIME)
            rec, cmd = _commands(probe, arm)[0]
            assert rec.t_recv >= statuses[0][0].t_recv + proto.START_GUARD
            assert rec.t_recv > first_valid.t_recv
            assert cmd.utime != proto.NO_TIME and cmd.num_torques == 0
            # The first command is the measured pose, not the driver's held pose or Q_HOME.
            measured = [m for r, m in statuses if r.t_recv < rec.t_recv][-1]
            np.testing.assert_allclose(
                cmd.joint_position, measured.joint_position_measured, atol=1e-4
            )
        assert cell.driver.aborted is None
    finally:
        robot.close()


def test_connect_fails_without_drivers() -> None:
    with Bus("memq://") as bus:
        robot = LcmRobot(replace(ROBOT_CONFIG, connect_timeout=0.3), bus=bus)
        with pytest.raises(ConnectError, match="iiwa left"):
            robot.connect()


def test_steps_limited_by_velocity_and_joint_limits(make_cell) -> None:
    q0 = np.asarray(Q_HOME * 2)
    q0[6] = np.deg2rad(168.0)  # left joint 7 close to its 175 deg limit (174 after the margin)
    cell = make_cell(FakeDriverConfig(q0=tuple(q0)))
    probe = _listen(cell)
    with LcmRobot(ROBOT_CONFIG, bus=cell.bus) as robot:
        target = robot.command
        target[:14] += 0.2  # one big (but allowed) step: the stream spreads it out
        target[6] = np.deg2rad(176.0)
        robot.apply(target, proto.IIWA_PERIOD)
        wait_until(lambda: robot.stats["limited"] > 10, timeout=2, what="limited steps")
        time.sleep(0.3)
        left = np.asarray([m.joint_position for _, m in _commands(probe, 0)])
        right = np.asarray([m.joint_position for _, m in _commands(probe, 1)])
        n = min(len(left), len(right))
        q = np.concatenate([left[:n], right[:n]], axis=1)
        steps = np.abs(np.diff(q, axis=0))
        assert np.all(steps <= STEP * (1 + 1e-9))
        assert np.max(steps / STEP) == pytest.approx(1.0)  # it did move at the limit
        assert q[:, 6].max() == pytest.approx(np.deg2rad(174.0), abs=1e-12)
        np.testing.assert_allclose(q[-1, 7:], target[7:14], atol=1e-12)  # arrived


def test_target_jump_rejected(robot, cell) -> None:
    probe = _listen(cell)
    target = robot.command
    target[3] += 0.6
    with pytest.raises(TargetJumpError, match="joint 3"):
        robot.apply(target, 0.1)
    time.sleep(0.05)
    sent = np.asarray([m.joint_position for _, m in _commands(probe, 0)])
    np.testing.assert_allclose(sent, np.tile(robot.command[:7], (len(sent), 1)))
    assert not robot.estopped  # refused, still holding


def test_refuses_far_start(robot) -> None:
    robot.check_start(np.asarray(Q_HOME * 2))
    far = np.asarray(Q_HOME * 2)
    far[10] += 0.2
    with pytest.raises(StartPoseError, match="right arm's joint 4"):
        robot.check_start(far)


@pytest.mark.parametrize("arm", [0, 1], ids=["left", "right"])
@pytest.mark.parametrize("kind", ["drop", "delay", "freeze", "nan"])
def test_watchdog_estops_within_100ms(cell, robot, kind: str, arm: int) -> None:
    probe = _listen(cell)
    target = robot.command
    fault = cell.driver.set_fault(arm, kind, delay_s=0.3)
    wait_until(lambda: robot.estopped, timeout=1, interval=0.002, what="e-stop")
    ev = robot.estop_event
    response = ev.t_wall - fault.t_wall
    assert response <= 0.100, f"{kind}: e-stop {response * 1e3:.1f} ms after the fault"
    assert robot.iiwa[arm].name in ev.reason
    time.sleep(0.15)
    # No command reaches the faulted arm after the e-stop (one may be in flight that cycle).
    late = [r for r, _ in _commands(probe, arm) if r.t_recv > ev.t_mono + 0.002]
    assert late == []
    # The other arm was brought to its measured pose and then left alone.
    other = _commands(probe, 1 - arm)
    assert other[-1][0].t_recv < time.monotonic() - 0.05
    with pytest.raises(EStopped):
        robot.apply(target, 0.01)


def test_estop_call_holds_measured_pose(cell, robot) -> None:
    probe = _listen(cell)
    target = robot.command
    target[:14] += 0.2
    robot.apply(target, 0.05)  # fast: the stream is still catching up when we stop
    time.sleep(0.05)
    ev = robot.estop("operator")
    assert robot.wait_hold(1.0)
    time.sleep(0.2)
    for a in (0, 1):
        cmds = _commands(probe, a)
        after = [m for r, m in cmds if r.t_recv > ev.t_mono]
        assert after, "hold commands were sent"
        assert (
            np.max(np.abs(np.asarray(after[-1].joint_position) - target[7 * a : 7 * a + 7])) > 0.01
        )
        assert cmds[-1][0].t_recv < time.monotonic() - 0.05  # then it stopped commanding
        status = probe.get((L, R)[a].iiwa_status, lcmt_iiwa_status)[-1][1]
        np.testing.assert_allclose(status.joint_position_commanded, after[-1].joint_position)
        hold = ev.hold[a]
        np.testing.assert_allclose(after[-1].joint_position, hold, atol=1e-6)
        np.testing.assert_allclose(status.joint_position_measured, hold, atol=0.005)
    with pytest.raises(EStopped, match="operator"):
        robot.apply(target, 0.01)
    robot.reset_estop()
    robot.apply(robot.command, 0.01)  # back in business from the measured pose


def test_exception_in_session_estops(cell) -> None:
    robot = LcmRobot(ROBOT_CONFIG, bus=cell.bus)
    with pytest.raises(RuntimeError, match="operator code"), robot:
        raise RuntimeError("operator code failed")
    assert robot.estopped and "operator code failed" in robot.estop_event.reason


def test_bad_message_estops(robot, cell) -> None:
    cell.bus.publish(L.iiwa_status, b"\x00" * 20)  # wrong fingerprint: decode raises
    wait_until(lambda: robot.estopped, timeout=1, what="e-stop")
    assert "LCM handler" in robot.estop_event.reason


def test_gripper_commands_at_20_hz(cell, robot) -> None:
    probe = _listen(cell)
    target = robot.command
    target[14] = 1.0
    for _ in range(40):
        robot.apply(target, 0.01)
    got = probe.get(L.wsg_command, lcmt_schunk_wsg_command)
    t = np.asarray([r.t_recv for r, _ in got])
    assert (len(t) - 1) / (t[-1] - t[0]) == pytest.approx(20, rel=0.15)
    assert got[-1][1].target_position_mm == 0.0 and got[-1][1].force == proto.WSG_FORCE_DEFAULT_N
    wait_until(lambda: robot.wsg[0].sample.q[0] < 60, timeout=3, what="fingers closing")


def test_session_log_decodes_and_checks(cell) -> None:
    with LcmRobot(ROBOT_CONFIG, bus=cell.bus) as robot:
        target = robot.command
        for _ in range(60):
            target[[0, 7]] += 0.004
            robot.apply(target, 0.01)
    cell.bus.close()
    log = session_log.read(cell.bus.log_path)
    report = session_log.check(log)
    assert report["ok"], report
    for arm in report["arms"].values():
        assert arm["rate_hz"] == pytest.approx(200, rel=0.05)
        assert arm["guard_margin_s"] >= 0
        assert arm["commands"] >= 120
