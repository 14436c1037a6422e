"""Live teleoperation: the control API that the GUI handlers call, and the real-time loop.

The operator's intent (a target pose X_WG and an elbow angle psi per arm, grippers, the lock
and its control arm) is written by `set_*` from any thread. Each control tick (`step`, 100 Hz)
walks the commanded references toward the intent at bounded rates (so a big gizmo jump or a
slider throw never exceeds the IK's per-tick jump guard), solves SEW IK per arm, or the
TransformLock when locked (the subordinate follows the control arm's solved pose), and runs
the simulation for one tick with the joint command. An infeasible reference holds that arm
(both arms when locked) at its last valid configuration and is reported in `status()`; the
reference restarts from the held pose, so the arm resumes once the target is reachable again.

Everything that touches PyBullet runs on the loop thread: calls that need it (box reset,
recording start/stop) are queued to the loop when one is running, else run inline (tests).
"""

from __future__ import annotations

import math
import threading
import time
from collections import deque
from collections.abc import Callable
from concurrent.futures import Future
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from worker.demos.expert import Episode
from worker.robot import fastse3, model
from worker.robot.ik import IKStatus, SewIK, reason
from worker.robot.kinematics import X_LR, fk_world
from worker.robot.lock import LockConfig, TransformLock
from worker.robot.sew import psi as psi_of
from worker.sim.env import BimanualBoxEnv
from worker.sim.scene import BoxPose2D
from worker.teleop.recorder import EpisodeRecorder, TickRow

ARM_NAMES = ("left", "right")
MAX_STEP = 0.3  # rad per tick: the executor's jump guard
MAX_LAG = 0.1  # s behind schedule before the loop gives up catching up


@dataclass(frozen=True)
class SessionConfig:
    teleop_hz: float = 100.0
    policy_hz: float = 10.0
    v_max: float = 0.5  # m/s: how fast the commanded target follows the gizmo
    w_max: float = 2.0  # rad/s
    psi_rate: float = 1.0  # rad/s: how fast the commanded elbow angle follows the slider
    record_images: bool = False  # state-mode episodes; images can be re-rendered from states


@dataclass(frozen=True)
class SessionStatus:
    ok: bool
    text: str  # "ok" or "held: <arm> arm <why>"
    arms: tuple[str, str]
    locked: bool
    control_arm: int
    lock_error: tuple[float, float]  # commanded relative pose vs the latch (m, rad)
    recording: bool
    samples: int
    sim_time: float

    def line(self) -> str:
        lock = f"locked ({ARM_NAMES[self.control_arm]} controls)" if self.locked else "unlocked"
        err = f"{self.lock_error[0] * 1e3:.4f} mm {math.degrees(self.lock_error[1]):.4f} deg"
        rec = f"rec {self.samples}" if self.recording else "rec off"
        return f"{self.text} | {lock} | {err} | {rec}"


@dataclass
class _Intent:
    T_WG: list[tuple[float, ...]]
    psi: list[float]
    grip: list[float]
    lock: bool = False
    control_arm: int = model.LEFT


@dataclass
class LoopStats:
    """Per-iteration durations (s) of the real-time loop, newest last."""

    durations: deque = field(default_factory=lambda: deque(maxlen=20_000))
    ticks: int = 0
    late: int = 0  # ticks that started more than one period behind schedule
    resyncs: int = 0  # times the loop fell more than MAX_LAG behind and restarted its clock


def _step_angle(a: float, b: float, max_d: float) -> float:
    d = math.remainder(b - a, 2 * math.pi)
    return b if abs(d) <= max_d else a + math.copysign(max_d, d)


