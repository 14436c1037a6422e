"""The connector's safety functions on their own (no bus)."""

from __future__ import annotations

import numpy as np
import pytest

from worker.hardware import protocol as proto
from worker.hardware.safety import (
    Sample,
    StartPoseError,
    StatusMonitor,
    TargetJumpError,
    check_jump,
    check_start,
    clamp_joints,
    limit_step,
)

DRAKE_V_MAX = (1.483529, 1.483529, 1.745329, 1.308996, 2.268928, 2.356194, 2.356194)


def test_velocity_limits_are_drakes_iiwa14() -> None:
    np.testing.assert_allclose(proto.V_MAX, DRAKE_V_MAX, atol=1e-6)


def test_limit_step_keeps_direction_and_bounds_every_joint() -> None:
    step = np.tile(proto.V_MAX, 2) * proto.IIWA_PERIOD
    rng = np.random.default_rng(0)
    for _ in range(100):
        q0 = rng.uniform(-1, 1, 14)
        target = q0 + rng.uniform(-0.1, 0.1, 14)
        q1 = limit_step(q0, target, step)
        assert np.all(np.abs(q1 - q0) <= step * (1 + 1e-12))
        d0, d1 = target - q0, q1 - q0
        scale = np.linalg.norm(d1) / np.linalg.norm(d0)
        np.testing.assert_allclose(d1, scale * d0, atol=1e-15)  # same direction, shorter
        assert 0 < scale <= 1
    small = q0 + 0.5 * step
    np.testing.assert_array_equal(limit_step(q0, small, step), small)  # within: unchanged


def test_clamp_inside_driver_limits() -> None:
    q = np.full(14, 10.0)
    np.testing.assert_allclose(clamp_joints(q), np.tile(proto.Q_DRIVER_MAX, 2))
    np.testing.assert_allclose(np.rad2deg(proto.Q_DRIVER_MAX), [169, 119, 169, 119, 169, 119, 174])


def test_jump_and_start_checks() -> None:
    q = np.zeros(14)
    check_jump(q, q + 0.2, 0.25)
    with pytest.raises(TargetJumpError, match="joint 3"):
        check_jump(q, q + np.eye(14)[3] * 0.3, 0.25)
    with pytest.raises(TargetJumpError):
        check_jump(q, q + np.nan, 0.25)
    check_start(q, q + 0.04, 0.05)
    with pytest.raises(StartPoseError, match="right arm's joint 2"):
        check_start(q, np.eye(14)[8] * 0.1, 0.05)


def test_monitor_ignores_warmup_and_repeats_and_flags_nan() -> None:
    m = StatusMonitor("iiwa left", timeout=0.05, max_latency=None)
    q = np.zeros(7)
    assert m.receive(Sample(proto.NO_TIME, 0.0, q), True) is None
    assert m.sample is None and m.fault(0.0) == "iiwa left: no valid status"
    assert not m.ready(0.3, 0.25)
    m.receive(Sample(100, 0.1, q), True)
    assert m.ready(0.25, 0.25) and m.fault(0.12) is None
    m.receive(Sample(100, 0.2, q), True)  # same utime: frozen, does not refresh
    assert m.repeated == 1 and "no new status" in m.fault(0.2)
    assert "non-finite" in m.receive(Sample(200, 0.21, q + np.nan), False)
    assert "non-finite" in m.fault(0.21)  # sticky


def test_monitor_latency() -> None:
    m = StatusMonitor("wsg right", timeout=0.25, max_latency=0.05)
    m.receive(Sample(proto.now_utime() - 200_000, 0.0, np.zeros(1)), True)
    assert "after its stamp" in m.fault(0.01)
