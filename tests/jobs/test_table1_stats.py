"""Table I transport errors on constructed joint streams with known relative-pose errors."""

from __future__ import annotations

import numpy as np

from worker.data.stats import action_lock, episode_transport_error, transport_mask
from worker.robot import model
from worker.robot.geometry import inverse
from worker.robot.ik import SewIK
from worker.robot.kinematics import fk_world
from worker.robot.sew import psi
from worker.sim.scene import Q_HOME


def _right_arm_moved_by(q14: np.ndarray, dx: float) -> np.ndarray:
    """q14 with the right tool translated by dx along W x (IK, same psi)."""
    _, X_WR = fk_world(q14)
    X = X_WR.copy()
    X[0, 3] += dx
    r = SewIK().ik_nearest(inverse(model.X_WR0) @ X, psi(q14[7:]), q14[7:])
    assert r.ok
    return np.concatenate([q14[:7], r.q])


def test_known_offset_during_transport_and_none_after_unlock():
    q0 = np.array(Q_HOME * 2)
    q1 = _right_arm_moved_by(q0, 0.01)  # 1 cm relative offset
    q2 = _right_arm_moved_by(q0, 0.05)  # arms move apart after the lock is released
    # samples 0-1 free, 2-5 locked (tick at t_k locked), 6-7 free
    lock = np.array([0, 0, 1, 1, 1, 1, 0, 0], dtype=bool)
    # actions: a_k is the command at t_{k+1}; half of transport at the offset, then apart
    actions = np.stack([q0, q0, q0, q1, q1, q2, q2, q2])
    data = {"actions": np.pad(actions, ((0, 0), (0, 2))), "joints": actions, "teleop_lock": lock}
    assert transport_mask(lock) == [(2, 6)]
    assert transport_mask(action_lock(lock)) == [(1, 5)]
    e = episode_transport_error(data)["commanded"]
    # a_1..a_4 = q0, q0, q1, q1 -> errors 0, 0, 1, 1 cm; a_5 (after unlock) is not transport
    assert np.isclose(e["pos_cm_max"], 1.0, atol=1e-6)
    assert np.isclose(e["pos_cm_mean"], 0.5, atol=1e-6)
    assert e["n"] == 4
