"""The episode loop's joint-command path (replays, perturbations, policies) and its guards."""

from __future__ import annotations

import numpy as np
import pytest

from control.vocab import ACTIONS, LEFT, OBS_JOINTS
from worker.episode.commander import Commander
from worker.episode.intent import Intent, JointIntent
from worker.episode.loop import EpisodeLoop
from worker.episode.recorder import Recorder
from worker.episode.robot import SimRobot
from worker.episode.sources import JointCommandSource
from worker.robot.kinematics import fk_world
from worker.robot.sew import psi as sew_psi
from worker.sim.env import BimanualBoxEnv, EnvConfig


@pytest.fixture(scope="module")
def env():
    e = BimanualBoxEnv(EnvConfig(cameras=None))
    yield e
    e.close()


def _loop(env, tick_s: float = 0.01) -> EpisodeLoop:  # noqa: ANN001
    env.reset(seed=1)
    robot = SimRobot(env)
    return EpisodeLoop(robot, Commander(robot.command, tick_s), tick_s)


def test_joint_commands_pass_through_and_knots_hold_the_next_command(env):
    loop = _loop(env)
    q0 = loop.commander.q.copy()
    n = 35  # 0.35 s at 100 Hz: knots at 0, 0.1, 0.2, 0.3 s
    q = q0 + np.linspace(0.0, 0.2, n)[:, None]
    grip = np.tile([0.0, 1.0], (n, 1))
    loop.start_recording(Recorder(loop.robot, 10.0, 100.0))
    loop.run(JointCommandSource(q, grip))
    ep = loop.stop_recording().episode()
    assert np.array_equal(ep.stream["q_cmd"], q)
    assert len(ep.data[OBS_JOINTS]) == 4
    # action k is the command in force at t_{k+1} (the tick ending then); the last: the end
    expected = np.concatenate([q[[9, 19, 29, 34]], grip[[9, 19, 29, 34]]], axis=1)
    assert np.array_equal(ep.data[ACTIONS], expected)
    assert "p_WG" not in ep.stream and not any(k.startswith("teleop_") for k in ep.data)
    assert ep.attrs["lock_intervals"] == [] and ep.attrs["ik_failures"] == 0


def test_a_joint_intent_while_locked_is_refused(env):
    loop = _loop(env)
    q = loop.commander.q
    X = np.stack(fk_world(q))
    psi = (sew_psi(q[:7]), sew_psi(q[7:]))
    res = loop.commander.command(Intent(X, psi, (0.0, 0.0), lock=True, control_arm=LEFT))
    assert res.event == "engaged" and res.locked and res.lock_step.ok
    with pytest.raises(RuntimeError, match="lock"):
        loop.commander.command(JointIntent(q, (0.0, 0.0)))
