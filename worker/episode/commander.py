"""The commander: operator intent -> joint command, one tick at a time.

Unlocked, each arm solves `SewIK` (nearest branch, jump guard `MAX_STEP`) for its target and
psi; a failed solve holds that arm at its last command. Locked, `TransformLock.step` solves the
control arm and derives the subordinate, so the *commanded* relative pose stays at the latch to
round-off; a failure holds both arms. The lock engages and releases on the intent's flag,
latched from the command (never from measurements); an engage the lock refuses (psi undefined,
outside limits) leaves the arms unlocked and says why. Joint intents pass through unchanged.

The commander is stateful: the command and the lock carry over from one source to the next
(the demonstrator's phases), and the result of every tick says what failed, for the recorder's
accounting and the GUI's status.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from control.vocab import LEFT, RIGHT
from worker.episode.intent import AnyIntent, Intent, JointIntent, Target
from worker.episode.stream import TeleopStream
from worker.robot import fastse3, model
from worker.robot.geometry import inverse
from worker.robot.ik import IKStatus, SewIK
from worker.robot.kinematics import X_LR
from worker.robot.lock import MAX_STEP, LockConfig, LockStep, TransformLock

ARMS = (LEFT, RIGHT)
ARM_SLICE = (slice(0, 7), slice(7, 14))
ENGAGED, RELEASED, REFUSED = "engaged", "released", "refused"
_FREE_OK = (IKStatus.OK, IKStatus.OK)
ELBOW_ARC_STEP = math.radians(2.0)  # sampling of an elbow walk's arc for the band check


@dataclass(frozen=True)
class CommandResult:
    """One tick's command. q (14,) is a fresh array (the held configuration where a solve
    failed); arm_status: the unlocked solves (OK while locked or for joint intents);
    lock_step: the locked step (None unlocked); latch: X_LR latched at engage (None unlocked);
    event: ENGAGED / RELEASED / REFUSED this tick, with `refusal` saying why."""

    q: np.ndarray
    grip: np.ndarray
    locked: bool
    control_arm: int
    latch: np.ndarray | None = None
    event: str | None = None
    refusal: str = ""
    arm_status: tuple[IKStatus, IKStatus] = _FREE_OK
    lock_step: LockStep | None = None

    @property
    def command(self) -> np.ndarray:
        """The robot command (16,): joints then grippers."""
        return np.concatenate([self.q, self.grip])

    def failures(self) -> list[tuple[str, IKStatus]]:
        """(where, status) of each failed solve: "L" / "R" unlocked, "lock" locked."""
        if self.lock_step is not None:
            return [] if self.lock_step.ok else [("lock", self.lock_step.status)]
        return [("LR"[a], st) for a, st in zip(ARMS, self.arm_status, strict=True) if st]


class Commander:
    def __init__(self, q14: np.ndarray, tick_s: float, max_step: float = MAX_STEP) -> None:
        self.ik = (SewIK(), SewIK())
        self.q = np.array(q14[:14], dtype=float)
        self.tick_s = tick_s
        self.max_step = max_step
        self.lock: TransformLock | None = None
        self.latch: np.ndarray | None = None  # X_LR of the command at engage
        self._X_BW = tuple(inverse(X) for X in model.X_WB)
        self._T_WB = tuple(fastse3.from_matrix(np.asarray(X)) for X in model.X_WB)

    @property
    def locked(self) -> bool:
        return self.lock is not None

    @property
    def control_arm(self) -> int | None:
        return None if self.lock is None else self.lock.control_arm

    # ------------------------------------------------------------------ per arm
    def base_target(self, arm: int, X_WG: Target) -> tuple[float, ...]:
        """X_BG of `arm` as a 12-tuple. Matrices convert by matrix product, 12-tuples by
        fastse3, each in its own arithmetic (recorded episodes stay bit-identical)."""
        if isinstance(X_WG, np.ndarray):
            return fastse3.transform_arg(self._X_BW[arm] @ X_WG, "X_BG")
        return fastse3.inv_compose(self._T_WB[arm], X_WG)

    def solve_arm(
        self, arm: int, X_WG: Target, psi: float, q_ref: np.ndarray
    ) -> tuple[IKStatus, tuple[float, ...]]:
        """Nearest IK branch of one arm to q_ref (7,) within the jump guard; q is () on failure."""
        T_BG = self.base_target(arm, X_WG)
        st, q, _, _ = self.ik[arm].nearest_floats(
            T_BG, float(psi), tuple(q_ref.tolist()), self.max_step
        )
        return st, q

    def elbow_direction(self, arm: int, X_WG: Target, psi_from: float, psi_to: float) -> float:
        """Which way round (+1 or -1) `arm`'s elbow should walk from psi_from to psi_to with the
        gripper at X_WG: the short way, unless some elbow angle on it has no IK solution within
        the joint limits (the band the arm cannot reach at this pose) while every one on the
        long way has. A target inside the band, or a band on both ways, keeps the short way
        (the arm then holds at the band's edge, as before)."""
        d = math.remainder(psi_to - psi_from, 2.0 * math.pi)
        short = 1.0 if d >= 0.0 else -1.0
        if not (math.isfinite(psi_from) and math.isfinite(psi_to)) or d == 0.0:
            return short
        X_BT = fastse3.to_matrix(self.base_target(arm, X_WG))

        def reachable(length: float, sign: float) -> bool:
            n = max(2, math.ceil(abs(length) / ELBOW_ARC_STEP) + 1)
            psi = psi_from + sign * np.linspace(0.0, abs(length), n)
            res = self.ik[arm].ik_batch(np.broadcast_to(X_BT, (n, 4, 4)), psi, validate=False)
            return bool(np.all(res.status == IKStatus.OK))

        if reachable(d, short):
            return short
        return -short if reachable(2.0 * math.pi - abs(d), -short) else short

    def dry_run(self, stream: TeleopStream) -> int:
        """Failed unlocked solves if `stream` were commanded from now (planning check: no
        lock, no physics, no state change)."""
        q = self.q.copy()
        fails = 0
        for k in range(len(stream)):
            for a in ARMS:
                st, qa = self.solve_arm(a, stream.X_WG[k, a], stream.psi[k, a], q[ARM_SLICE[a]])
                if st == IKStatus.OK:
                    q[ARM_SLICE[a]] = qa
                else:
                    fails += 1
        return fails

    # ------------------------------------------------------------------ per tick
    def command(self, intent: AnyIntent) -> CommandResult:
        grip = np.asarray(intent.grip, dtype=float)
        if isinstance(intent, JointIntent):
            if self.lock is not None:
                raise RuntimeError("a joint intent while the transform lock is engaged")
            self.q = np.array(intent.q, dtype=float)
            return CommandResult(self.q, grip, False, LEFT)
        event, refusal = self._transition(intent)
        if self.lock is None:
            status = self._solve_free(intent)
            return CommandResult(self.q, grip, False, intent.control_arm, None, event, refusal,
                                 status)  # fmt: skip
        step = self._solve_locked(intent)
        return CommandResult(self.q, grip, True, self.lock.control_arm, self.latch, event,
                             refusal, _FREE_OK, step)  # fmt: skip

    def _transition(self, intent: Intent) -> tuple[str | None, str]:
        if intent.lock and self.lock is None:
            lock = TransformLock(
                intent.control_arm, LockConfig(max_step=self.max_step, dt=self.tick_s),
                self.ik[LEFT], self.ik[RIGHT],
            )  # fmt: skip
            try:
                lock.engage(self.q)
            except ValueError as err:  # psi undefined or outside limits: refuse the lock
                return REFUSED, f"lock refused: {err}"
            self.lock, self.latch = lock, X_LR(self.q)
            return ENGAGED, ""
        if not intent.lock and self.lock is not None:
            self.lock.release()
            self.lock, self.latch = None, None
            return RELEASED, ""
        return None, ""

    def _solve_free(self, intent: Intent) -> tuple[IKStatus, IKStatus]:
        q = self.q.copy()
        status = []
        for a in ARMS:
            st, qa = self.solve_arm(a, intent.X_WG[a], intent.psi[a], q[ARM_SLICE[a]])
            if st == IKStatus.OK:
                q[ARM_SLICE[a]] = qa
            status.append(st)
        self.q = q
        return status[LEFT], status[RIGHT]

    def _solve_locked(self, intent: Intent) -> LockStep:
        c = self.lock.control_arm
        X = intent.X_WG[c]
        X_c = X if isinstance(X, np.ndarray) else fastse3.to_matrix(X)
        st = self.lock.step(X_c, float(intent.psi[c]), float(intent.psi[1 - c]), self.q)
        self.q = np.array(st.q14, dtype=float)
        return st
