"""What the scalar SEW IK (ik.py) and its batch path (ik_batch.py) share: tolerances, the tool
frame removal, status codes with UI reasons, single and batch results."""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field
from enum import IntEnum
from functools import cached_property
from typing import NamedTuple, Protocol

import numpy as np

from worker.robot import model
from worker.robot.sew import SewParams

REACH_TOL = 1e-12  # m, slack on the reach test
EPS_AXIS = 1e-14  # exact-degeneracy threshold for the spherical-pair hypot values
REACH_MIN = abs(model.D_SE - model.D_EW)

# Which of the two values of each joint branch b uses (docs/specs/sew_ik.md §6.2): joint j follows
# i2 (q1, q2), i2^i4 (q3), i4 (q4), i4^i6 (q5), i6 (q6, q7).
BRANCH_BITS = np.array(
    [[(b >> 2) & 1, (b >> 2) & 1, ((b >> 2) ^ (b >> 1)) & 1, (b >> 1) & 1,
      ((b >> 1) ^ b) & 1, b & 1, b & 1] for b in range(8)]
)  # fmt: skip
BRANCH_BITS.setflags(write=False)


@dataclass(frozen=True)
class ToolFrame:
    """A tool frame T fixed on link_7, in the form the solvers remove it from a target X_BT:
    R_B7 = R_BT R_T7 and p_BWc = p_BT - R_B7 p_WcT (Wc the wrist centre)."""

    R_T7: tuple[float, ...]  # R_7T^T, row-major 9-tuple
    rotated: bool  # R_7T is not the identity (else the rotation product is skipped)
    p_WcT: tuple[float, float, float]  # wrist centre to T, in link_7 axes

    @classmethod
    def from_T12(cls, t: Sequence[float]) -> ToolFrame:
        """From X_7T as a row-major 12-tuple (fastse3.T12)."""
        R_T7 = (t[0], t[4], t[8], t[1], t[5], t[9], t[2], t[6], t[10])
        rotated = R_T7 != (1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0)
        return cls(R_T7, rotated, (t[3], t[7], t[11] + model.D_W7))


def narrow_limits(q_lo: Sequence[float], q_hi: Sequence[float]) -> bool:
    """All limits within [-pi, pi]: every angle has one in-limit representative, no 2*pi
    choice to make."""
    return all(lo >= -math.pi and hi <= math.pi for lo, hi in zip(q_lo, q_hi, strict=True))


class IKSetup(Protocol):
    """What a solve reads of its solver besides the target (`ik.SewIK` has these)."""

    sew: SewParams
    tool: ToolFrame
    q_lo: tuple[float, ...]
    q_hi: tuple[float, ...]
    weights: tuple[float, ...]
    narrow: bool


class IKStatus(IntEnum):
    """Outcome of a solve; the UI shows `reason(status)`."""

    OK = 0
    OUT_OF_REACH = 1
    SEW_SINGULAR = 2
    JOINT_LIMIT = 3
    JUMP_TOO_LARGE = 4
    FK_CHECK_FAILED = 5
    LOCK_CHECK_FAILED = 6
    NO_SOLUTION_IN_LIMITS = 3  # alias of JOINT_LIMIT (docs/specs/sew_ik.md's name)


REASONS = {
    IKStatus.OK: "ok",
    IKStatus.OUT_OF_REACH: "out of reach (shoulder-to-wrist distance outside [0.02, 0.82] m)",
    IKStatus.SEW_SINGULAR: "SEW singular (wrist centre on the SEW pole)",
    IKStatus.JOINT_LIMIT: "joint limit (no branch within limits)",
    IKStatus.JUMP_TOO_LARGE: "jump too large (nearest branch too far from the current q)",
    IKStatus.FK_CHECK_FAILED: "FK check failed (solution does not reproduce the target)",
    IKStatus.LOCK_CHECK_FAILED: "lock check failed (relative pose off the locked one)",
}


def reason(status: IKStatus) -> str:
    return REASONS[IKStatus(status)]


@dataclass(frozen=True)
class IKSolutions:
    """All 8 branches. Q (8, 7) rad wrapped to [-pi, pi]; feasible (8,) within joint limits.

    When status is not OK, Q is all zeros and feasible all False (never NaN).
    """

    status: IKStatus
    Q: np.ndarray
    feasible: np.ndarray

    @property
    def ok(self) -> bool:
        return self.status == IKStatus.OK


class IKResult(NamedTuple):
    """One chosen solution. On failure q is q_ref (hold) and branch is -1.

    A NamedTuple (immutable, cheap to build on the per-tick path).
    """

    status: IKStatus
    q: np.ndarray
    branch: int = -1

    @property
    def ok(self) -> bool:
        return self.status == IKStatus.OK

    @property
    def reason(self) -> str:
        return reason(self.status)


@dataclass(frozen=True)
class IKBatch:
    """Batch result: status (N,) int8 IKStatus codes; q (N, 7) nearest feasible branch
    (q_ref, or zeros without q_ref, where status != OK); branch (N,) (-1 where not OK).

    Q (N, 8, 7) and feasible (N, 8) are built on first access (the nearest choice does not
    need them). With limits wider than +-pi, Q holds the representatives nearest q_ref.
    """

    status: np.ndarray
    q: np.ndarray
    branch: np.ndarray
    _values: tuple = field(repr=False)

    @cached_property
    def Q(self) -> np.ndarray:
        V, _, bad = self._values
        n = V[0].shape[0]
        Q = np.empty((n, 8, 7))
        for b in range(8):
            for j in range(7):
                Q[:, b, j] = V[2 * j + BRANCH_BITS[b, j]]
        Q[bad] = 0.0
        return Q

    @cached_property
    def feasible(self) -> np.ndarray:
        _, K, bad = self._values
        n = K[0].shape[0]
        F = np.ones((n, 8), dtype=bool)
        for b in range(8):
            for j in range(7):
                F[:, b] &= np.isfinite(K[2 * j + BRANCH_BITS[b, j]])
        F[bad] = False
        return F
