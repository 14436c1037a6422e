"""Jacobian and Hessians of a generic constraint f: R^n -> R^m by torch autodiff.

Generic and slow (docs/specs/curvature.md §9: ~100x the analytic route); used for closed-form tests
and as the independent route for the task constraint. float64 throughout.
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np
import torch
from torch.func import jacfwd, jacrev, vmap

from worker.analysis.curvature import TAU_FLOAT64, CurvatureResult, kretschmann

TorchFn = Callable[[torch.Tensor], torch.Tensor]
"""f(q) with q (n,) -> (m,), written with torch ops that vmap can batch."""


def jacobian_hessian(
    f: TorchFn, q: np.ndarray, inner: str = "fwd"
) -> tuple[np.ndarray, np.ndarray]:
    """J (B, m, n) and H (B, m, n, n) of f at q (B, n), H[b, k, i, j] = d2 f_k / dq_j dq_i.

    Forward over ``inner`` (forward by default: for the 14-joint residuals forward-over-
    forward is ~5x faster than forward-over-reverse under vmap; both are exact). J comes
    out of the same pass as an auxiliary output.
    """
    jac = jacfwd(f) if inner == "fwd" else jacrev(f)

    def jac_twice(x: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        Jx = jac(x)
        return Jx, Jx

    qt = torch.as_tensor(np.atleast_2d(q), dtype=torch.float64)
    H, J = vmap(jacfwd(jac_twice, has_aux=True))(qt)
    return J.detach().numpy(), H.detach().numpy()


def kretschmann_autodiff(
    f: TorchFn, q: np.ndarray, rank: int | None = None, tau: float = TAU_FLOAT64
) -> CurvatureResult:
    """Kretschmann scalar of the level sets of f through each row of q (B, n)."""
    J, H = jacobian_hessian(f, q)
    return kretschmann(J, H, rank=rank, tau=tau)
