"""Live teleoperation: the control API that the GUI handlers call, and the real-time thread.

The operator's intent (a target pose X_WG and an elbow angle psi per arm, grippers, the lock
and its control arm) is written by `set_*` from any thread into a `LiveSource`. Each control
tick (`step`, 100 Hz) is one tick of the episode loop (worker.episode): rate-limited references
toward the intent, SEW IK per arm or the TransformLock when locked, the recorder when
recording, and the simulation for one tick. An infeasible reference holds that arm (both arms
when locked) at its last valid configuration and is reported in `status()`.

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
from worker.episode.commander import Commander
from worker.episode.live import LiveSource, OperatorIntent, RateLimits
from worker.episode.loop import EpisodeLoop
from worker.episode.recorder import Recorder
from worker.episode.robot import SimRobot
from worker.robot import fastse3
from worker.robot.geometry import quat_xyzw_yaw
from worker.robot.kinematics import fk_world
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
class LoopStats:
    """Per-iteration durations (s) of the real-time loop, newest last."""

    durations: deque = field(default_factory=lambda: deque(maxlen=20_000))
    ticks: int = 0
    late: int = 0  # ticks that started more than one period behind schedule
    resyncs: int = 0  # times the loop fell more than MAX_LAG behind and restarted its clock


def teleop_attrs(rec: Recorder) -> dict:
    """A teleop recording's own episode attributes (the recorder adds the rest)."""
    box = rec.first_observation()[OBS_BOX_POSE]
    return {
        "seed": None,
        "distribution": "teleop",
        "box_start": {"x": float(box[0]), "y": float(box[1]), "theta": quat_xyzw_yaw(box[3:])},
        "pushed": False,
        "source": "teleop",
    }


class TeleopSession:
    """One operator, one env. The public methods are the GUI's control API."""

    def __init__(self, env: BimanualBoxEnv, config: SessionConfig | None = None) -> None:
        self.env = env
        self.config = cfg = config or SessionConfig()
        self.dt = 1.0 / cfg.teleop_hz
        self.robot = SimRobot(env)
        self.commander = Commander(env.command[:14], self.dt)
        self.source = LiveSource(self.commander.q, self.dt,
                                 RateLimits(cfg.v_max, cfg.w_max, cfg.psi_rate))  # fmt: skip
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

    def set_target(self, arm: int, X_WG: np.ndarray) -> bool:
        """Gripper target of `arm` (4x4 in W). Ignored (False) for the subordinate while locked."""
        T = fastse3.transform_arg(np.asarray(X_WG, dtype=float), "X_WG")
        self._touch()
        return self.source.set_target(arm, T)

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
            self.loop.start_recording(
                Recorder(self.robot, cfg.policy_hz, cfg.teleop_hz, cfg.record_images)
            )

        self._call(do)

    def record_stop(self) -> Episode:
        """Stop recording and return the episode (saving is the caller's business)."""
        self._touch()

        def do() -> Episode:
            rec = self.loop.stop_recording()
            if not rec.n_ticks:
                raise ValueError("nothing recorded")
            return rec.episode(teleop_attrs(rec))

        return self._call(do)

    def record_discard(self) -> None:
        self._touch()

        def do() -> None:
            self.loop.recorder = None

        self._call(do)

    def status(self) -> SessionStatus:
        src, lock, rec = self.source, self.commander.lock, self.loop.recorder
        held = [h for h in src.held if h]
        return SessionStatus(
            ok=not held, text=held[0] if held else " · ".join(filter(None, ("ok", src.notice))),
            arms=(src.held[0] or "ok", src.held[1] or "ok"),
            locked=lock is not None,
            control_arm=lock.control_arm if lock else src.intent().control_arm,
            lock_error=src.lock_error, recording=rec is not None,
            samples=rec.n_samples if rec else 0, sim_time=self.env.time,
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
    def step(self) -> None:
        """One control tick: queued calls, then one tick of the episode loop."""
        self._drain()
        self.loop.tick(self.source)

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
