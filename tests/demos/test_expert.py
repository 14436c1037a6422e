"""Scripted demonstrator on real physics: success, lock exactness, recorded episode format,
replay of the recorded 10 Hz actions, push phase, determinism."""

import json

import numpy as np
import pytest

from worker.demos.expert import Demonstrator, ExpertConfig
from worker.robot.geometry import pose_error
from worker.robot.kinematics import X_LR
from worker.sim.env import BimanualBoxEnv, EnvConfig
from worker.sim.scene import BoxPose2D


@pytest.fixture(scope="module")
def env():
    e = BimanualBoxEnv(EnvConfig(cameras=None))
    yield e
    e.close()


@pytest.fixture(scope="module")
def episode(env):
    return Demonstrator(env, ExpertConfig(images=False)).run(5, box=BoxPose2D(-0.05, 0.58, 0.2))


def test_centred_box_is_carried_to_the_shelf(episode):
    assert episode.outcome == "I", episode.attrs["outcome"]
    assert not episode.attrs["pushed"]
    assert episode.attrs["ik_failures"] == 0 and episode.attrs["lock_holds"] == 0


def test_commanded_relative_pose_is_exact_while_locked(episode):
    """Independent check from the recorded joint commands: FK of every locked command gives
    the relative pose latched at the first locked tick, to 1e-10 m / 1e-6 rad."""
    st = episode.stream
    locked = np.flatnonzero(st["lock"])
    assert len(locked) > 300  # lift + carry + place at 100 Hz
    # the lock latches from the command in force when it engages (the tick before)
    X0 = X_LR(st["q_cmd"][locked[0] - 1])
    e_pos, e_rot = zip(*(pose_error(X0, X_LR(st["q_cmd"][k])) for k in locked), strict=True)
    assert max(e_pos) < 1e-10 and max(e_rot) < 1e-6
    # the gripper poses themselves move a lot meanwhile (it is a carry, not a hold)
    from worker.robot.kinematics import fk_world

    p0 = fk_world(st["q_cmd"][locked[0]])[0][:3, 3]
    p1 = fk_world(st["q_cmd"][locked[-1]])[0][:3, 3]
    assert np.linalg.norm(p1 - p0) > 0.3
    meas = episode.attrs["meas_lock_error"]
    assert 0 < meas["pos_max"] < 5e-3  # the simulated arms follow, but not exactly


def test_episode_record_format(episode):
    d, a = episode.data, episode.attrs
    T = len(d["joints"])
    assert d["actions"].shape == (T, 16) and d["joints"].shape == (T, 14)
    assert d["prev_grip"].shape == (T, 2) and d["box_pose"].shape == (T, 7)
    assert d["teleop_p_WG"].shape == (T, 2, 3) and d["teleop_lock"].dtype == bool
    assert pytest.approx(a["duration"] * 10, abs=1.5) == T
    json.dumps(a)  # attrs are JSON-able
    # action k is the joint command in force at t_{k+1}: the stream's command at that tick
    st = episode.stream
    k = T // 2
    tick = int(np.argmin(np.abs(st["t"] - (k + 1) / 10.0)))  # the tick that ends at t_{k+1}
    np.testing.assert_allclose(d["actions"][k, :14], st["q_cmd"][tick], atol=1e-12)
    # prev_grip at t_k is the gripper command of the preceding tick
    assert set(np.unique(np.round(d["prev_grip"], 6))) <= set(np.unique(np.round(st["grip"], 6)))
    ((t_on, t_off),) = a["lock_intervals"]
    assert a["outcome"]["t_lift"] > t_on and t_off > a["outcome"]["t_placed"]


def test_recorded_actions_replay_to_success(env, episode):
    """The 10 Hz actions alone (first-order hold, as a policy would send them) do the task."""
    b = episode.attrs["box_start"]
    env.reset(box=BoxPose2D(b["x"], b["y"], b["theta"]))
    for act in episode.data["actions"]:
        env.apply(act)
    assert env.verdict().outcome.roman == "I"


def test_far_off_centre_box_is_pushed_first(env):
    ep = Demonstrator(env, ExpertConfig(images=False)).run(3, box=BoxPose2D(0.19, 0.6, 0.05))
    a = ep.attrs
    assert a["pushed"] and "recentre" in a["push_strokes"]
    assert abs(a["box_after_push"]["x"]) < 0.15
    assert ep.outcome == "I", a["outcome"]


def test_same_seed_same_episode(env):
    d = Demonstrator(env, ExpertConfig(images=False))
    e1 = d.run(21, distribution="eval")
    e2 = d.run(21, distribution="eval")
    assert np.array_equal(e1.data["joints"], e2.data["joints"])
    assert e1.attrs == e2.attrs
