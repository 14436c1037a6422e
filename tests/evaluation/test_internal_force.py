"""Internal force on the box (docs/specs/internal_force.md): the decomposition on constructed
wrenches, and the simulated contact forces on two constructed holds of the scripted carry
(firm-16N): frozen still in the air, and frozen with the right gripper commanded 1 cm outward
along the grip axis."""

from __future__ import annotations

import math

import numpy as np
import pytest

from control.vocab import OBS_BOX_POSE
from control.world import WORLDS
from worker.evaluation.baselines import ScriptedPolicy
from worker.evaluation.interface import Chunk
from worker.evaluation.internal_force import COLUMNS, force_summary, internal_wrench, run_force
from worker.evaluation.rollout import RolloutConfig, policy_env, run_trial
from worker.robot import model
from worker.robot.geometry import inverse
from worker.robot.ik import SewIK
from worker.robot.kinematics import fk_world
from worker.robot.sew import psi
from worker.sim import layout

MG = layout.BOX_MASS * 9.81
MU = layout.BOX_FRICTION * 1.0  # box x pad (GripperSpec.pad_friction)


def _pair(f_l, f_r, c_l=(-0.175, 0.6, 0.1), c_r=(0.175, 0.6, 0.1), tau_l=(0, 0, 0),
          tau_r=(0, 0, 0), p_WO=(0.0, 0.6, 0.1)):  # fmt: skip
    """Wrenches about the box centre of forces f_a at contact centroids c_a (+ pure torques)."""
    p = np.asarray(p_WO, dtype=float)
    c = np.array([c_l, c_r], dtype=float)
    f = np.array([f_l, f_r], dtype=float)
    W = np.zeros((2, 6))
    W[:, :3] = f
    W[:, 3:] = np.cross(c - p, f) + np.array([tau_l, tau_r], dtype=float)
    return W, c, p


def test_equal_carry_has_no_internal_wrench():
    d = internal_wrench(*_pair((0, 0, MG / 2), (0, 0, MG / 2)))
    np.testing.assert_allclose(d["net"][:3], [0, 0, MG], atol=1e-12)
    np.testing.assert_allclose(d["f_int"], 0, atol=1e-12)
    np.testing.assert_allclose(d["tau_int"], 0, atol=1e-12)  # opposite moments about the centre


def test_stretch_squeeze_shear_and_twist():
    T = 5.0
    d = internal_wrench(*_pair((-T, 0, MG / 2), (T, 0, MG / 2)))  # pulled apart along x
    assert d["tension"] == pytest.approx(T) and d["shear"] == pytest.approx(0, abs=1e-12)
    np.testing.assert_allclose(d["axis"], [1, 0, 0], atol=1e-12)
    d = internal_wrench(*_pair((T, 0, 0), (-T, 0, 0)))  # pushed together
    assert d["tension"] == pytest.approx(-T)
    d = internal_wrench(*_pair((0, T, 0), (0, -T, 0)))
    assert d["shear"] == pytest.approx(T) and d["tension"] == pytest.approx(0, abs=1e-12)
    d = internal_wrench(*_pair((0, 0, 0), (0, 0, 0), tau_l=(2, 0, 0), tau_r=(-2, 0, 0)))
    assert d["twist"] == pytest.approx(2.0) and d["bend"] == pytest.approx(0, abs=1e-12)


def test_summaries_use_held_knots_only():
    internal = np.array([[1, 2, 2, 0, 0.1, 0.2], [3, 4, 0, 4, 0.3, 0.4], [9, 9, 9, 9, 9, 9]])
    held = np.array([True, True, False])
    pads = np.full((3, 2, 2), 10.0)
    W = np.zeros((3, 2, 6))
    W[:, :, 2] = MG / 2
    s = force_summary(internal, held, pads, W)
    assert s["n_knots"] == 2 and s["f_mean"] == pytest.approx(2.0) and s["f_max"] == 4.0
    assert s["tension_max"] == 2.0 and s["squeeze_max"] == 4.0 and s["tau_max"] == 0.4
    assert s["pad_normal_mean"] == 10.0 and s["net_mean"] == pytest.approx(MG)
    r = run_force([s, {**s, "n_knots": 6, "f_mean": 4.0, "f_max": 7.0}])
    assert r["n_knots"] == 8 and r["f_mean"] == pytest.approx((2 * 2 + 6 * 4) / 8)
    assert r["f_max"] == 7.0 and r["per_trial"]["f_max"]["n"] == 2


