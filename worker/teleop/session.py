"""Live teleoperation: the control API that the GUI handlers call, and the real-time thread.

The session drives any episode `Robot`: the simulated arms (`SimRobot`, built from an env) or
the real ones (`LcmRobot` / `IsolatedLcmRobot`), through the same loop, lock and recorder. On
the real arms a dead-man enable gates the commands (`SessionConfig.deadman_s`): the browser
refreshes it while the operator holds a button, and `deadman_s` after the last refresh the
loop stops commanding (the robot holds its last command) until the next refresh. A robot
error of the kinds given in `halt_on` (the connector's e-stop) halts the session: nothing is
commanded any more, the status says why, and the GUI stays up.

The operator's intent (a target pose X_WG and an elbow angle psi per arm, grippers, the lock
and its control arm) is written by `set_*` from any thread into a `LiveSource`. Each control
tick (`step`, 100 Hz) is one tick of the episode loop (worker.episode): rate-limited references
toward the intent, SEW IK per arm or the TransformLock when locked, the recorder when
recording, and the simulation for one tick. An infeasible reference holds that arm (both arms
when locked) at its last valid configuration and is reported in `status()`, which says what
the latest tick's solve did: a new gizmo target for a held arm is solved at the elbow the arm
holds (the elbow request it was held on is dropped), so a reachable one clears the hold.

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

from control.vocab import ARM_NAMES, OBS_BOX_POSE
from worker.data.episode import Episode
from worker.episode.commander import ARM_SLICE, ARMS, Commander
from worker.episode.live import LiveSource, OperatorIntent, RateLimits
from worker.episode.loop import EpisodeLoop
from worker.episode.recorder import Recorder
from worker.episode.robot import Robot, SimRobot
from worker.robot import fastse3
from worker.robot.geometry import quat_xyzw_yaw
from worker.robot.kinematics import fk_world
from worker.robot.sew import psi as psi_of
from worker.sim.env import BimanualBoxEnv
from worker.sim.scene import BoxPose2D

MAX_LAG = 0.1  # s behind schedule before the loop gives up catching up


@dataclass(frozen=True)
class SessionConfig:
    teleop_hz: float = 100.0
    policy_hz: float = 10.0
    v_max: float = 0.5  # m/s: how fast the commanded target follows the gizmo
    w_max: float = 2.0  # rad/s
    psi_rate: float = 1.0  # rad/s: how fast the commanded elbow angle follows the slider
    record_images: bool = False  # state-mode episodes; images can be re-rendered from states
    # Dead-man enable: commands only within this many s of the operator's last refresh
    # (None: no enable needed, the simulation's default; the real arms use 0.5 s).
    deadman_s: float | None = None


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
    sim_time: float  # the robot's clock (commanded time on the real arms)
    enabled: bool = True  # the dead-man enable is held (always True without one)
    halted: str = ""  # why the session stopped commanding for good (e-stop), or ""

    def line(self) -> str:
        lock = f"locked ({ARM_NAMES[self.control_arm]} controls)" if self.locked else "unlocked"
        err = f"{self.lock_error[0] * 1e3:.4f} mm {math.degrees(self.lock_error[1]):.4f} deg"
        rec = f"rec {self.samples}" if self.recording else "rec off"
        return f"{self.text} | {lock} | {err} | {rec}"


@dataclass
class LoopStats:
    """Per-iteration durations (s) of the real-time loop, newest last."""

    durations: deque = field(default_factory=lambda: deque(maxlen=20_000))
    ticks: int = 0
    late: int = 0  # ticks that started more than one period behind schedule
    resyncs: int = 0  # times the loop fell more than MAX_LAG behind and restarted its clock


def teleop_attrs(rec: Recorder) -> dict:
    """A teleop recording's own episode attributes (the recorder adds the rest); the box start
    is None where nothing observes the box (the real arms without a pose estimate)."""
    box = rec.first_observation().get(OBS_BOX_POSE)
    start = None
    if box is not None:
        start = {"x": float(box[0]), "y": float(box[1]), "theta": quat_xyzw_yaw(box[3:])}
    return {
        "seed": None,
        "distribution": "teleop",
        "box_start": start,
        "pushed": False,
        "source": "teleop",
    }


class TeleopSession:
    """One operator, one robot. The public methods are the GUI's control API.

    robot: an env (the simulated arms, wrapped in a `SimRobot`) or any `Robot`; box resets need
    the simulation. halt_on: robot exceptions that halt the session instead of ending the loop.
    mark: called on the loop thread when a recording starts and stops; what it returns goes
    into the episode's attrs as `marks` (the real arms: the LCM utime window of the episode).
    clock: the dead-man's clock (monotonic s; tests pass their own).
    """

    def __init__(
        self,
        robot: BimanualBoxEnv | Robot,
        config: SessionConfig | None = None,
        halt_on: tuple[type[BaseException], ...] = (),
        mark: Callable[[], dict] | None = None,
        clock: Callable[[], float] = time.monotonic,
    ) -> None:
        if isinstance(robot, BimanualBoxEnv):
            robot = SimRobot(robot)
        self.robot = robot
        self.env: BimanualBoxEnv | None = robot.env if isinstance(robot, SimRobot) else None
        self.config = cfg = config or SessionConfig()
        self.dt = 1.0 / cfg.teleop_hz
        self.halt_on = halt_on
        self.mark = mark
        self.clock = clock
        self._marks: dict[str, dict] = {}
        self._enabled_until = -math.inf
        self.halted = ""
        self.holds = 0  # ticks not commanded because the dead-man enable had lapsed
        self.elbow_resets = [0, 0]  # per arm: elbow requests dropped by a new target (the GUI
        # moves the slider back to the held elbow when this changes)
        self.commander = Commander(robot.command[:14], self.dt)
        self.source = LiveSource(self.commander.q, self.dt,
                                 RateLimits(cfg.v_max, cfg.w_max, cfg.psi_rate),
                                 self.commander.elbow_direction)  # fmt: skip
        self.loop = EpisodeLoop(self.robot, self.commander, self.dt)
        self._pending: deque[tuple[Callable[[], Any], Future]] = deque()
        self._loop_thread: threading.Thread | None = None
        self.last_input = time.monotonic()
        self.stats = LoopStats()

    @property
    def q(self) -> np.ndarray:
        """The joint command in force (14,)."""
        return self.commander.q

    # ------------------------------------------------------------------ control API
    def _touch(self) -> None:
        self.last_input = time.monotonic()

    def enable(self) -> None:
        """The dead-man refresh: commands flow for `deadman_s` from now."""
        if self.config.deadman_s is not None:
            self._enabled_until = self.clock() + self.config.deadman_s
        self._touch()

    def release(self) -> None:
        """Let go of the dead-man enable at once."""
        self._enabled_until = -math.inf

    @property
    def enabled(self) -> bool:
        """Commands may be sent now (always without a dead-man)."""
        return self.config.deadman_s is None or self.clock() < self._enabled_until

    def halt(self, reason: str) -> None:
        """Stop commanding for the rest of the session (the robot's e-stop)."""
        if not self.halted:
            self.halted = reason

    def set_target(self, arm: int, X_WG: np.ndarray) -> bool:
        """Gripper target of `arm` (4x4 in W). Ignored (False) for the subordinate while locked.

        A new target for a held arm (either arm while locked: a hold holds both) drops the
        elbow request it was held on: the target is solved at the elbow the arm holds, so a
        reachable target clears the hold instead of failing again on a stale psi."""
        T = fastse3.transform_arg(np.asarray(X_WG, dtype=float), "X_WG")
        self._touch()
        if not self.source.set_target(arm, T):
            return False
        held = self.source.held
        for a in ARMS if self.commander.locked else (arm,):
            if held[a] or (self.commander.locked and any(held)):
                self._drop_elbow_request(a)
        return True

    def _drop_elbow_request(self, arm: int) -> None:
        """Elbow intent of `arm` := its commanded elbow reference (what the slider then shows)."""
        psi = self.source.elbow(arm)
        stale = math.remainder(self.source.intent().psi[arm] - psi, 2 * math.pi) != 0.0
        if stale and not math.isnan(psi):
            self.source.set_psi(arm, psi)
            self.elbow_resets[arm] += 1

    def set_psi(self, arm: int, psi: float) -> None:
        """Elbow (SEW) angle of `arm`, rad; works for both arms while locked."""
        self._touch()
        self.source.set_psi(arm, fastse3.scalar_arg(psi, "psi"))

    def set_grip(self, arm: int, value: float) -> None:
        """Gripper command in [0, 1] (0 open, 1 closed)."""
        self._touch()
        self.source.set_grip(arm, value)

    def set_lock(self, on: bool, control_arm: int | None = None) -> None:
        """Engage/release the transform lock at the next tick (latched from the command)."""
        self._touch()
        self.source.set_lock(on, control_arm)

    def reset_box(self, distribution: str = "train", seed: int | None = None,
                  box: BoxPose2D | None = None) -> BoxPose2D:  # fmt: skip
        """New box pose (sampled, or typed), arms kept where they are; not while recording."""
        self._touch()

        def do() -> BoxPose2D:
            if self.env is None:
                raise RuntimeError("the real box is placed by hand")
            if self.loop.recorder is not None:
                raise RuntimeError("stop or discard the recording before resetting the box")
            self.env.reset(seed=seed, distribution=distribution, box=box, q14=self.q)
            self.source.open_grippers()
            return self.env.box_start

        return self._call(do)

    def record_start(self) -> None:
        self._touch()

        def do() -> None:
            cfg = self.config
            if self.halted:
                raise RuntimeError(f"the session is halted ({self.halted})")
            self.loop.start_recording(
                Recorder(self.robot, cfg.policy_hz, cfg.teleop_hz, cfg.record_images)
            )
            self._marks = {"start": self.mark()} if self.mark else {}

        self._call(do)

    def record_stop(self) -> Episode:
        """Stop recording and return the episode (saving is the caller's business)."""
        self._touch()

        def do() -> Episode:
            rec = self.loop.stop_recording()
            if not rec.n_ticks:
                raise ValueError("nothing recorded")
            attrs = teleop_attrs(rec)
            if self.mark:
                attrs["marks"] = {**self._marks, "stop": self.mark()}
            return rec.episode(attrs)

        return self._call(do)

    def record_discard(self) -> None:
        self._touch()

        def do() -> None:
            self.loop.recorder = None

        self._call(do)

    def status(self) -> SessionStatus:
        src, lock, rec = self.source, self.commander.lock, self.loop.recorder
        held = [h for h in src.held if h]
        enabled = self.enabled
        text = held[0] if held else " · ".join(filter(None, ("ok", src.notice)))
        if self.halted:
            text = f"halted: {self.halted}"
        elif not enabled:
            text = "hold: dead-man enable released"
        return SessionStatus(
            ok=not held and enabled and not self.halted, text=text,
            arms=(src.held[0] or "ok", src.held[1] or "ok"),
            locked=lock is not None,
            control_arm=lock.control_arm if lock else src.intent().control_arm,
            lock_error=src.lock_error, recording=rec is not None,
            samples=rec.n_samples if rec else 0, sim_time=self.robot.time,
            enabled=enabled, halted=self.halted,
        )  # fmt: skip

    def commanded_pose(self, arm: int) -> np.ndarray:
        """X_WG of `arm` at the commanded configuration (what the subordinate gizmo shows)."""
        return fk_world(self.q)[arm]

    def intent(self) -> OperatorIntent:
        """A snapshot of the operator's intent."""
        return self.source.intent()

    @property
    def lock_requested(self) -> bool:
        """The operator's lock toggle (the loop clears it when the lock cannot engage)."""
        return self.source.intent().lock

    def elbow(self, arm: int) -> float:
        """Commanded psi of `arm` (rad)."""
        return self.source.elbow(arm)

    def commanded_psi(self, arm: int) -> float:
        """Elbow (SEW) angle of `arm` at the commanded configuration (rad; nan when straight)."""
        return float(psi_of(self.q[ARM_SLICE[arm]]))

    def intent_pose(self, arm: int) -> np.ndarray:
        return fastse3.to_matrix(self.source.intent().T_WG[arm])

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
    def step(self) -> bool:
        """One control tick: queued calls, then one tick of the episode loop, unless the session
        is halted or the dead-man enable has lapsed (then nothing is commanded and the robot
        holds its last command). True when a command was sent."""
        self._drain()
        if self.halted:
            return False
        if not self.enabled:
            self.holds += 1
            return False
        try:
            self.loop.tick(self.source)
        except self.halt_on as err:
            self.halt(str(err) or type(err).__name__)
            return False
        return True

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
