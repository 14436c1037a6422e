"""[-1, 1] normalizer: limits, constant dimensions, inverse, exact JSON round trip."""

from __future__ import annotations

import json

import numpy as np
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


def test_json_round_trip_is_exact() -> None:
    rng = np.random.default_rng(1)
    norm = LinearNormalizer.fit({"a": rng.normal(size=(50, 3)), "b": rng.uniform(size=(9, 2))})
    again = LinearNormalizer.from_json(json.loads(json.dumps(norm.to_json())))
    for k, f in norm.fields.items():
        for name in ("scale", "offset", "min", "max", "mean", "std"):
            a, b = getattr(f, name), getattr(again.fields[k], name)
            assert a.dtype == b.dtype == np.float32 and np.array_equal(a, b)
