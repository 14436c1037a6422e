"""The simulated drivers behave as drake-iiwa-driver and drake-schunk-driver do on the wire."""

from __future__ import annotations

import math
import time

import numpy as np
import pytest

from tests.conftest import wait_until
from tests.hardware.conftest import Probe
from worker.hardware import protocol as proto
from worker.hardware.fake_driver import GUARD_ABORT, FakeDriverConfig
from worker.hardware.lcmtypes.drake import lcmt_iiwa_status, lcmt_schunk_wsg_status
from worker.sim.gripper import FINGER_TRAVEL
from worker.sim.scene import Q_HOME

L, R = proto.channels()


def _statuses(probe: Probe, ch: proto.Channels) -> list:
    return probe.get(ch.iiwa_status, lcmt_iiwa_status)


def _wait_valid(probe: Probe, ch: proto.Channels, n: int = 1) -> list:
    def valid():
        got = [m for _, m in _statuses(probe, ch) if m.utime != proto.NO_TIME]
        return got if len(got) >= n else None

    return wait_until(valid, timeout=5, interval=0.01, what=f"valid status on {ch.iiwa_status}")


def _command(cell, ch: proto.Channels, q, utime: int | None = None) -> None:
    utime = proto.now_utime() if utime is None else utime
    cell.bus.publish(ch.iiwa_command, proto.iiwa_command(utime, np.asarray(q)).encode())


def test_warmup_run_then_host_time_at_200_hz(make_cell) -> None:
    cell = make_cell(start=False)
    probe = Probe().listen(cell.bus, L.iiwa_status, R.iiwa_status, L.wsg_status)
    cell.driver.start()
    _wait_valid(probe, R, n=50)
    for ch in (L, R):
        got = _statuses(probe, ch)
        utimes = [m.utime for _, m in got]
        assert utimes[: proto.WARMUP_STATUSES] == [proto.NO_TIME] * proto.WARMUP_STATUSES
        valid = np.asarray(utimes[proto.WARMUP_STATUSES :])
        assert np.all(valid > 0) and np.all(np.diff(valid) > 0)
        assert abs(valid[-1] * 1e-6 - time.time()) < 0.5  # host microseconds since the epoch
        t = np.asarray([r.t_recv for r, _ in got])
        assert (len(t) - 1) / (t[-1] - t[0]) == pytest.approx(200, rel=0.1)
        assert got[0][1].num_joints == 7
        np.testing.assert_allclose(got[-1][1].joint_position_measured, Q_HOME, atol=0.01)
    wsg = probe.get(L.wsg_status)
    assert (len(wsg) - 1) / (wsg[-1].t_recv - wsg[0].t_recv) == pytest.approx(20, rel=0.15)


def test_command_inside_start_guard_aborts(cell) -> None:
    probe = Probe().listen(cell.bus, L.iiwa_status)
    wait_until(lambda: probe.get(L.iiwa_status), timeout=5, what="first status")
    _command(cell, L, Q_HOME)  # well inside 0.25 s of the first status
    wait_until(lambda: cell.driver.aborted, timeout=2, what="the driver's abort")
    assert GUARD_ABORT in cell.driver.aborted
    n = len(probe.get(L.iiwa_status))
    time.sleep(0.1)
    assert len(probe.get(L.iiwa_status)) == n  # the driver is gone: no more status


def test_newest_command_only_and_invalid_utime_means_none(cell) -> None:
    probe = Probe().listen(cell.bus, L.iiwa_status)
    _wait_valid(probe, L)
    q_a = np.asarray(Q_HOME) + 0.01
    q_b = np.asarray(Q_HOME) + 0.02
    _command(cell, L, q_a)
    _command(cell, L, q_b)  # same cycle: only the newest counts

    def commanded():
        return np.asarray(_statuses(probe, L)[-1][1].joint_position_commanded)

    wait_until(lambda: np.allclose(commanded(), q_b), timeout=2, what="command B in force")
    # utime -1: "no command", the driver goes back to the pose held when commanding began.
    _command(cell, L, q_a, utime=proto.NO_TIME)
    wait_until(lambda: np.allclose(commanded(), Q_HOME), timeout=2, what="held pose")
    assert cell.driver.aborted is None


