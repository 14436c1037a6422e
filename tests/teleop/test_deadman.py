"""The dead-man enable and the halt on a robot error, on the simulated arms with a test clock:
commands flow only within `deadman_s` of the last refresh; the viser button's hold messages
(what the browser sends while it is pressed) are the refreshes."""

from __future__ import annotations

import numpy as np
import pytest

from tests.conftest import wait_until
from tests.teleop.viser_client import ViserClient

LEFT = 0


class Clock:
    def __init__(self) -> None:
        self.t = 100.0

    def __call__(self) -> float:
        return self.t


@pytest.fixture
def clock() -> Clock:
    return Clock()


@pytest.fixture
def guarded(env, clock):
    from worker.teleop.session import SessionConfig, TeleopSession

    return TeleopSession(env, SessionConfig(deadman_s=0.5), clock=clock)


def test_commands_only_while_enabled_and_lapse_after_timeout(guarded, env, clock) -> None:
    s = guarded
    X = s.intent_pose(LEFT)
    X[:3, 3] += [0.0, 0.0, 0.05]
    s.set_target(LEFT, X)
    t0, q0 = env.time, s.q.copy()
    assert not s.step()  # never enabled: nothing commanded, the sim does not run
    assert env.time == t0 and np.array_equal(s.q, q0)
    assert s.status().text == "hold: dead-man enable released" and not s.status().ok
    s.enable()
    clock.t += 0.49  # still inside the 0.5 s window
    assert s.step() and env.time > t0
    moved = s.q.copy()
    assert not np.array_equal(moved, q0)
    clock.t += 0.02  # 0.51 s after the refresh: lapsed
    t1 = env.time
    for _ in range(5):
        assert not s.step()
    assert env.time == t1 and np.array_equal(s.q, moved) and s.holds == 6
    s.enable()  # a new refresh resumes from where it held
    assert s.step() and s.status().ok
    s.release()
    assert not s.step()


def test_robot_error_halts_the_session(env) -> None:
    from worker.episode.robot import SimRobot
    from worker.teleop.session import TeleopSession

    class Boom(RuntimeError):
        pass

    class FailingRobot(SimRobot):
        calls = 0

        def apply(self, command, duration) -> None:  # noqa: ANN001
            self.calls += 1
            raise Boom("e-stop: iiwa right silent")

    robot = FailingRobot(env)
    s = TeleopSession(robot, halt_on=(Boom,))
    assert not s.step()
    assert s.halted == "e-stop: iiwa right silent"
    assert s.status().text == "halted: e-stop: iiwa right silent"
    assert not s.step() and robot.calls == 1  # nothing commanded after the halt
    with pytest.raises(RuntimeError, match="halted"):
        s.record_start()


def test_viser_hold_messages_refresh_the_enable(guarded, clock) -> None:
    from viser import _messages

    from worker.jobs.teleop import start_viser
    from worker.teleop.viser_ui import DEADMAN_HZ, TeleopUI

    server, url = start_viser((18300, 18399))
    ui = TeleopUI(server, guarded, lambda ep, name: "saved")
    client = ViserClient(url)
    try:
        wait_until(lambda: server.get_clients(), timeout=10, what="client connect")
        assert not guarded.enabled
        hold = _messages.GuiButtonHoldMessage(uuid=ui.deadman._impl.uuid, frequency=DEADMAN_HZ)
        client.send(hold)
        wait_until(lambda: guarded.enabled, timeout=10, what="hold callback")
        ui.refresh()
        assert "enabled" in ui.enable_md.content
        clock.t += 0.6  # no further hold message: lapsed
        assert not guarded.enabled
        ui.refresh()
        assert "released" in ui.enable_md.content
    finally:
        client.close()
        server.stop()
