"""IsolatedLcmRobot: the connector in its own process, here with the simulated drivers beside it
on that process's memq bus."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from tests.conftest import wait_until
from tests.hardware.conftest import REPO, ROBOT_CONFIG, RT_PRIORITY
from worker.hardware import session_log
from worker.hardware.fake_driver import FakeDriverConfig
from worker.hardware.isolated import IsolatedLcmRobot
from worker.hardware.safety import EStopped, TargetJumpError
from worker.sim import layout
from worker.sim.env import sample_box_pose
from worker.sim.scene import Q_HOME

SIM = FakeDriverConfig(realtime_priority=RT_PRIORITY)
ORPHAN = f"""
import sys, time
from worker.hardware.fake_driver import FakeDriverConfig
from worker.hardware.isolated import IsolatedLcmRobot
from worker.hardware.lcm_robot import LcmRobotConfig
r = IsolatedLcmRobot(LcmRobotConfig(realtime_priority={RT_PRIORITY}), log_path=sys.argv[1],
                     simulate=FakeDriverConfig(realtime_priority={RT_PRIORITY})).connect()
print("connector", r._proc.pid, flush=True)
while True:
    r.apply(r.command, 0.01)
"""


def test_calls_errors_and_estop_cross_the_process(tmp_path: Path) -> None:
    log = tmp_path / "session.lcmlog"
    with IsolatedLcmRobot(ROBOT_CONFIG, log_path=log, simulate=SIM) as robot:
        robot.begin_episode(np.asarray(Q_HOME * 2))
        target = robot.command
        for _ in range(20):
            target[[0, 7]] += 0.005
            robot.apply(target, 0.01)
        assert robot.time == pytest.approx(0.2)
        robot.drain()
        np.testing.assert_array_equal(robot.command, target)
        obs = robot.observe()  # the simulated cell reports its box like motion capture would
        assert set(obs) == {"joints", "prev_grip", "box_pose"}
        assert obs["box_pose"][2] == pytest.approx(layout.BOX_HALF_Z, abs=1e-3)  # on the table
        robot.place_box(7, "eval")  # what an operator does between trials
        box = sample_box_pose(np.random.default_rng(7), "eval")
        robot.apply(robot.command, 0.05)
        np.testing.assert_allclose(robot.observe()["box_pose"][:2], [box.x, box.y], atol=1e-3)
        jump = robot.command
        jump[2] += 0.8
        with pytest.raises(TargetJumpError):  # raised in the child, re-raised here
            robot.apply(jump, 0.01)
        robot.estop("test")
        assert robot.wait_hold(1.0) and robot.estopped
        with pytest.raises(EStopped, match="test"):
            robot.apply(robot.command, 0.01)
        assert robot.state()["estop"]["reason"] == "test"
    assert session_log.check(session_log.read(log))["ok"]


def test_exception_in_with_body_estops(tmp_path: Path) -> None:
    robot = IsolatedLcmRobot(replace(ROBOT_CONFIG), simulate=SIM)
    with pytest.raises(RuntimeError, match="caller"), robot:
        raise RuntimeError("caller failed")
    assert robot._props["estop"] is not None and "caller failed" in robot._props["estop"]


def test_orphaned_connector_estops_and_exits(tmp_path: Path) -> None:
    log = tmp_path / "orphan.lcmlog"
    parent = subprocess.Popen(
        [sys.executable, "-c", ORPHAN, str(log)], cwd=REPO, stdout=subprocess.PIPE, text=True
    )
    try:
        line = ""
        while not line.startswith("connector "):  # pybullet prints to stdout too
            line = parent.stdout.readline()
        child = int(line.split()[1])
        time.sleep(0.5)
        t_kill = time.time()
    finally:
        parent.send_signal(signal.SIGKILL)  # the child notices, e-stops and exits
        parent.wait(10)

    def child_gone() -> bool:
        try:
            os.kill(child, 0)
        except ProcessLookupError:
            return True
        return False

    wait_until(child_gone, timeout=10, what="the connector process to exit")
    last = max(session_log.read(log).stream("IIWA_COMMAND_LEFT").t_log) * 1e-6
    assert last - t_kill < 0.6  # the e-stop hold, then nothing
