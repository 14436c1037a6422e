"""Projection onto the grasp constraint (worker/evaluation/projection.py, execution.py):
exact on random chunks, the identity on satisfying ones, nothing outside held knots, counted
fallbacks, and a projected rollout whose executed commands keep the constraint at physics rate."""

from __future__ import annotations

import numpy as np
import pytest

from control.vocab import OBS_JOINTS
from control.world import WORLDS
from worker.evaluation.baselines import ScriptedPolicy
from worker.evaluation.execution import OBS_HELD, Execution, ExecutionConfig
from worker.evaluation.projection import LEADERS, ProjectionConfig, Projector, se3_sqrt
from worker.evaluation.rollout import RolloutConfig, policy_env, run_trial
from worker.robot import model
from worker.robot.geometry import inverse, pose_error, se3_exp
from worker.robot.ik import SewIK
from worker.robot.kinematics import X_LR, fk_world
from worker.robot.sew import psi
from worker.sim.world import make_env

# a held carry posture: the scripted demonstrator's at 7.9 s of the regression rollout
Q_CARRY = np.array([0.9347, 0.498, -1.6479, -1.4393, 0.5026, 1.7229, -2.2114,
                    -0.9367, 0.4846, 1.6337, -1.4393, -0.489, 1.7162, 2.1989])  # fmt: skip
WINDOW = slice(1, 9)


def _random_chunk(rng: np.random.Generator, q0: np.ndarray, sigma: float, H: int = 16):
    a = np.zeros((H, 16))
    a[:, :14] = q0 + np.cumsum(rng.normal(0.0, sigma, (H, 14)), axis=0)
    a[:, 14:] = 1.0
    return a


def _satisfying(q: np.ndarray, X_ref: np.ndarray) -> np.ndarray:
    """q with the right arm solved so that X_LR(q) = X_ref exactly (to round-off)."""
    X_l, _ = fk_world(q)
    r = SewIK().ik_nearest(inverse(model.X_WR0) @ X_l @ X_ref, psi(q[7:14]), q[7:14])
    assert r.ok
    out = q.copy()
    out[7:14] = r.q
    return out


def test_se3_sqrt_squares_back():
    rng = np.random.default_rng(0)
    for _ in range(20):
        X = se3_exp(rng.normal(0, 0.5, 6))
        H = se3_sqrt(X)
        np.testing.assert_allclose(H @ H, X, atol=1e-12)


@pytest.mark.parametrize("leader", LEADERS)
def test_projected_knots_keep_the_reference_exactly(leader):
    rng = np.random.default_rng(1)
    X_ref = X_LR(Q_CARRY)
    P = Projector(ProjectionConfig(leader=leader))
    n_ok = 0
    for _ in range(10):  # random walks: relative-pose errors of ~1-3 cm, like a policy's
        for q in _random_chunk(rng, Q_CARRY, 0.003)[:, :14]:
            out, why = P.project(q, X_ref)
            if why is not None:
                np.testing.assert_array_equal(out, q)  # a fallback is the prediction
                continue
            n_ok += 1
            e_p, e_r = pose_error(X_ref, X_LR(out))
            assert e_p <= 1e-9 and e_r <= 1e-9
            if leader == "left":
                np.testing.assert_array_equal(out[:7], q[:7])
            if leader == "right":
                np.testing.assert_array_equal(out[7:], q[7:])
    assert n_ok >= 150  # of 160


@pytest.mark.parametrize("leader", LEADERS)
def test_projection_is_the_identity_on_the_constraint(leader):
    rng = np.random.default_rng(2)
    X_ref = X_LR(Q_CARRY)
    P = Projector(ProjectionConfig(leader=leader))
    for q in _random_chunk(rng, Q_CARRY, 0.01)[:, :14]:
        q_sat = _satisfying(q, X_ref)
        out, why = P.project(q_sat, X_ref)
        assert why is None
        np.testing.assert_allclose(out, q_sat, atol=1e-9)


def test_infeasible_projection_falls_back_and_is_counted():
    X_far = X_LR(Q_CARRY).copy()
    X_far[:3, 3] += [3.0, 0.0, 0.0]  # 3 m apart: out of reach
    P = Projector()
    q = Q_CARRY.copy()
    out, why = P.project(q, X_far)
    assert why is not None and "reach" in why
    np.testing.assert_array_equal(out, q)


@pytest.fixture(scope="module")
def scene():
    env = make_env(WORLDS["tight-9N"], images=False)
    yield env.scene
    env.close()


def test_execution_leaves_unheld_chunks_and_releases_alone(scene):
    rng = np.random.default_rng(3)
    ex = Execution(ExecutionConfig(mode="project"), scene)
    a = _random_chunk(rng, Q_CARRY, 0.01)
    obs = {OBS_JOINTS: Q_CARRY, OBS_HELD: np.bool_(False)}
    rows, held = ex.chunk(obs, a, WINDOW)
    assert not held.any()
    np.testing.assert_array_equal(rows, a[WINDOW])
    a[5:, 14:] = 0.2  # the policy releases from knot 5 on
    rows, held = ex.chunk({**obs, OBS_HELD: np.bool_(True)}, a, WINDOW)
    np.testing.assert_array_equal(held, np.arange(16) < 5)
    np.testing.assert_array_equal(rows[4:], a[5:9])  # released knots untouched
    X_ref = X_LR(Q_CARRY)
    for r in rows[:4]:
        e_p, e_r = pose_error(X_ref, X_LR(r[:14]))
        assert e_p <= 1e-9 and e_r <= 1e-9
    stats = ex.projection_stats()["knot"]
    assert stats["projected"] + stats["fallback"] == 4


def test_projected_rollout_keeps_the_constraint_between_knots():
    """The scripted carry with knots and first-order-hold commands projected: every executed
    physics-rate command of a held segment keeps X_LR_ref to 1e-9."""
    policy = ScriptedPolicy()
    env = policy_env(policy, WORLDS["tight-9N"])
    cfg = RolloutConfig(execution=ExecutionConfig(
        mode="project", projection=ProjectionConfig(interpolation=True)))  # fmt: skip
    try:
        rec = run_trial(env, policy, 0, 0, cfg)
    finally:
        env.close()
        policy.close()
    a = rec.arrays
    seg = np.isfinite(a["cmd_pos_cm"])
    assert seg.sum() > 30
    assert np.nanmax(a["cmd_pos_cm"]) <= 1e-7 and np.nanmax(a["cmd_rot_deg"]) <= 1e-7
    p = rec.meta["projection"]
    assert p["interpolated"]["projected"] > 20 * p["knot"]["projected"] > 0
    assert rec.meta["execution"]["projection"]["interpolation"] is True
    assert rec.outcome == "I"
