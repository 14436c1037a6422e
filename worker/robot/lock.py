"""Transform locking: the subordinate keeps the locked relative pose X_CS (docs/specs/sew_ik.md §7).

engage(q14) latches X_CS = X_WGc^-1 X_WGs once, from the *commanded* configuration, and the
subordinate's psi. Each step solves the control arm for the operator's target, derives the
subordinate target from the control arm's *solved* pose (X_WGs = X_WGc(q_c') X_CS), solves it
with the subordinate's own psi and checks the achieved relative pose against the latch.

Failure policy (sew_ik.md §7.3): by default any failure holds both arms, so the commanded relative
pose stays exact to round-off at every tick. policy="hold_subordinate" matches the paper's
wording (the control arm keeps moving, the subordinate holds) and breaks the lock while held.

Re-entry (sew_ik.md §7.4): after a hold, the commanded control pose (and both psi values) walk from
the held pose toward the operator's target by at most v_max*dt, w_max*dt and psi_rate*dt per
step, solving both arms at each intermediate pose. Never interpolate joints while locked.

All per-tick work is on plain floats (fastse3); a step costs tens of microseconds.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import NamedTuple

import numpy as np

from worker.robot import fastse3, model
from worker.robot.fastse3 import T12
from worker.robot.ik import IKStatus, SewIK, reason
from worker.robot.sew import psi_from_points

POLICIES = ("hold_both", "hold_subordinate")
MAX_STEP = 0.3  # rad per 100 Hz tick: larger IK jumps are refused (branch flips)


@dataclass(frozen=True)
class LockConfig:
    """Tolerances, guards and re-entry rates. Angles rad, lengths m, times s."""

    pos_tol: float = 1e-10  # achieved relative position vs the latch
    rot_tol: float = 1e-9  # achieved relative rotation vs the latch
    max_step: float = MAX_STEP  # per-joint jump guard per step (sew_ik.md §6.3)
    policy: str = "hold_both"
    dt: float = 0.01  # step period used by the re-entry rate limit
    v_max: float = 0.25  # re-entry translation rate
    w_max: float = 1.0  # re-entry rotation rate
    psi_rate: float = 1.0  # re-entry rate of psi_c and psi_s
    always_rate_limit: bool = False  # rate-limit every step, not only after a hold

    def __post_init__(self) -> None:
        if self.policy not in POLICIES:
            raise ValueError(f"policy: must be one of {POLICIES}, got {self.policy!r}")
        for name in ("pos_tol", "rot_tol", "max_step", "dt", "v_max", "w_max", "psi_rate"):
            v = getattr(self, name)
            if not (isinstance(v, int | float) and math.isfinite(v) and v > 0):
                raise ValueError(f"{name}: must be a positive finite number, got {v!r}")


class LockStep(NamedTuple):
    """Result of one locked step. q14 is the new commanded configuration (the held one when
    held). status is OK or the failing solve's IKStatus; arm names the failing arm."""

    status: IKStatus
    q14: np.ndarray
    reason: str
    arm: str | None = None  # "control" / "subordinate" when held
    lock_error: tuple[float, float] = (0.0, 0.0)  # commanded relative pose vs latch (m, rad)
    rate_limited: bool = False  # the command was a rate-limited intermediate pose
    psi_s: float = math.nan

    @property
    def ok(self) -> bool:
        return self.status == IKStatus.OK

    @property
    def held(self) -> bool:
        return self.status != IKStatus.OK