class FrozenCarry:
    """The scripted demonstrator until the box is 0.15 m up, then one command held forever
    (with the right gripper moved `stretch` m outward along the grip axis)."""

    def __init__(self, stretch: float) -> None:
        self.inner = ScriptedPolicy(WORLDS["firm-16N"])
        self.stretch = stretch
        self.name = "frozen-carry"
        self.n_obs_steps, self.n_action_steps = self.inner.n_obs_steps, self.inner.n_action_steps
        self.horizon, self.cameras = self.inner.horizon, ()
        self.row: np.ndarray | None = None
        self.t_freeze = math.nan

    def reset(self, seed: int) -> None:
        self.inner.reset(seed)
        self.row, self.t_freeze = None, math.nan

    def predict(self, obs_history):
        chunk = self.inner.predict(obs_history)
        last = obs_history[-1]
        if self.row is None and last[OBS_BOX_POSE][2] > 0.15:
            row = chunk.actions[self.n_obs_steps - 1].copy()
            if self.stretch:
                X_l, X_r = fk_world(row[:14])
                u = X_r[:3, 3] - X_l[:3, 3]
                X_r[:3, 3] += self.stretch * u / np.linalg.norm(u)
                r = SewIK().ik_nearest(inverse(model.X_WR0) @ X_r, psi(row[7:14]), row[7:14])
                assert r.ok
                row[7:14] = r.q
            self.row, self.t_freeze = row, float(last["t"])
        if self.row is None:
            return chunk
        return Chunk(np.tile(self.row, (self.horizon, 1)), chunk.t_obs)

    def close(self) -> None:
        self.inner.close()


@pytest.fixture(scope="module")
def holds():
    out = {}
    for name, stretch in (("still", 0.0), ("stretch", 0.01)):
        policy = FrozenCarry(stretch)
        env = policy_env(policy, WORLDS["firm-16N"])
        try:
            rec = run_trial(env, policy, 0, 0, RolloutConfig(time_limit=7.5))
        finally:
            env.close()
            policy.close()
        out[name] = (rec, policy.t_freeze)
    return out


def _window(rec, t0: float, t1: float) -> np.ndarray:
    a = rec.arrays
    return a["knot_held"] & (a["t"] > t0) & (a["t"] <= t1)


def test_held_box_is_carried_by_its_weight(holds):
    """Contact-force signs: hanging still, the grippers push the box up by m g in total."""
    rec, t_f = holds["still"]
    a = rec.arrays
    w = _window(rec, t_f + 1.0, t_f + 2.5)
    assert w.sum() >= 10
    net = a["grip_wrench"][w][:, 0, :3] + a["grip_wrench"][w][:, 1, :3]
    np.testing.assert_allclose(net.mean(axis=0), [0, 0, MG], atol=0.05 * MG)


def test_box_on_the_table_is_not_counted(holds):
    """Gripped while it still rests on the table, the box is not carried by the grippers
    alone: those segments have no internal-force row (pressing on the table is left out)."""
    rec, _ = holds["still"]
    a = rec.arrays
    on_table = a["knot_held"] & (a["box_pose"][:, 2] < layout.BOX_HALF_Z + 0.002)
    assert on_table.sum() >= 2
    assert np.all(np.isnan(a["internal_force"][on_table]))


def test_static_hold_is_free_of_internal_force(holds):
    """Still in the air, |f_int| is a small fraction of what the grip could hold: below 15 %
    of one gripper's friction capacity mu (N_a + N_b), the squeeze baseline it is judged by."""
    rec, t_f = holds["still"]
    a = rec.arrays
    w = _window(rec, t_f + 1.0, t_f + 2.5)
    capacity = MU * a["pad_normal"][w].sum(axis=2).mean()
    assert capacity > 15.0  # 16 N fingers
    assert a["internal_force"][w][:, COLUMNS.index("f_mean")].mean() < 0.15 * capacity


def test_commanded_stretch_reaches_the_friction_limit(holds):
    """A 1 cm stretch slides the fingers: the peak tension is the Coulomb limit of a gripper
    that also carries half the weight, sqrt((mu (N_a + N_b))^2 - (m g / 2)^2), within 25 %."""
    rec, t_f = holds["stretch"]
    a = rec.arrays
    w = _window(rec, t_f, t_f + 0.5)
    N = a["pad_normal"][w].sum(axis=2).mean()
    limit = math.sqrt((MU * N) ** 2 - (MG / 2) ** 2)
    peak = np.nanmax(a["internal_force"][w][:, COLUMNS.index("tension_max")])
    assert 0.75 * limit < peak < 1.25 * limit
    still, _ = holds["still"]
    w0 = _window(still, t_f, t_f + 0.5)
    assert peak > 2.0 * np.nanmax(still.arrays["internal_force"][w0][:, COLUMNS.index("f_max")])
