"""Live teleop source: the operator's intent, written from any thread, as rate-limited references.

The operator (the browser GUI today, a hardware device next) sets a target pose X_WG and an
elbow angle psi per arm, the grippers, and the lock with its control arm. Each tick the
commanded references walk toward that intent at bounded rates (so a big gizmo jump or a slider
throw never exceeds the IK's per-tick jump guard). After the command the references follow
what was commanded: a held arm restarts from its held pose and elbow, so it resumes once the
target is reachable again; while locked the subordinate's reference (and intent) is its
commanded pose, which is what its gizmo shows.
"""

from __future__ import annotations

import math
import threading
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from control.vocab import ARM_NAMES, LEFT, RIGHT
from worker.episode.commander import ARM_SLICE, ARMS, REFUSED, CommandResult
from worker.episode.intent import Intent
from worker.episode.sources import IntentSource, TickContext
from worker.robot import fastse3
from worker.robot.fastse3 import T12
from worker.robot.ik import reason
from worker.robot.kinematics import fk_world
from worker.robot.sew import psi as psi_of


@dataclass(frozen=True)
class RateLimits:
    v_max: float = 0.5  # m/s: how fast the commanded target follows the gizmo
    w_max: float = 2.0  # rad/s
    psi_rate: float = 1.0  # rad/s: how fast the commanded elbow angle follows the slider


@dataclass
class OperatorIntent:
    """What the operator asks for: targets T_WG (12-tuples), psi, grips, lock, control arm."""

    T_WG: list[T12]
    psi: list[float]
    grip: list[float]
    lock: bool = False
    control_arm: int = LEFT

    def copy(self) -> OperatorIntent:
        return OperatorIntent(list(self.T_WG), list(self.psi), list(self.grip), self.lock,
                              self.control_arm)  # fmt: skip


ElbowDirection = Callable[[int, T12, float, float], float]
"""(arm, X_WG, psi_from, psi_to) -> +1 or -1: the way round an elbow walk goes
(`Commander.elbow_direction`)."""


def _step_angle(a: float, b: float, max_d: float, direction: float = 0.0) -> float:
    """Move a toward b by at most max_d: the short way, or the way `direction` (+1 / -1) says."""
    d = math.remainder(b - a, 2 * math.pi)
    if direction * d < 0.0:
        d += math.copysign(2 * math.pi, direction)
    return b if abs(d) <= max_d else a + math.copysign(max_d, d)


