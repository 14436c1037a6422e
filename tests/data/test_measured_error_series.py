"""The episode plot summary's X_LR error series against an independent forward kinematics
(pinocchio's model built from the URDF, not the project's closed-form FK): the measured series
shows the tracking error the pose lock hides from the commanded one."""

from __future__ import annotations

import numpy as np
import pytest

from control.vocab import ACTIONS, OBS_JOINTS, TELEOP_LOCK
from worker.data.stats import episode_summary
from worker.robot import model

T, LOCK = 14, (4, 11)  # samples; the transport is [4, 11)


def _episode(rng: np.random.Generator) -> dict[str, np.ndarray]:
    """Joints reached = commands + a tracking error that grows during transport; the commands
    hold one pose through the lock, so the commanded X_LR error is exactly 0."""
    q_cmd = rng.uniform(np.tile(model.Q_LO, 2), np.tile(model.Q_HI, 2), (T, 14)) * 0.8
    q_cmd[LOCK[0] - 1 : LOCK[1]] = q_cmd[LOCK[0] - 1]
    q_meas = q_cmd + rng.normal(0.0, 0.01, (T, 14)) * np.arange(1, T + 1)[:, None]
    lock = np.zeros(T, dtype=bool)
    lock[LOCK[0] : LOCK[1]] = True
    grips = np.zeros((T, 2))
    return {ACTIONS: np.hstack([q_cmd, grips]), OBS_JOINTS: q_meas, TELEOP_LOCK: lock}


def _independent_errors(pin_model, q14: np.ndarray, mask: np.ndarray) -> tuple[list, list]:
    """Per-sample (cm, deg) error of X_LR against its value at the first locked sample."""
    pos, rot = np.zeros(len(q14)), np.zeros(len(q14))
    idx = np.flatnonzero(mask)
    X_ref = pin_model.X_LR(q14[idx[0]])
    for k in idx:
        X = pin_model.X_LR(q14[k])
        pos[k] = np.linalg.norm(X[:3, 3] - X_ref[:3, 3]) * 100
        c = (np.trace(X_ref[:3, :3].T @ X[:3, :3]) - 1) / 2
        rot[k] = np.degrees(np.arccos(np.clip(c, -1.0, 1.0)))
    return pos.tolist(), rot.tolist()


def test_measured_series_equals_independent_fk():
    from worker.robot.pinocchio_model import BimanualPinocchio

    pin_model = BimanualPinocchio()
    data = _episode(np.random.default_rng(7))
    s = episode_summary(data, {"lock_intervals": [list(LOCK)]}, hz=10.0)
    lock = data[TELEOP_LOCK]
    pos, rot = _independent_errors(pin_model, data[OBS_JOINTS], lock)
    assert len(s["measured_pos_err_cm"]) == len(s["measured_rot_err_deg"]) == T
    assert s["measured_pos_err_cm"] == pytest.approx(pos, abs=1e-5)
    assert s["measured_rot_err_deg"] == pytest.approx(rot, abs=1e-4)
    # the tracking error is visible: nonzero inside the transport (after its first sample), 0 out
    inside = np.flatnonzero(lock)
    assert min(s["measured_pos_err_cm"][k] for k in inside[1:]) > 0.01
    assert all(s["measured_pos_err_cm"][k] == 0 for k in np.flatnonzero(~lock))
    # the commanded series (action k is in force at t_{k+1}) stays exact, as the lock makes it
    cmd_mask = np.append(lock[1:], False)
    cpos, crot = _independent_errors(pin_model, data[ACTIONS][:, :14], cmd_mask)
    assert s["pos_err_cm"] == pytest.approx(cpos, abs=1e-5)
    assert s["rot_err_deg"] == pytest.approx(crot, abs=1e-4)
    assert max(s["pos_err_cm"]) < 1e-6


def test_no_transport_gives_zero_series():
    data = _episode(np.random.default_rng(3))
    data[TELEOP_LOCK][:] = False
    s = episode_summary(data, {}, hz=10.0)
    assert s["measured_pos_err_cm"] == [0.0] * T and s["measured_rot_err_deg"] == [0.0] * T
