"""[-1, 1] normalizer: limits, constant dimensions, inverse, exact JSON round trip."""

from __future__ import annotations

import json

import numpy as np
import pytest
import torch

from worker.policy.normalize import LinearNormalizer


def test_limits_map_to_unit_box_and_invert() -> None:
    rng = np.random.default_rng(0)
    x = rng.normal(size=(500, 5)).astype(np.float32) * [1, 10, 0.1, 3, 1]
    x[:, 4] = 0.7  # constant gripper
    norm = LinearNormalizer.fit({"a": x})
    y = norm.normalize("a", torch.from_numpy(x)).numpy()
    np.testing.assert_allclose(y[:, :4].min(axis=0), -1, atol=1e-6)
    np.testing.assert_allclose(y[:, :4].max(axis=0), 1, atol=1e-6)
    np.testing.assert_allclose(y[:, 4], 0.0, atol=1e-7)
    back = norm.unnormalize("a", torch.from_numpy(y)).numpy()
    np.testing.assert_allclose(back, x, rtol=1e-5, atol=1e-5)


def test_shared_block_keeps_a_quaternion_commensurate() -> None:
    """A level box: yaw spans qz in [-0.2, 0.2], qx/qy only jitter. Sharing the block's scale
    keeps the jitter near 0 instead of stretching it onto [-1, 1]."""
    rng = np.random.default_rng(2)
    th = rng.uniform(-0.4, 0.4, 400)
    jitter = rng.normal(scale=3e-4, size=(400, 2))
    q = np.column_stack([jitter, np.sin(th / 2), np.cos(th / 2)])
    pose = np.column_stack([rng.uniform(-0.2, 0.2, (400, 3)), q])
    plain = LinearNormalizer.fit({"box": pose})
    shared = LinearNormalizer.fit({"box": pose}, {"box": [(3, 7)]})
    y_plain = plain.normalize("box", torch.from_numpy(pose)).numpy()
    y = shared.normalize("box", torch.from_numpy(pose)).numpy()
    assert np.abs(y_plain[:, 3]).max() == pytest.approx(1.0, abs=1e-5)  # jitter blown up
    scale_qz = 2.0 / (pose[:, 5].max() - pose[:, 5].min())
    np.testing.assert_allclose(shared.fields["box"].scale[3:], scale_qz, rtol=1e-6)
    assert np.abs(y[:, 3:5]).max() < 0.01  # jitter stays jitter
    np.testing.assert_allclose([y[:, 5].min(), y[:, 5].max()], [-1, 1], atol=1e-5)
    np.testing.assert_allclose(y[:, :3].min(axis=0), -1, atol=1e-5)  # position: own limits
    # a 1 mrad tilt in evaluation moves the input by ~1e-3, not by several units
    tilted = pose[:1].copy()
    tilted[0, 3] += 5e-4
    dy = shared.normalize("box", torch.from_numpy(tilted)) - shared.normalize(
        "box", torch.from_numpy(pose[:1])
    )
    assert float(dy.abs().max()) < 0.01
    back = shared.unnormalize("box", torch.from_numpy(y)).numpy()
    np.testing.assert_allclose(back, pose, atol=1e-6)
    # stored limits are the data's, not the widened block's
    np.testing.assert_allclose(shared.fields["box"].min, pose.min(axis=0), atol=1e-7)
    with pytest.raises(ValueError, match="outside"):
        LinearNormalizer.fit({"box": pose}, {"box": [(3, 9)]})


def test_json_round_trip_is_exact() -> None:
    rng = np.random.default_rng(1)
    norm = LinearNormalizer.fit({"a": rng.normal(size=(50, 3)), "b": rng.uniform(size=(9, 2))})
    again = LinearNormalizer.from_json(json.loads(json.dumps(norm.to_json())))
    for k, f in norm.fields.items():
        for name in ("scale", "offset", "min", "max", "mean", "std"):
            a, b = getattr(f, name), getattr(again.fields[k], name)
            assert a.dtype == b.dtype == np.float32 and np.array_equal(a, b)
