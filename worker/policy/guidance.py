"""Constraint guidance of the sampler: pull each denoising step's predicted clean actions
toward the grasp constraint X_LR = X_LR_ref.

At a guided step i the sampler's clean estimate x̂0 (normalized actions, (B, H, Da)) becomes

    x̂0 <- clip(x̂0 - scale * grad L(x̂0)),
    L = 1/2 sum over held knots k of  |p_LR,k - p_ref|^2 / length^2 + |Log(R_ref^T R_LR,k)|^2

where (R_LR,k, p_LR,k) is X_LR by differentiable FK of the knot's joints after unnormalizing
(the normalizer is affine, so the gradient reaches x̂0 through it), and the step continues from
the modified x̂0 (DDIM:
x_{t'} = √ᾱ_{t'} x̂0 + √(1-ᾱ_{t'}) ε̂; DDPM: the posterior mean with x̂0). `length` makes a
position error commensurate with an angle (0.1 m: 1 cm weighs like 0.1 rad).

The FK is the autodiff route's geometry (the URDF's joint placements, `chain_from_urdf_xml`)
batched over knots and both arms in one chain of (K, 2, 4, 4) products, and the rotation log
is `so3_log_smooth` batched: `torch.func.vmap` over the per-configuration versions in
constraint_autodiff.py gives the same numbers at about three times the cost, and this runs at
every guided denoising step.

Held knots: both predicted gripper commands of the knot >= min_grip (taken from x̂0 without
gradient), so a predicted release is not pulled. Which steps: "all", "late" (the second half
of the denoising steps) or "last". At scale 0, or off schedule, x̂0 is returned unchanged, so
the sampler is exactly the plain one.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import lru_cache

import numpy as np
import torch

from worker.analysis.constraint_autodiff import SERIES_BELOW
from worker.analysis.iiwa_chain import N_ARM, chain_from_urdf_xml
from worker.policy.normalize import LinearNormalizer

SCHEDULES = ("all", "late", "last")
N_JOINTS = 14
GRIP = slice(14, 16)


def guided_steps(schedule: str, n_steps: int) -> frozenset[int]:
    """Indices (0 = the first, noisiest denoising step) that `schedule` guides."""
    if schedule == "all":
        return frozenset(range(n_steps))
    if schedule == "late":
        return frozenset(range(n_steps // 2, n_steps))
    if schedule == "last":
        return frozenset({n_steps - 1})
    raise ValueError(f"guidance schedule: one of {SCHEDULES}, got {schedule!r}")


@dataclass(frozen=True)
class GuidanceConfig:
    scale: float = 0.0
    schedule: str = "all"
    length_m: float = 0.1
    min_grip: float = 0.5

    def __post_init__(self) -> None:
        if self.scale < 0:
            raise ValueError("guidance scale must be >= 0")
        guided_steps(self.schedule, 1)


@lru_cache(maxsize=1)
def _chain() -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
    """(X_PJ (7, 4, 4), X_WB (2, 4, 4), X_7G (4, 4)) as float64 tensors."""
    c = chain_from_urdf_xml()
    return tuple(torch.tensor(np.array(x), dtype=torch.float64) for x in (c.X_PJ, c.X_WB, c.X_7G))


def X_LR_torch(q: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
    """(R_LR (K, 3, 3), p_LR (K, 3)) of q (K, 14), differentiable."""
    X_PJ, X_WB, X_7G = _chain()
    K = q.shape[0]
    qa = q.reshape(K, 2, N_ARM)
    c, s = torch.cos(qa)[..., None], torch.sin(qa)[..., None]
    T = X_WB.expand(K, 2, 4, 4)
    for i in range(N_ARM):
        T = T @ X_PJ[i]  # then rotate about the joint's z: columns 0, 1 of T @ Rz(q_i)
        x, y = T[..., 0], T[..., 1]
        ci, si = c[..., i, :], s[..., i, :]
        T = torch.stack([ci * x + si * y, ci * y - si * x, T[..., 2], T[..., 3]], dim=-1)
    T = T @ X_7G
    R_l, p_l = T[:, 0, :3, :3], T[:, 0, :3, 3]
    R_lT = R_l.transpose(-1, -2)
    return R_lT @ T[:, 1, :3, :3], (R_lT @ (T[:, 1, :3, 3] - p_l)[..., None])[..., 0]


def so3_log_batch(R: torch.Tensor) -> torch.Tensor:
    """Rotation vectors (K, 3) of R (K, 3, 3): `so3_log_smooth` on a batch (smooth at 0)."""
    s = 0.5 * torch.stack(
        [R[:, 2, 1] - R[:, 1, 2], R[:, 0, 2] - R[:, 2, 0], R[:, 1, 0] - R[:, 0, 1]], dim=-1
    )
    x = (s * s).sum(-1)
    cos = 0.5 * (R[:, 0, 0] + R[:, 1, 1] + R[:, 2, 2] - 1.0)
    small = x < SERIES_BELOW
    root = torch.sqrt(torch.where(small, torch.ones_like(x), x))
    exact = torch.atan2(root, cos) / root
    series = 1.0 + x / 6.0 + 3.0 * x**2 / 40.0 + 5.0 * x**3 / 112.0
    return torch.where(small, series, exact)[:, None] * s


class ConstraintGuidance:
    """The guide for one prediction: X_LR_ref (4, 4), bound to a policy's normalizer."""

    def __init__(self, cfg: GuidanceConfig, X_ref: np.ndarray) -> None:
        self.cfg = cfg
        self.R_ref = torch.as_tensor(np.asarray(X_ref)[:3, :3], dtype=torch.float64)
        self.p_ref = torch.as_tensor(np.asarray(X_ref)[:3, 3], dtype=torch.float64)

    def bind(self, normalizer: LinearNormalizer, key: str, n_steps: int, clip: bool):  # noqa: ANN201
        """The sampler's hook x̂0, i -> x̂0 (see the module docstring)."""
        steps = guided_steps(self.cfg.schedule, n_steps)

        def guide(x0: torch.Tensor, i: int) -> torch.Tensor:
            if self.cfg.scale == 0.0 or i not in steps:
                return x0
            with torch.enable_grad():
                x = x0.detach().requires_grad_(True)
                loss = self.loss(normalizer.unnormalize(key, x))
                (g,) = torch.autograd.grad(loss, x)
            out = x0 - self.cfg.scale * g.to(x0.dtype)
            return out.clamp(-1.0, 1.0) if clip else out

        return guide

    def residuals(self, actions: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """(position m, rotation rad) residual vectors (B, H, 3) of unnormalized actions."""
        B, H, _ = actions.shape
        q = actions[..., :N_JOINTS].reshape(B * H, N_JOINTS).to(torch.float64)
        R, p = X_LR_torch(q)
        dp = p - self.p_ref
        w = so3_log_batch(self.R_ref.T @ R)
        return dp.reshape(B, H, 3), w.reshape(B, H, 3)

    def held(self, actions: torch.Tensor) -> torch.Tensor:
        """(B, H) knots whose predicted grips are both closed."""
        return (actions[..., GRIP].detach() >= self.cfg.min_grip).all(dim=-1)

    def loss(self, actions: torch.Tensor) -> torch.Tensor:
        dp, w = self.residuals(actions)
        per_knot = (dp**2).sum(-1) / self.cfg.length_m**2 + (w**2).sum(-1)
        return 0.5 * (per_knot * self.held(actions).to(per_knot.dtype)).sum()
