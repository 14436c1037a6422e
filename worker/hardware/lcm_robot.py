"""`LcmRobot`: two iiwa 14 and two WSG 50 behind Drake's LCM drivers, as an episode `Robot`.

A 5 ms cycle on the bus thread sends both arms' commands with one shared utime (the drivers run
one FRI cycle per 5 ms and keep only the newest command), and the grippers' every 50 ms.
`apply` queues the 5 ms knots of one command (a first-order hold from the previous one, like the
sim; a 5 ms `apply` is one knot, so a caller ticking at 5 ms, such as teleop with the lock, puts
exactly its own commands on the wire) and blocks while more than `lookahead` knots are pending,
so callers run in real time. The stream, not the caller, owns safety:

- it starts only after every device has sent valid status (utime != -1) and the 0.25 s start
  guard has passed since its first status, from the measured pose; it never sends utime -1;
- targets are clamped inside the driver's joint limits and each 5 ms step toward them is scaled
  (all 14 joints together) to the iiwa 14 velocity limits; a target jumping more than
  `max_target_jump` from the previous one is refused;
- a watchdog checks every device's status each cycle and enters e-stop when one is stale,
  frozen, late or non-finite: commanding stops at once on an arm without status, an arm that
  still reports is brought to its measured pose (step-limited) and then left holding it;
- e-stop also comes from `estop()` and from any exception (handler, stream, or a `with` body).

The session's LCM traffic is written to an EventLog (`Bus`).
"""

from __future__ import annotations

import sys
import threading
import time
from collections import deque
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from control.vocab import OBS_BOX_POSE, OBS_JOINTS, OBS_PREV_GRIP
from worker.episode.robot import Robot
from worker.hardware import protocol as proto
from worker.hardware.bus import Bus, Timer
from worker.hardware.lcmtypes.drake import lcmt_iiwa_status, lcmt_schunk_wsg_status
from worker.hardware.safety import (
    ConnectError,
    EStopped,
    Sample,
    StatusMonitor,
    check_jump,
    check_start,
    clamp_joints,
    limit_step,
)
from worker.robot import kinematics
from worker.robot.model import ARM_NAMES

HAND_LABELLED = "labelled by hand: no classifier sees the real box"


def hand_labelled_verdict() -> dict:
    """The outcome of a hardware episode before anyone labels it (Verdict.to_dict's keys)."""
    return {
        "outcome": None,
        "reason": HAND_LABELLED,
        "t_lift": None,
        "t_placed": None,
        "t_contact_lost": [None, None],
    }


@dataclass(frozen=True)
class LcmRobotConfig:
    """Connection and safety settings. Times s, angles rad."""

    lcm_url: str = ""  # "" = LCM's default (LCM_DEFAULT_URL or udpm://239.255.76.67:7667)
    suffixes: tuple[str, str] = proto.SUFFIXES
    dt: float = proto.IIWA_PERIOD
    wsg_period: float = proto.WSG_PERIOD
    start_guard: float = proto.START_GUARD
    connect_timeout: float = 10.0
    status_timeout: float = 0.05  # watchdog: no new arm status for this long -> e-stop
    # Arm status arrival minus its utime (None where driver and connector clocks are not
    # synchronised). Not for the grippers: at 20 Hz a stall of this process alone ages the
    # newest gripper status past any useful bound.
    max_status_latency: float | None = 0.05
    wsg_status_timeout: float = 0.25  # five WSG periods
    velocity_scale: float = 1.0  # fraction of the iiwa 14 limits a step may use, (0, 1]
    # Between consecutive targets given to `apply`: a guard against branch flips and garbage
    # (an IK branch flip moves a joint by ~1 rad or more), not a speed limit (the step scaling
    # is). The scripted demonstrator's wrists move up to ~0.27 rad per 0.1 s policy tick, so a
    # bound at the velocity limit (0.236 rad per 0.1 s on joint 7) refused legitimate replays.
    max_target_jump: float = 0.5
    start_tolerance: float = 0.05  # measured vs episode start
    hold_tolerance: float = 1e-6  # e-stop: stop commanding once this close to the hold pose
    wsg_force_n: float = proto.WSG_FORCE_DEFAULT_N
    lookahead: int = 1  # knots that may be pending when `apply` returns
    realtime_priority: int | None = None  # SCHED_FIFO for its bus thread (root)
    # The interpreter's GIL switch interval while connected (None: leave it): the bus thread
    # needs the GIL for every message, and at Python's 5 ms default a busy caller thread
    # delays it by tens of ms.
    switch_interval: float | None = 0.001

    def __post_init__(self) -> None:
        if not 0.0 < self.velocity_scale <= 1.0:
            raise ValueError(f"velocity_scale must be in (0, 1], got {self.velocity_scale}")
        proto.channels(self.suffixes)