def test_commands_clamped_to_limits_minus_one_degree(cell) -> None:
    probe = Probe().listen(cell.bus, R.iiwa_status)
    _wait_valid(probe, R)
    q = np.asarray(Q_HOME) + 0.0
    q[6] = 3.2  # beyond 175 deg
    q[1] = -2.2  # beyond -120 deg
    _command(cell, R, q)

    def commanded():
        return np.asarray(_statuses(probe, R)[-1][1].joint_position_commanded)

    wait_until(lambda: commanded()[6] != Q_HOME[6], timeout=2, what="command in force")
    assert commanded()[6] == pytest.approx(math.radians(174.0), abs=1e-12)
    assert commanded()[1] == pytest.approx(-math.radians(119.0), abs=1e-12)


def test_wsg_separation_and_unsigned_force(cell) -> None:
    probe = Probe().listen(cell.bus, L.wsg_status, R.wsg_status)
    first = wait_until(lambda: probe.get(L.wsg_status, lcmt_schunk_wsg_status), timeout=3)
    assert first[0][1].actual_position_mm == pytest.approx(2 * FINGER_TRAVEL * 1000, abs=0.1)
    assert pytest.approx(2 * FINGER_TRAVEL * 1000) == proto.WSG_STROKE_MM  # sim stroke = WSG's
    cmd = proto.wsg_command(proto.now_utime(), 40.0, -30.0)  # a negative force reads as 30 N
    cell.bus.publish(L.wsg_command, cmd.encode())

    def width():
        return probe.get(L.wsg_status, lcmt_schunk_wsg_status)[-1][1].actual_position_mm

    wait_until(lambda: abs(width() - 40.0) < 1.0, timeout=3, what="fingers at 40 mm")
    msgs = [m for _, m in probe.get(L.wsg_status, lcmt_schunk_wsg_status)]
    closing = [m for m in msgs if m.actual_speed_mm_per_s < -1.0]
    assert closing, "saw the fingers close"
    assert all(m.actual_force <= 0.0 for m in closing)  # signed by motion, as the real driver
    right = probe.get(R.wsg_status, lcmt_schunk_wsg_status)[-1][1]
    assert right.actual_position_mm == pytest.approx(110.0, abs=0.1)  # untouched gripper


@pytest.mark.parametrize("kind", ["drop", "delay", "freeze", "nan"])
def test_fault_injection_per_arm(cell, kind: str) -> None:
    probe = Probe().listen(cell.bus, L.iiwa_status, R.iiwa_status)
    _wait_valid(probe, L)
    fault = cell.driver.set_fault(0, kind, delay_s=0.2)
    time.sleep(0.1)
    # What left the driver after the fault took hold (one status may have been on its way).
    left = [(r, m) for r, m in _statuses(probe, L) if r.t_wall > fault.t_wall + 0.01]
    right = _statuses(probe, R)
    assert right[-1][0].t_recv > time.monotonic() - 0.02  # the other arm is unaffected
    if kind in ("drop", "delay"):
        assert left == []  # nothing yet: dropped, or still in the 0.2 s delay
    elif kind == "freeze":
        assert len(left) > 10 and len({r.data for r, _ in left}) == 1
    else:
        assert len(left) > 10 and all(np.all(np.isnan(m.joint_position_measured)) for _, m in left)
    if kind == "delay":
        time.sleep(0.2)
        late = _statuses(probe, L)[-1]
        assert late[0].t_wall - late[1].utime * 1e-6 == pytest.approx(0.2, abs=0.03)
    assert fault.t_wall <= time.time()


def test_start_pose_from_config(make_cell) -> None:
    q0 = np.asarray(Q_HOME * 2) + 0.05
    cell = make_cell(FakeDriverConfig(q0=tuple(q0)), log=False)
    probe = Probe().listen(cell.bus, L.iiwa_status)
    got = _wait_valid(probe, L)
    np.testing.assert_allclose(got[-1].joint_position_measured, q0[:7], atol=0.01)