class TransformLock:
    """Transform lock for a bimanual pair; control_arm is model.LEFT or model.RIGHT."""

    def __init__(
        self,
        control_arm: int,
        config: LockConfig | None = None,
        ik_left: SewIK | None = None,
        ik_right: SewIK | None = None,
        X_WL: np.ndarray = model.X_WL0,
        X_WR: np.ndarray = model.X_WR0,
    ) -> None:
        if control_arm not in (model.LEFT, model.RIGHT):
            raise ValueError(f"control_arm: must be LEFT (0) or RIGHT (1), got {control_arm!r}")
        self.config = config or LockConfig()
        self._iks = (ik_left or SewIK(), ik_right or SewIK())
        self._T_WB = (fastse3.transform_arg(X_WL, "X_WL"), fastse3.transform_arg(X_WR, "X_WR"))
        self._set_control(control_arm)
        self._engaged = False
        self._T_CS: T12 = fastse3.IDENTITY
        self._q_c: tuple[float, ...] = ()
        self._q_s: tuple[float, ...] = ()
        self._psi_c = 0.0
        self._psi_s = 0.0
        self._T_WC: T12 = fastse3.IDENTITY  # last accepted control pose (solved)
        self._recovering = False

    # ------------------------------------------------------------------ engage / release
    @property
    def engaged(self) -> bool:
        return self._engaged

    @property
    def X_CS(self) -> np.ndarray:
        """Latched pose of the subordinate tool frame in the control tool frame."""
        return fastse3.to_matrix(self._T_CS)

    @property
    def psi_s(self) -> float:
        return self._psi_s

    def _split(self, q14: tuple[float, ...]) -> tuple[tuple[float, ...], tuple[float, ...]]:
        if self.control_arm == model.LEFT:
            return q14[:7], q14[7:]
        return q14[7:], q14[:7]

    def _join(self, q_c: tuple[float, ...], q_s: tuple[float, ...]) -> np.ndarray:
        return np.array(q_c + q_s if self.control_arm == model.LEFT else q_s + q_c)

    def engage(self, q14: object) -> None:
        """Latch X_CS and psi_s from the commanded configuration q14 (never from measurements)."""
        q = fastse3.vector_arg(q14, 14, "q14")
        q_c, q_s = self._split(q)
        for arm_q, ik, name in ((q_c, self._ik_c, "control"), (q_s, self._ik_s, "subordinate")):
            if any(not (lo <= a <= hi) for a, lo, hi in zip(arm_q, ik.q_lo, ik.q_hi, strict=True)):
                raise ValueError(f"q14: {name} arm outside joint limits")
        psi_c = self._arm_psi(self._ik_c, q_c)
        psi_s = self._arm_psi(self._ik_s, q_s)
        if math.isnan(psi_s):  # psi_c comes from the operator; only the latched psi_s matters
            raise ValueError("q14: subordinate psi undefined (straight elbow); cannot lock here")
        T_WC = fastse3.compose(self._T_WBc, self._ik_c.fk_floats(q_c))
        T_WS = fastse3.compose(self._T_WBs, self._ik_s.fk_floats(q_s))
        self._T_CS = fastse3.inv_compose(T_WC, T_WS)
        self._q_c, self._q_s = q_c, q_s
        self._psi_c, self._psi_s = psi_c, psi_s
        self._T_WC = T_WC
        self._recovering = False
        self._engaged = True

    def lock(self, control_arm: int, q14: object) -> None:
        """Choose the control arm, then engage (the issue's `lock(control_arm, q)`)."""
        if control_arm not in (model.LEFT, model.RIGHT):
            raise ValueError(f"control_arm: must be LEFT (0) or RIGHT (1), got {control_arm!r}")
        self._set_control(control_arm)
        self.engage(q14)

    def _set_control(self, control_arm: int) -> None:
        self._engaged = False
        self.control_arm = control_arm
        c, s = control_arm, 1 - control_arm
        self._ik_c, self._ik_s = self._iks[c], self._iks[s]
        self._T_WBc, self._T_WBs = self._T_WB[c], self._T_WB[s]

    def release(self) -> None:
        self._engaged = False

    unlock = release

    @staticmethod
    def _arm_psi(ik: SewIK, q: tuple[float, ...]) -> float:
        from worker.robot.kinematics import fk_chain

        f = fk_chain(q)
        return psi_from_points((0.0, 0.0, model.D_BS), f[12:15], f[15:18], ik.sew)

    # ------------------------------------------------------------------ per tick
    def step(
        self,
        X_WGc_target: object,
        psi_c: float,
        psi_s: float | None = None,
        q14_current: object | None = None,
    ) -> LockStep:
        """One locked step toward the operator's control target (world frame).

        psi_s=None keeps the latched subordinate psi; a value moves the subordinate's elbow
        (kept once accepted). q14_current, if given, replaces the internal last commanded
        configuration as the nearest-branch reference (pass the commanded, not measured, q).
        """
        if not self._engaged:
            raise RuntimeError("step() called while the lock is not engaged; call engage(q14)")
        T_tgt = fastse3.transform_arg(X_WGc_target, "X_WGc_target")
        pc = fastse3.scalar_arg(psi_c, "psi_c")
        ps = self._psi_s if psi_s is None else fastse3.scalar_arg(psi_s, "psi_s")
        if q14_current is not None:
            q_c, q_s = self._split(fastse3.vector_arg(q14_current, 14, "q14_current"))
            if q_c != self._q_c:
                self._T_WC = fastse3.compose(self._T_WBc, self._ik_c.fk_floats(q_c))
            self._q_c, self._q_s = q_c, q_s
        cfg = self.config
        limited = False
        if self._recovering or cfg.always_rate_limit:
            T_tgt, limited = fastse3.rate_limit(
                self._T_WC, T_tgt, cfg.v_max * cfg.dt, cfg.w_max * cfg.dt
            )
            dpsi = cfg.psi_rate * cfg.dt
            pc, lc = _step_angle(self._psi_c, pc, dpsi)
            ps, ls = _step_angle(self._psi_s, ps, dpsi)
            limited = limited or lc or ls
        ms = cfg.max_step
        # 1. control arm
        T_BC = fastse3.inv_compose(self._T_WBc, T_tgt)
        st, q_c, _, T_BC_fk = self._ik_c.nearest_floats(T_BC, pc, self._q_c, ms, True)
        if st:
            return self._hold(st, "control", limited)
        # 2. subordinate target from the solved control pose
        T_WC = fastse3.compose(self._T_WBc, T_BC_fk)
        T_BS = fastse3.inv_compose(self._T_WBs, fastse3.compose(T_WC, self._T_CS))
        st, q_s, _, T_BS_fk = self._ik_s.nearest_floats(T_BS, ps, self._q_s, ms, True)
        if st:
            if cfg.policy == "hold_subordinate":  # paper wording: the lock breaks meanwhile
                self._accept_control(q_c, T_WC, pc)
            return self._hold(st, "subordinate", limited)
        # 3. achieved relative pose vs the latch
        T_WS = fastse3.compose(self._T_WBs, T_BS_fk)
        e_p, e_r = fastse3.pose_error(self._T_CS, fastse3.inv_compose(T_WC, T_WS))
        if not (e_p <= cfg.pos_tol and e_r <= cfg.rot_tol):
            return self._hold(IKStatus.LOCK_CHECK_FAILED, "subordinate", limited)
        # 4. accept
        self._accept_control(q_c, T_WC, pc)
        self._q_s, self._psi_s = q_s, ps
        if self._recovering and not limited:
            self._recovering = False
        return LockStep(
            IKStatus.OK, self._join(q_c, q_s), "ok", None, (e_p, e_r), limited, self._psi_s
        )

    def _accept_control(self, q_c: tuple[float, ...], T_WC: T12, psi_c: float) -> None:
        self._q_c, self._T_WC, self._psi_c = q_c, T_WC, psi_c

    def _hold(self, st: IKStatus, arm: str, limited: bool) -> LockStep:
        self._recovering = True
        err = self.lock_error()  # of the held (commanded) configuration
        return LockStep(
            IKStatus(st), self._join(self._q_c, self._q_s), f"held: {arm} arm {reason(st)}",
            arm, err, limited, self._psi_s,
        )  # fmt: skip

    def lock_error(self, q14: object | None = None) -> tuple[float, float]:
        """(m, rad) deviation of the relative pose at q14 (default: commanded) from the latch."""
        if q14 is None:
            q_c, q_s = self._q_c, self._q_s
        else:
            q_c, q_s = self._split(fastse3.vector_arg(q14, 14, "q14"))
        T_WC = fastse3.compose(self._T_WBc, self._ik_c.fk_floats(q_c))
        T_WS = fastse3.compose(self._T_WBs, self._ik_s.fk_floats(q_s))
        return fastse3.pose_error(self._T_CS, fastse3.inv_compose(T_WC, T_WS))

    @property
    def q14(self) -> np.ndarray:
        """Last commanded (accepted or held) configuration."""
        return self._join(self._q_c, self._q_s)


def _step_angle(a: float, b: float, max_d: float) -> tuple[float, bool]:
    """Move angle a toward b (shortest way) by at most max_d; (new angle, clamped?)."""
    d = math.remainder(b - a, 2.0 * math.pi)
    if not abs(d) > max_d:  # also when a is nan (undefined at engage)
        return b, False
    return math.remainder(a + math.copysign(max_d, d), 2.0 * math.pi), True