@dataclass(frozen=True)
class EStopEvent:
    reason: str
    t_mono: float
    t_wall: float
    hold: tuple[np.ndarray | None, np.ndarray | None]  # per arm: the measured pose held, or
    # None where its status was not fresh (that arm gets no further command)


class LcmRobot(Robot):
    def __init__(
        self,
        config: LcmRobotConfig | None = None,
        bus: Bus | None = None,
        log_path: Path | str | None = None,
        box_pose: Callable[[], np.ndarray] | None = None,
    ) -> None:
        """bus: an existing bus (in-process tests share one with the fake driver); else one on
        `config.lcm_url` logging to `log_path`. box_pose: an external estimate of the box pose
        (7,) for observations (motion capture, vision); the drivers do not see the box."""
        self.config = cfg = config or LcmRobotConfig()
        self.box_pose = box_pose
        self._own_bus = bus is None
        if bus is None:
            bus = Bus(cfg.lcm_url, log_path=log_path, realtime_priority=cfg.realtime_priority)
        self.bus = bus
        self.channels = proto.channels(cfg.suffixes)
        lat = cfg.max_status_latency
        self.iiwa = [StatusMonitor(f"iiwa {n}", cfg.status_timeout, lat) for n in ARM_NAMES]
        self.wsg = [StatusMonitor(f"wsg {n}", cfg.wsg_status_timeout, None) for n in ARM_NAMES]
        self._step_max = np.tile(proto.V_MAX, 2) * cfg.velocity_scale * cfg.dt
        self._cond = threading.Condition(threading.RLock())
        self._queue: deque[np.ndarray] = deque()
        self._command = np.zeros(16)  # in force: the last knot given to apply
        self._target = np.zeros(14)  # the knot the stream is moving to
        self._sent = np.zeros(14)  # the last joint command on the wire
        self._grip = np.zeros(2)
        self._hold: list[np.ndarray | None] = [None, None]
        self._tick = 0
        self._time = 0.0
        self._utime = 0
        self.estop_event: EStopEvent | None = None
        self._timer: Timer | None = None
        self._switch_interval: float | None = None  # the interpreter's, to restore on close
        self.stats = {"sent": 0, "wsg_sent": 0, "limited": 0}
        for a, ch in enumerate(self.channels):
            self.bus.subscribe(ch.iiwa_status, lambda d, t, a=a: self._on_iiwa_status(a, d, t))
            self.bus.subscribe(ch.wsg_status, lambda d, t, a=a: self._on_wsg_status(a, d, t))
        self.bus.add_error_handler(lambda err: self.estop(f"LCM handler: {err!r}"))

    # -- status (bus thread) ----------------------------------------------------------------
    def _on_iiwa_status(self, arm: int, data: bytes, t_recv: float) -> None:
        msg = lcmt_iiwa_status.decode(data)
        n = proto.N_JOINTS
        if msg.num_joints != n:
            self.estop(f"iiwa {ARM_NAMES[arm]}: status has {msg.num_joints} joints, not {n}")
            return
        q = np.asarray(msg.joint_position_measured, dtype=float)
        v = msg.joint_velocity_estimated
        sample = Sample(msg.utime, t_recv, q, tuple(msg.joint_position_commanded))
        fault = self.iiwa[arm].receive(sample, proto.all_finite(q) and proto.all_finite(v))
        if fault is not None:
            self.estop(fault)

    def _on_wsg_status(self, arm: int, data: bytes, t_recv: float) -> None:
        msg = lcmt_schunk_wsg_status.decode(data)
        values = (msg.actual_position_mm, msg.actual_force, msg.actual_speed_mm_per_s)
        # Force is unsigned by contract; the real driver signs it by the direction of motion.
        sample = Sample(
            msg.utime, t_recv, np.asarray([msg.actual_position_mm]), (abs(msg.actual_force),)
        )
        fault = self.wsg[arm].receive(sample, proto.all_finite(values))
        if fault is not None:
            self.estop(fault)

    def _monitors(self) -> list[StatusMonitor]:
        return [*self.iiwa, *self.wsg]

    # -- connection -------------------------------------------------------------------------
    def connect(self) -> LcmRobot:
        """Wait for valid status and the start guard on every device, then start streaming
        from the measured pose. Raises ConnectError naming the devices that never got ready."""
        cfg = self.config
        self.bus.start()
        deadline = time.monotonic() + cfg.connect_timeout
        while True:
            now = time.monotonic()
            waiting = [m for m in self._monitors() if not m.ready(now, cfg.start_guard)]
            if not waiting:
                break
            if now > deadline:
                names = ", ".join(
                    f"{m.name} ({m.received} statuses, {m.warmup} warm-up)" for m in waiting
                )
                raise ConnectError(f"no valid status after {cfg.connect_timeout:.1f} s: {names}")
            time.sleep(cfg.dt)
        with self._cond:
            self._latch_measured()
            self._tick = 0
            self._time = 0.0
        if cfg.switch_interval is not None:
            self._switch_interval = sys.getswitchinterval()
            sys.setswitchinterval(min(cfg.switch_interval, self._switch_interval))
        self._timer = self.bus.every(cfg.dt, self._stream_cycle)
        return self

    def _latch_measured(self) -> None:
        q = self.measured_joints()
        grip = np.asarray([proto.mm_to_grip(m.sample.q[0]) for m in self.wsg])  # type: ignore[union-attr]
        self._sent = q.copy()
        self._target = q.copy()
        self._grip = grip
        self._command = np.concatenate([q, grip])
        self._queue.clear()

    def close(self) -> None:
        if self._timer is not None:
            self.bus.cancel(self._timer)
            self._timer = None
        if self._switch_interval is not None:
            sys.setswitchinterval(self._switch_interval)
            self._switch_interval = None
        if self._own_bus:
            self.bus.close()

    def __enter__(self) -> LcmRobot:
        return self.connect()

    def __exit__(self, exc_type: type | None, exc: BaseException | None, tb: object) -> None:
        if exc is not None:
            self.estop(f"exception: {exc!r}")
            self.wait_hold(0.5)
        else:
            self.drain()
        self.close()

    # -- e-stop -------------------------------------------------------------------------------
    @property
    def estopped(self) -> bool:
        return self.estop_event is not None

    def estop(self, reason: str = "e-stop requested") -> EStopEvent:
        """Stop commanding; arms whose status is fresh are brought to their measured pose."""
        with self._cond:
            if self.estop_event is not None:
                return self.estop_event
            now = time.monotonic()
            for a, mon in enumerate(self.iiwa):
                fresh = mon.fault(now) is None and mon.sample is not None
                self._hold[a] = mon.sample.q.copy() if fresh else None  # type: ignore[union-attr]
            event = EStopEvent(reason, now, time.time(), (self._hold[0], self._hold[1]))
            self.estop_event = event
            self._queue.clear()
            self._cond.notify_all()
        return event

    def wait_hold(self, timeout: float) -> bool:
        """Wait until the e-stop hold commands are done; True when they are."""
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            if all(h is None for h in self._hold):
                return True
            time.sleep(self.config.dt)
        return False

    def reset_estop(self) -> None:
        """Leave e-stop (an operator's decision): needs fresh status on every device and
        restarts from the measured pose."""
        now = time.monotonic()
        faults = [f for m in self._monitors() if (f := m.fault(now))]
        if faults:
            raise EStopped("cannot reset: " + "; ".join(faults))
        with self._cond:
            self._hold = [None, None]
            self._latch_measured()
            self.estop_event = None

    # -- Robot ----------------------------------------------------------------------------------
    @property
    def time(self) -> float:
        """Commanded time since `begin_episode` (or connect): the sum of `apply` durations on
        the 5 ms grid. Like the sim's clock it does not run while nothing is commanded (the
        arms hold), so knots stay on a regular grid whatever the caller's pauses."""
        return self._time

    def begin_episode(
        self, q_start: np.ndarray | None = None, tolerance: float | None = None
    ) -> None:
        """Start an episode where the arms are: wait for pending knots, refuse (StartPoseError)
        if the measured pose is far from `q_start`, zero the clock."""
        self.drain()
        if q_start is not None:
            self.check_start(q_start, tolerance)
        with self._cond:
            self._time = 0.0

    def drain(self, timeout: float = 5.0) -> None:
        """Wait until every queued knot is on the wire (or e-stop, or `timeout`)."""
        deadline = time.monotonic() + timeout
        with self._cond:
            while self._queue and self.estop_event is None and time.monotonic() < deadline:
                self._cond.wait(0.05)

    @property
    def command(self) -> np.ndarray:
        return self._command.copy()

    @property
    def utime(self) -> int:
        """utime of the newest command sent (0 before the first)."""
        return self._utime

    def measured_joints(self) -> np.ndarray:
        samples = [m.sample for m in self.iiwa]
        if any(s is None for s in samples):
            raise ConnectError("no valid arm status yet")
        return np.concatenate([s.q for s in samples])  # type: ignore[union-attr]

    def observe(self, images: bool = False) -> dict[str, np.ndarray]:
        """joints (14,) measured, prev_grip (2,) the gripper command in force, box_pose (7,)
        when an estimate is given. Cameras are not part of the connector."""
        if images:
            raise NotImplementedError("the LCM connector has no cameras")
        obs = {OBS_JOINTS: self.measured_joints(), OBS_PREV_GRIP: self._command[14:].copy()}
        if self.box_pose is not None:
            obs[OBS_BOX_POSE] = np.asarray(self.box_pose(), dtype=float)
        return obs

    def check_start(self, q_start: np.ndarray, tolerance: float | None = None) -> None:
        """Refuse (StartPoseError) when the measured pose is far from the episode's start."""
        tol = self.config.start_tolerance if tolerance is None else tolerance
        check_start(self.measured_joints(), q_start, tol)

    def apply(self, command: np.ndarray, duration: float) -> None:
        cfg = self.config
        new = np.asarray(command, dtype=float)
        if new.shape != (16,) or not np.all(np.isfinite(new)):
            raise ValueError(f"command must be 16 finite numbers, got {new!r}")
        new = new.copy()
        new[14:] = np.clip(new[14:], 0.0, 1.0)
        n = max(1, round(duration / cfg.dt))
        with self._cond:
            if self.estop_event is not None:
                raise EStopped(self.estop_event.reason)
            if self._timer is None:
                raise ConnectError("not connected")
            prev = self._command
            check_jump(prev[:14], new[:14], cfg.max_target_jump)
            knots = [prev + (i / n) * (new - prev) for i in range(1, n + 1)]
            knots[-1] = new  # the command itself, bit for bit
            self._queue.extend(knots)
            self._command = new
            self._time += n * cfg.dt
            while len(self._queue) > cfg.lookahead and self.estop_event is None:
                self._cond.wait(0.1)
            if self.estop_event is not None:
                raise EStopped(self.estop_event.reason)

    def tool_poses_measured(self) -> tuple[np.ndarray, np.ndarray]:
        return kinematics.fk_world(self.measured_joints())

    def start_outcome(self) -> None:
        """Nothing to start: no classifier watches the real box (see `verdict`)."""

    def verdict(self) -> dict:
        """No classifier sees the real box: the outcome is left to the operator."""
        return hand_labelled_verdict()

    # -- the stream -------------------------------------------------------------------------
    def _next_utime(self) -> int:
        self._utime = max(proto.now_utime(), self._utime + 1)  # strictly increasing, never -1
        return self._utime

    def _stream_cycle(self) -> None:
        """One 5 ms cycle on the bus thread (statuses that were waiting already handled)."""
        try:
            self._cycle()
        except Exception as err:
            self.estop(f"stream: {err!r}")
            if self._timer is not None:
                self.bus.cancel(self._timer)  # nothing more goes out

    def _cycle(self) -> None:
        if self.estop_event is None and (fault := self._watchdog()) is not None:
            self.estop(fault)
        with self._cond:
            self._tick += 1
            if self.estop_event is not None:
                self._hold_cycle()
                return
            if self._queue:
                knot = self._queue.popleft()
                self._target = knot[:14]
                self._grip = knot[14:]
                self._cond.notify_all()
            q = limit_step(self._sent, clamp_joints(self._target), self._step_max)
            if not np.array_equal(q, self._target):
                self.stats["limited"] += 1
            utime = self._next_utime()
            self._send_arms(utime, q, (0, 1))
            if self._tick % max(1, round(self.config.wsg_period / self.config.dt)) == 0:
                self._send_grippers(utime)

    def _watchdog(self) -> str | None:
        """The first device fault, confirmed after reading the socket once more: a pause of
        this process (a long call holding the GIL) between the bus's read and this check must
        not pass for a silent driver."""
        for attempt in range(2):
            now = time.monotonic()
            faults = [f for m in self._monitors() if (f := m.fault(now)) is not None]
            if not faults or attempt:
                return faults[0] if faults else None
            self.bus.drain()
        return None

    def _hold_cycle(self) -> None:
        """E-stop: step each holding arm to its latched measured pose, then stop commanding."""
        arms = [a for a in (0, 1) if self._hold[a] is not None]
        if not arms:
            return
        q = self._sent.copy()
        for a in arms:
            sl = slice(7 * a, 7 * a + 7)
            q[sl] = limit_step(self._sent[sl], clamp_joints(self._hold[a]), self._step_max[sl])
        self._send_arms(self._next_utime(), q, arms)
        for a in arms:
            sl = slice(7 * a, 7 * a + 7)
            if np.max(np.abs(q[sl] - self._hold[a])) <= self.config.hold_tolerance:
                self._hold[a] = None

    def _send_arms(self, utime: int, q: np.ndarray, arms: tuple[int, ...] | list[int]) -> None:
        for a in arms:
            sl = slice(7 * a, 7 * a + 7)
            msg = proto.iiwa_command(utime, q[sl])
            self.bus.publish(self.channels[a].iiwa_command, msg.encode())
            self._sent[sl] = q[sl]
        self.stats["sent"] += 1

    def _send_grippers(self, utime: int) -> None:
        force = self.config.wsg_force_n
        for a, ch in enumerate(self.channels):
            msg = proto.wsg_command(utime, proto.grip_to_mm(self._grip[a]), force)
            self.bus.publish(ch.wsg_command, msg.encode())
        self.stats["wsg_sent"] += 1

    # -- status for pages and logs ------------------------------------------------------------
    def state(self) -> dict:
        now = time.monotonic()
        ev = self.estop_event
        return {
            "streaming": self._timer is not None and self._timer.active,
            "overruns": 0 if self._timer is None else self._timer.overruns,
            "estop": None
            if ev is None
            else {
                "reason": ev.reason,
                "t_wall": ev.t_wall,
                "t_mono": ev.t_mono,
                "hold": [None if h is None else h.tolist() for h in ev.hold],
            },
            "watchdog": {
                "status_timeout_ms": self.config.status_timeout * 1e3,
                "devices": [m.state(now) for m in self._monitors()],
            },
            "time": self._time,
            "stats": dict(self.stats),
            "log": None if self.bus.log_path is None else str(self.bus.log_path),
        }
