"""Env: command clock / first-order hold, determinism, sampling ranges, physics sanity."""

import numpy as np
import pytest

from worker.sim import layout
from worker.sim.env import BimanualBoxEnv, EnvConfig, sample_box_pose
from worker.sim.scene import TAU_MAX, BoxPose2D


@pytest.fixture(scope="module")
def env():
    e = BimanualBoxEnv(EnvConfig(cameras=None))
    yield e
    e.close()


def test_reset_places_box_and_observation_keys(env):
    obs = env.reset(box=BoxPose2D(0.1, 0.6, 0.3))
    assert set(obs) == {"joints", "prev_grip", "box_pose"}
    assert obs["joints"].shape == (14,) and obs["prev_grip"].shape == (2,)
    x, y, z, qx, qy, qz, qw = obs["box_pose"]
    assert (x, y, z) == pytest.approx((0.1, 0.6, layout.BOX_HALF_Z), abs=1e-6)
    assert 2 * np.arctan2(qz, qw) == pytest.approx(0.3, abs=1e-6)


def test_command_clock_follows_physics_grid(env):
    env.reset(seed=1)
    a = env.command
    for _ in range(3):
        env.apply(a, 0.01)  # 100 Hz commands on 240 Hz physics: 2.4 steps each
    assert env.time == pytest.approx(round(0.03 * 240) / 240)
    for _ in range(7):
        env.apply(a, 0.01)
    assert env.time == pytest.approx(0.1)  # exactly 24 steps after 10 commands


def test_first_order_hold_reaches_target_smoothly(env):
    env.reset(seed=2)
    a = env.command.copy()
    a[3] += 0.2  # left elbow
    q_prev = env.scene.joints()[3]
    steps = []
    for _ in range(10):  # 1 s in 0.1 s knots, target held after the first
        env.apply(a)
        q = env.scene.joints()[3]
        steps.append(q - q_prev)
        q_prev = q
    assert env.scene.joints()[3] == pytest.approx(a[3], abs=2e-3)
    assert max(abs(s) for s in steps) < 0.2  # no jump: the ramp spreads over the period


def test_motor_torques_stay_within_limits(env):
    env.reset(seed=3)
    a = env.command.copy()
    a[:14] += 0.3  # a large step on every joint
    for _ in range(5):
        env.apply(a)
        for arm in env.scene.arms:
            tau = [s[3] for s in env.scene.client.getJointStates(arm, range(7))]
            assert np.all(np.abs(tau) <= np.asarray(TAU_MAX) + 1e-6)


def _rollout(env, seed):
    env.reset(seed=seed)
    a = env.command.copy()
    out = []
    for k in range(8):
        a[:14] += 0.02 * np.sin(np.arange(14) + k)
        a[14:] = [k % 2, 1 - k % 2]
        env.apply(a)
        obs = env.observe()
        out.append(np.concatenate([obs["joints"], obs["box_pose"]]))
    return np.asarray(out)


def test_deterministic_for_a_seed(env):
    r1 = _rollout(env, 11)
    _rollout(env, 12)  # another episode in between must not leak state
    r2 = _rollout(env, 11)
    assert np.array_equal(r1, r2)


@pytest.mark.parametrize("dist", ["train", "eval"])
def test_box_pose_sampling_ranges(dist):
    rng = np.random.default_rng(0)
    r = layout.DISTRIBUTIONS[dist]
    poses = [sample_box_pose(rng, dist) for _ in range(500)]
    for key in ("x", "y", "theta"):
        v = np.array([getattr(p, key) for p in poses])
        lo, hi = r[key]
        assert v.min() >= lo and v.max() < hi
        assert v.max() - v.min() > 0.9 * (hi - lo)  # covers the range


def test_box_rests_on_table_under_gravity(env):
    env.reset(box=BoxPose2D(-0.1, 0.62, -0.2))
    for _ in range(10):
        env.apply(env.command)
    x, y, z = env.scene.box_pose()[:3]
    assert (x, y, z) == pytest.approx((-0.1, 0.62, layout.BOX_HALF_Z), abs=2e-4)