class TeleopSession:
    """One operator, one env. The public methods are the GUI's control API."""

    def __init__(self, env: BimanualBoxEnv, config: SessionConfig | None = None) -> None:
        self.env = env
        self.config = config or SessionConfig()
        self.dt = 1.0 / self.config.teleop_hz
        self.ik = (SewIK(), SewIK())
        self._T_WB = tuple(fastse3.from_matrix(np.asarray(X)) for X in model.X_WB)
        self._mutex = threading.Lock()
        self._pending: deque[tuple[Callable[[], Any], Future]] = deque()
        self._loop_thread: threading.Thread | None = None
        self.q = env.command[:14].copy()
        self.grip = np.zeros(2)
        self._sync_references()
        self.lock: TransformLock | None = None
        self.latch: np.ndarray | None = None
        self.recorder: EpisodeRecorder | None = None
        self._held = ["", ""]
        self._notice = ""  # why the last lock request was refused (until the next request)
        self._lock_err = (0.0, 0.0)
        self.last_input = time.monotonic()
        self.stats = LoopStats()

    def _sync_references(self) -> None:
        """References and intent := the current commanded configuration."""
        Xl, Xr = fk_world(self.q)
        self._ref = [fastse3.from_matrix(Xl), fastse3.from_matrix(Xr)]
        self._psi_ref = [float(psi_of(self.q[:7])), float(psi_of(self.q[7:]))]
        self._intent = _Intent(list(self._ref), list(self._psi_ref), [0.0, 0.0])

    # ------------------------------------------------------------------ control API
    def _touch(self) -> None:
        self.last_input = time.monotonic()

    def set_target(self, arm: int, X_WG: np.ndarray) -> bool:
        """Gripper target of `arm` (4x4 in W). Ignored (False) for the subordinate while locked."""
        T = fastse3.transform_arg(np.asarray(X_WG, dtype=float), "X_WG")
        with self._mutex:
            self._touch()
            if self._intent.lock and arm != self._intent.control_arm:
                return False
            self._intent.T_WG[arm] = T
        return True

    def set_psi(self, arm: int, psi: float) -> None:
        """Elbow (SEW) angle of `arm`, rad; works for both arms while locked."""
        with self._mutex:
            self._touch()
            self._intent.psi[arm] = fastse3.scalar_arg(psi, "psi")

    def set_grip(self, arm: int, value: float) -> None:
        """Gripper command in [0, 1] (0 open, 1 closed)."""
        with self._mutex:
            self._touch()
            self._intent.grip[arm] = min(1.0, max(0.0, float(value)))

    def set_lock(self, on: bool, control_arm: int | None = None) -> None:
        """Engage/release the transform lock at the next tick (latched from the command)."""
        with self._mutex:
            self._touch()
            if control_arm is not None and not self._intent.lock:
                self._intent.control_arm = int(control_arm)
            self._intent.lock = bool(on)
            self._notice = ""

    def reset_box(self, distribution: str = "train", seed: int | None = None,
                  box: BoxPose2D | None = None) -> BoxPose2D:  # fmt: skip
        """New box pose (sampled, or typed), arms kept where they are; not while recording."""
        self._touch()

        def do() -> BoxPose2D:
            if self.recorder is not None:
                raise RuntimeError("stop or discard the recording before resetting the box")
            self.env.reset(seed=seed, distribution=distribution, box=box, q14=self.q)
            self.grip[:] = 0.0
            with self._mutex:
                self._intent.grip = [0.0, 0.0]
            return self.env.box_start

        return self._call(do)

    def record_start(self) -> None:
        self._touch()

        def do() -> None:
            cfg = self.config
            self.recorder = EpisodeRecorder(self.env, cfg.policy_hz, cfg.teleop_hz,
                                            cfg.record_images)  # fmt: skip
            if self.lock is not None:
                self.recorder.lock_on()

        self._call(do)

    def record_stop(self) -> Episode:
        """Stop recording and return the episode (saving is the caller's business)."""
        self._touch()

        def do() -> Episode:
            if self.recorder is None:
                raise RuntimeError("not recording")
            rec, self.recorder = self.recorder, None
            return rec.finish()

        return self._call(do)

    def record_discard(self) -> None:
        self._touch()

        def do() -> None:
            self.recorder = None

        self._call(do)

    def status(self) -> SessionStatus:
        held = [h for h in self._held if h]
        rec = self.recorder
        return SessionStatus(
            ok=not held, text=held[0] if held else " · ".join(filter(None, ("ok", self._notice))),
            arms=(self._held[0] or "ok", self._held[1] or "ok"),
            locked=self.lock is not None,
            control_arm=self.lock.control_arm if self.lock else self._intent.control_arm,
            lock_error=self._lock_err, recording=rec is not None,
            samples=rec.n_samples if rec else 0, sim_time=self.env.time,
        )  # fmt: skip

    def commanded_pose(self, arm: int) -> np.ndarray:
        """X_WG of `arm` at the commanded configuration (what the subordinate gizmo shows)."""
        return fk_world(self.q)[arm]

    @property
    def lock_requested(self) -> bool:
        """The operator's lock toggle (the loop clears it when the lock cannot engage)."""
        return self._intent.lock

    def elbow(self, arm: int) -> float:
        """Commanded psi of `arm` (rad)."""
        return self._psi_ref[arm]

    def intent_pose(self, arm: int) -> np.ndarray:
        return fastse3.to_matrix(self._intent.T_WG[arm])

    # ------------------------------------------------------------------ loop-thread calls
    def _call(self, fn: Callable[[], Any]) -> Any:
        t = self._loop_thread
        if t is None or threading.current_thread() is t or not t.is_alive():
            return fn()
        fut: Future = Future()
        self._pending.append((fn, fut))
        return fut.result(timeout=30)

    def _drain(self) -> None:
        while self._pending:
            fn, fut = self._pending.popleft()
            try:
                fut.set_result(fn())
            except Exception as err:  # noqa: BLE001 - handed to the caller
                fut.set_exception(err)

    # ------------------------------------------------------------------ one tick
    def step(self) -> None:
        """One control tick: references, IK / lock, record, simulate for dt."""
        self._drain()
        cfg, dt = self.config, self.dt
        with self._mutex:
            it = _Intent(list(self._intent.T_WG), list(self._intent.psi), list(self._intent.grip),
                         self._intent.lock, self._intent.control_arm)  # fmt: skip
        rec = self.recorder
        if rec is not None:
            rec.before_tick(self.latch)
        self._lock_transition(it)
        for a in (0, 1):
            self._ref[a], _ = fastse3.rate_limit(self._ref[a], it.T_WG[a], cfg.v_max * dt,
                                                 cfg.w_max * dt)  # fmt: skip
            self._psi_ref[a] = _step_angle(self._psi_ref[a], it.psi[a], cfg.psi_rate * dt)
        held = self._solve_locked() if self.lock is not None else self._solve_free()
        self.grip[:] = it.grip
        if rec is not None:
            X = np.stack([fastse3.to_matrix(T) for T in self._ref])
            c = self.lock.control_arm if self.lock else it.control_arm
            row = TickRow(X, tuple(self._psi_ref), self.lock is not None, c, tuple(it.grip))
            rec.after_solve(self.q, row, held, self._lock_err if self.lock else None)
        self.env.apply(np.concatenate([self.q, self.grip]), dt)

    def _lock_transition(self, it: _Intent) -> None:
        if it.lock and self.lock is None:
            lock = TransformLock(it.control_arm, LockConfig(dt=self.dt), self.ik[0], self.ik[1])
            try:
                lock.engage(self.q)
            except ValueError as err:  # psi undefined or outside limits: refuse the lock
                with self._mutex:
                    self._intent.lock = False
                self._notice = f"lock refused: {err}"
                return
            self.lock, self.latch = lock, X_LR(self.q)
            if self.recorder is not None:
                self.recorder.lock_on()
        elif not it.lock and self.lock is not None:
            s = 1 - self.lock.control_arm
            self.lock.release()
            self.lock, self.latch = None, None
            self._lock_err = (0.0, 0.0)
            if self.recorder is not None:
                self.recorder.lock_off()
            T_s = fastse3.from_matrix(self.commanded_pose(s))  # the subordinate stays put
            self._ref[s] = T_s
            with self._mutex:
                self._intent.T_WG[s] = T_s

    def _solve_free(self) -> bool:
        held = False
        for a in (0, 1):
            sl = slice(7 * a, 7 * a + 7)
            q_ref = tuple(self.q[sl].tolist())
            T_BG = fastse3.inv_compose(self._T_WB[a], self._ref[a])
            st, q, _, _ = self.ik[a].nearest_floats(T_BG, self._psi_ref[a], q_ref, MAX_STEP)
            if st == IKStatus.OK:
                self.q[sl] = q
                self._held[a] = ""
            else:
                held = True
                self._held[a] = f"held: {ARM_NAMES[a]} arm {reason(st)}"
                self._restart_from_command(a)
        return held

    def _solve_locked(self) -> bool:
        lock = self.lock
        c, s = lock.control_arm, 1 - lock.control_arm
        st = lock.step(fastse3.to_matrix(self._ref[c]), self._psi_ref[c], self._psi_ref[s],
                       self.q)  # fmt: skip
        self.q = np.array(st.q14, dtype=float)
        T_s = fastse3.from_matrix(self.commanded_pose(s))
        self._ref[s] = T_s
        with self._mutex:
            self._intent.T_WG[s] = T_s
        self._lock_err = tuple(st.lock_error)
        if st.ok:
            self._held = ["", ""]
            return False
        who = c if st.arm == "control" else s
        self._held = ["", ""]
        self._held[who] = f"held: {ARM_NAMES[who]} arm {reason(st.status)} (locked)"
        self._restart_from_command(c)
        self._psi_ref[s] = float(lock.psi_s)
        return True

    def _restart_from_command(self, a: int) -> None:
        """After a hold the reference restarts from the held pose and elbow."""
        sl = slice(7 * a, 7 * a + 7)
        self._ref[a] = fastse3.from_matrix(self.commanded_pose(a))
        self._psi_ref[a] = float(psi_of(self.q[sl]))

    # ------------------------------------------------------------------ real-time loop
    def run(self, should_stop: Callable[[], bool], hooks: list[Callable[[], None]] = ()) -> None:
        """Tick at teleop_hz on wall-clock time until should_stop(); hooks run after each tick
        (scene mirror, cameras). A tick that ran long is caught up by running the next ones
        back to back, so simulated time keeps pace with wall time; beyond `MAX_LAG` behind
        (a stall) the schedule restarts from now instead of bursting."""
        self._loop_thread = threading.current_thread()
        self._touch()  # idle time counts from the start of the loop
        period = self.dt
        stats = self.stats
        nxt = time.perf_counter()
        try:
            while not should_stop():
                t0 = time.perf_counter()
                if t0 - nxt > period:
                    stats.late += 1
                    if t0 - nxt > MAX_LAG:
                        stats.resyncs += 1
                        nxt = t0
                self.step()
                for h in hooks:
                    h()
                t1 = time.perf_counter()
                stats.durations.append(t1 - t0)
                stats.ticks += 1
                nxt += period
                if nxt > t1:
                    time.sleep(nxt - t1)
        finally:
            self._loop_thread = None
            self._drain()
