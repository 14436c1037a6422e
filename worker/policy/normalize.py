"""Per-dimension affine maps of actions and low-dim observations onto [-1, 1].

Diffusion Policy's "limits" normalizer: x_n = scale * x + offset with the dataset's min -> -1
and max -> +1; dimensions whose range is below `range_eps` (a constant gripper, say) are
shifted to 0 instead of being blown up. Values are kept in float32 and serialise exactly
through JSON (a float32 is exactly representable as a JSON double).

`shared` blocks (dimension ranges such as a pose's quaternion) share one scale, the block's
largest range: the components of a rotation are commensurate, and a component that only
jitters (the qx, qy of a box lying level: range ~1e-3) must not be stretched onto [-1, 1],
where physics noise becomes the loudest input and a slightly tilted box in evaluation maps
far outside the training range. Each dimension is still centred on its own mid-range.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import torch


@dataclass
class FieldStats:
    scale: np.ndarray  # (D,) float32
    offset: np.ndarray  # (D,) float32
    min: np.ndarray
    max: np.ndarray
    mean: np.ndarray
    std: np.ndarray

    @classmethod
    def fit(
        cls,
        x: np.ndarray,
        range_eps: float = 1e-4,
        shared: Sequence[tuple[int, int]] = (),
    ) -> FieldStats:
        """Limits normalizer of x (..., D); `shared`: [start, stop) blocks with one scale."""
        x = np.asarray(x, dtype=np.float64).reshape(-1, np.shape(x)[-1])
        x_min, x_max = x.min(axis=0), x.max(axis=0)
        lo, hi = x_min.copy(), x_max.copy()
        for a, b in shared:
            if not 0 <= a < b <= x.shape[1]:
                raise ValueError(f"shared block [{a}, {b}) outside {x.shape[1]} dimensions")
            mid = (lo[a:b] + hi[a:b]) / 2
            half = (hi[a:b] - lo[a:b]).max() / 2
            lo[a:b], hi[a:b] = mid - half, mid + half
        rng = hi - lo
        ignore = rng < range_eps
        rng = np.where(ignore, 2.0, rng)
        scale = 2.0 / rng
        offset = np.where(ignore, -lo, -1.0 - scale * lo)
        f32 = np.float32
        return cls(
            scale.astype(f32),
            offset.astype(f32),
            x_min.astype(f32),
            x_max.astype(f32),
            x.mean(axis=0).astype(f32),
            x.std(axis=0).astype(f32),
        )

    def to_json(self) -> dict[str, list[float]]:
        return {k: getattr(self, k).astype(np.float32).tolist() for k in self._fields()}

    @classmethod
    def from_json(cls, d: Mapping[str, Any]) -> FieldStats:
        return cls(**{k: np.asarray(d[k], dtype=np.float32) for k in cls._fields()})

    @staticmethod
    def _fields() -> tuple[str, ...]:
        return ("scale", "offset", "min", "max", "mean", "std")


@dataclass
class LinearNormalizer:
    fields: dict[str, FieldStats] = field(default_factory=dict)

    @classmethod
    def fit(
        cls,
        data: Mapping[str, np.ndarray],
        shared: Mapping[str, Sequence[tuple[int, int]]] | None = None,
    ) -> LinearNormalizer:
        shared = shared or {}
        return cls({k: FieldStats.fit(v, shared=shared.get(k, ())) for k, v in data.items()})

    def normalize(self, key: str, x: torch.Tensor) -> torch.Tensor:
        f = self.fields[key]
        return x * _t(f.scale, x) + _t(f.offset, x)

    def unnormalize(self, key: str, x: torch.Tensor) -> torch.Tensor:
        f = self.fields[key]
        return (x - _t(f.offset, x)) / _t(f.scale, x)

    def to_json(self) -> dict[str, Any]:
        return {k: v.to_json() for k, v in self.fields.items()}

    @classmethod
    def from_json(cls, d: Mapping[str, Any]) -> LinearNormalizer:
        return cls({k: FieldStats.from_json(v) for k, v in d.items()})


def _t(a: np.ndarray, like: torch.Tensor) -> torch.Tensor:
    return torch.as_tensor(a, dtype=like.dtype, device=like.device)