class LiveSource(IntentSource):
    """The setters are thread-safe; `next` / `applied` run on the loop's thread."""

    def __init__(
        self,
        q14: np.ndarray,
        tick_s: float,
        limits: RateLimits | None = None,
        elbow_direction: ElbowDirection | None = None,
    ) -> None:
        """`elbow_direction` picks the way round for each new elbow request (the long way when
        the short one crosses the arm's unreachable band); None: always the short way."""
        self.tick_s = tick_s
        self.limits = limits or RateLimits()
        self._elbow_direction = elbow_direction
        self._psi_dir = [0.0, 0.0]  # per arm: the way round to the current elbow request
        self._mutex = threading.Lock()
        Xl, Xr = fk_world(q14)
        self._ref = [fastse3.from_matrix(Xl), fastse3.from_matrix(Xr)]
        self._psi_ref = [float(psi_of(q14[ARM_SLICE[a]])) for a in ARMS]
        self._intent = OperatorIntent(list(self._ref), list(self._psi_ref), [0.0, 0.0])
        self.held = ["", ""]  # per arm: "" or "held: <arm> arm <why>"
        self.notice = ""  # why the last lock request was refused (until the next request)
        self.lock_error = (0.0, 0.0)  # the lock's commanded relative pose vs its latch (m, rad)

    # ------------------------------------------------------------------ operator side
    def set_target(self, arm: int, T_WG: T12) -> bool:
        """Ignored (False) for the subordinate while the lock is requested."""
        with self._mutex:
            if self._intent.lock and arm != self._intent.control_arm:
                return False
            self._intent.T_WG[arm] = T_WG
        return True

    def set_psi(self, arm: int, psi: float) -> None:
        way = 0.0
        if self._elbow_direction is not None:  # from the references the loop last set
            way = self._elbow_direction(arm, self._ref[arm], self._psi_ref[arm], psi)
        with self._mutex:
            self._intent.psi[arm] = psi
            self._psi_dir[arm] = way

    def set_grip(self, arm: int, value: float) -> None:
        with self._mutex:
            self._intent.grip[arm] = min(1.0, max(0.0, float(value)))

    def open_grippers(self) -> None:
        with self._mutex:
            self._intent.grip = [0.0, 0.0]

    def set_lock(self, on: bool, control_arm: int | None = None) -> None:
        """The control arm can only change while unlocked."""
        with self._mutex:
            if control_arm is not None and not self._intent.lock:
                self._intent.control_arm = int(control_arm)
            self._intent.lock = bool(on)
            self.notice = ""

    def intent(self) -> OperatorIntent:
        """A snapshot of the operator's intent."""
        with self._mutex:
            return self._intent.copy()

    def elbow(self, arm: int) -> float:
        """Commanded psi reference of `arm` (rad)."""
        return self._psi_ref[arm]

    # ------------------------------------------------------------------ loop side
    def next(self, ctx: TickContext) -> Intent:
        with self._mutex:
            it = self._intent.copy()
            ways = list(self._psi_dir)
        if not it.lock and ctx.locked:  # the lock releases this tick: the subordinate stays put
            self._follow_command(1 - ctx.control_arm, ctx.q)
        lim, dt = self.limits, self.tick_s
        for a in ARMS:
            self._ref[a], _ = fastse3.rate_limit(self._ref[a], it.T_WG[a], lim.v_max * dt,
                                                 lim.w_max * dt)  # fmt: skip
            self._psi_ref[a] = _step_angle(self._psi_ref[a], it.psi[a], lim.psi_rate * dt,
                                           ways[a])  # fmt: skip
        return Intent((self._ref[LEFT], self._ref[RIGHT]), tuple(self._psi_ref), tuple(it.grip),
                      it.lock, it.control_arm)  # fmt: skip

    def applied(self, intent: Intent, result: CommandResult) -> Intent:
        if result.event == REFUSED:
            with self._mutex:
                self._intent.lock = False
            self.notice = result.refusal
        q = result.q
        self.held = ["", ""]
        st = result.lock_step
        if st is not None:
            c, s = result.control_arm, 1 - result.control_arm
            self._follow_command(s, q)
            self.lock_error = tuple(st.lock_error)
            if not st.ok:
                who = c if st.arm == "control" else s
                self.held[who] = f"held: {ARM_NAMES[who]} arm {reason(st.status)} (locked)"
                self._restart_from_command(c, q)
                self._psi_ref[s] = float(st.psi_s)
        else:
            self.lock_error = (0.0, 0.0)
            for a in ARMS:
                if result.arm_status[a]:
                    self.held[a] = f"held: {ARM_NAMES[a]} arm {reason(result.arm_status[a])}"
                    self._restart_from_command(a, q)
        return Intent((self._ref[LEFT], self._ref[RIGHT]), tuple(self._psi_ref), intent.grip,
                      result.locked, result.control_arm)  # fmt: skip

    def _follow_command(self, arm: int, q14: np.ndarray) -> None:
        """Reference and intent of `arm` := its commanded pose."""
        T = fastse3.from_matrix(fk_world(q14)[arm])
        self._ref[arm] = T
        with self._mutex:
            self._intent.T_WG[arm] = T

    def _restart_from_command(self, arm: int, q14: np.ndarray) -> None:
        """After a hold the reference restarts from the held pose and elbow."""
        self._ref[arm] = fastse3.from_matrix(fk_world(q14)[arm])
        self._psi_ref[arm] = float(psi_of(q14[ARM_SLICE[arm]]))
