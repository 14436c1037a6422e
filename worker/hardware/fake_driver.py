"""A simulated cell: drake-iiwa-driver and drake-schunk-driver for both arms, PyBullet behind.

`python -m worker.hardware.fake_driver --lcm-url udpm://...` speaks the drivers' protocol
(docs/specs/drake_lcm.md) on the arms' suffixed channels, so the connector is tested against
what a real cell sends: 200 Hz status whose first 200 messages carry utime -1, an abort when a
command arrives within 0.25 s of the first status, newest command only, a command with
utime -1 ignored (the arm drives to the pose it held when commanding began), commands clamped
to the joint limits minus 1 degree and never timed out; WSG status every 50 ms with the force
signed by the direction of motion, as the real driver reports it.

One process plays all four drivers (a cell runs one per arm and per gripper), so an abort stops
both arms. Faults for the safety tests are switched per arm and device at run time by a JSON
message on FAULT_CHANNEL (or `set_fault` in-process): drop (no status), delay (status published
late), freeze (the same status repeated), nan (NaN measured positions); each is acknowledged on
FAULT_ACK_CHANNEL with its wall-clock onset.
"""

from __future__ import annotations

import argparse
import heapq
import json
import math
import signal
import sys
import threading
import time
from dataclasses import dataclass, field

import numpy as np

from control.world import DEFAULT_WORLD, WORLDS
from worker.hardware import protocol as proto
from worker.hardware.bus import Bus
from worker.hardware.lcmtypes.drake import lcmt_iiwa_command, lcmt_schunk_wsg_command
from worker.hardware.realtime import make_realtime
from worker.robot.model import ARM_NAMES
from worker.sim import layout
from worker.sim.env import sample_box_pose
from worker.sim.scene import ARM_JOINTS, FINGER_JOINTS, Q_HOME, BoxPose2D
from worker.sim.world import make_env

FAULT_CHANNEL = "FAKE_DRIVER_FAULT"
FAULT_ACK_CHANNEL = "FAKE_DRIVER_FAULT_ACK"
FAULTS = ("none", "drop", "delay", "freeze", "nan")
DEVICES = ("iiwa", "wsg")
GUARD_ABORT = "First command received within guard time.  Aborting."  # kuka_driver.cc's words
VELOCITY_CUTOFF_HZ = 40.0  # the driver's low-pass filter on finite-difference velocity


class DriverAbort(RuntimeError):
    """The driver stopped the way the real one throws (start guard)."""


@dataclass(frozen=True)
class FakeDriverConfig:
    world: str = DEFAULT_WORLD
    suffixes: tuple[str, str] = proto.SUFFIXES
    time_step: float = proto.IIWA_PERIOD
    wsg_period: float = proto.WSG_PERIOD
    start_guard: float = proto.START_GUARD
    warmup_statuses: int = proto.WARMUP_STATUSES
    q0: tuple[float, ...] | None = None  # (14,) start joints; None: Q_HOME on both arms
    box: tuple[float, float, float] | None = None  # (x, y, theta); None: sampled with seed
    seed: int = 0
    realtime_priority: int | None = None  # SCHED_FIFO for the cycle (the real one's --realtime)


@dataclass
class Fault:
    kind: str = "none"
    delay_s: float = 0.0
    t_wall: float = 0.0  # onset, time.time()
    frozen: bytes | None = None  # the status repeated by "freeze"


@dataclass
class _Device:
    """Driver state of one arm or gripper."""

    first_publish: float | None = None  # monotonic time of the first status
    published: int = 0
    commands: int = 0
    command: object | None = None  # newest decoded command
    faults: Fault = field(default_factory=Fault)


def _low_pass_alpha(cutoff_hz: float, dt: float) -> float:
    rc = 1.0 / (2.0 * math.pi * cutoff_hz)
    return dt / (dt + rc)


class FakeDriver:
    """Runs the simulated drivers on `bus` (started by the caller) until `stop()`."""

    def __init__(self, bus: Bus, config: FakeDriverConfig | None = None) -> None:
        self.config = cfg = config or FakeDriverConfig()
        self.bus = bus
        self.channels = proto.channels(cfg.suffixes)
        self.env = make_env(WORLDS[cfg.world], images=False)
        box = None if cfg.box is None else BoxPose2D(*cfg.box)
        q0 = np.asarray(Q_HOME * 2 if cfg.q0 is None else cfg.q0, dtype=float)
        self.env.reset(seed=cfg.seed, box=box, q14=q0)
        self.held = q0.copy()  # joint_position_when_command_entered_, per arm halves
        self.q_commanded = q0.copy()
        self.grip = np.zeros(2)  # sim gripper targets in [0, 1]
        self.iiwa = [_Device(), _Device()]
        self.wsg = [_Device(), _Device()]
        self._width = self._widths_mm()
        self._velocity = np.zeros(14)
        self._q_prev = self.env.scene.joints()
        self._alpha = _low_pass_alpha(VELOCITY_CUTOFF_HZ, cfg.time_step)
        self._delayed: list[tuple[float, int, str, bytes]] = []
        self._seq = 0
        self._lock = threading.Lock()
        self._box7 = self.env.scene.box_pose()  # the newest box pose, read under _lock
        self._box_request: tuple[int, str] | None = None  # (seed, distribution) to place next
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None
        self.aborted: str | None = None
        self.ticks = 0
        self.overruns = 0
        for a, ch in enumerate(self.channels):
            bus.subscribe(ch.iiwa_command, lambda d, t, a=a: self._on_iiwa_command(a, d, t))
            bus.subscribe(ch.wsg_command, lambda d, t, a=a: self._on_wsg_command(a, d))
        bus.subscribe(FAULT_CHANNEL, lambda d, t: self._on_fault_message(d))

    # -- LCM handlers (bus thread) --------------------------------------------------------------
    def _on_iiwa_command(self, arm: int, data: bytes, t_recv: float) -> None:
        msg = lcmt_iiwa_command.decode(data)
        dev = self.iiwa[arm]
        if dev.first_publish is None or t_recv - dev.first_publish < self.config.start_guard:
            self.abort(f"{ARM_NAMES[arm]}: {GUARD_ABORT}")
            return
        with self._lock:
            dev.command = msg  # queue capacity 1: only the newest counts
            dev.commands += 1

    def _on_wsg_command(self, arm: int, data: bytes) -> None:
        msg = lcmt_schunk_wsg_command.decode(data)
        with self._lock:
            self.wsg[arm].command = msg
            self.wsg[arm].commands += 1

    def _on_fault_message(self, data: bytes) -> None:
        spec = json.loads(data)
        arm = spec["arm"]
        arm = ARM_NAMES.index(arm) if isinstance(arm, str) else int(arm)
        self.set_fault(arm, spec["fault"], spec.get("device", "iiwa"), spec.get("delay_s", 0.0))

    # -- control ----------------------------------------------------------------------------
    def set_fault(self, arm: int, kind: str, device: str = "iiwa", delay_s: float = 0.0) -> Fault:
        if kind not in FAULTS or device not in DEVICES:
            raise ValueError(f"fault {kind!r} on {device!r}: choose {FAULTS} on {DEVICES}")
        fault = Fault(kind=kind, delay_s=float(delay_s), t_wall=time.time())
        with self._lock:
            (self.iiwa if device == "iiwa" else self.wsg)[arm].faults = fault
        ack = {"arm": ARM_NAMES[arm], "device": device, "fault": kind, "t_wall": fault.t_wall}
        self.bus.publish(FAULT_ACK_CHANNEL, json.dumps(ack).encode())
        return fault

    def box_pose(self) -> np.ndarray:
        """The simulated box pose (7,) of the latest cycle: what motion capture would report."""
        with self._lock:
            return self._box7.copy()

    def place_box(self, seed: int, distribution: str = "eval") -> None:
        """Put the box at the pose `seed` draws from `distribution` at the next cycle (what an
        operator does between trials on a cell), the arms where they are."""
        with self._lock:
            self._box_request = (int(seed), distribution)

    def abort(self, message: str) -> None:
        if self.aborted is None:
            self.aborted = message
            print(message, file=sys.stderr, flush=True)
        self._stop.set()

    def start(self) -> FakeDriver:
        self._thread = threading.Thread(target=self.run, name="fake-driver", daemon=True)
        self._thread.start()
        return self

    def stop(self) -> None:
        self._stop.set()
        if self._thread is not None:
            self._thread.join(timeout=2.0)
            self._thread = None

    def close(self) -> None:
        self.stop()
        self.env.close()

    def run(self, duration: float | None = None) -> None:
        """The driver loop: one FRI cycle every time_step on an absolute schedule."""
        make_realtime(self.config.realtime_priority)
        dt = self.config.time_step
        t0 = time.monotonic()
        t_next = t0
        while not self._stop.is_set():
            self.tick()
            t_next += dt
            now = time.monotonic()
            if duration is not None and now - t0 >= duration:
                break
            if t_next > now:
                time.sleep(t_next - now)
            elif now - t_next > 10 * dt:  # far behind (a stall): resume from now
                self.overruns += 1
                t_next = now

    # -- one cycle ----------------------------------------------------------------------------
    def tick(self) -> None:
        cfg = self.config
        wsg_every = max(1, round(cfg.wsg_period / cfg.time_step))
        if self.ticks % wsg_every == 0:
            self._wsg_task()
        with self._lock:
            commands = [dev.command for dev in self.iiwa]
            request, self._box_request = self._box_request, None
        if request is not None:
            self._move_box(*request)
        for a, cmd in enumerate(commands):
            sl = slice(7 * a, 7 * a + 7)
            valid = (
                cmd is not None and cmd.utime != proto.NO_TIME and cmd.num_joints >= proto.N_JOINTS
            )
            if valid:  # limits apply only to commands from LCM, as in kuka_driver.cc
                q = np.asarray(cmd.joint_position[: proto.N_JOINTS], dtype=float)
                self.q_commanded[sl] = proto.clamp_to_driver_limits(q)
            else:
                self.q_commanded[sl] = self.held[sl]
        self.env.apply(np.concatenate([self.q_commanded, self.grip]), cfg.time_step)
        self._publish_iiwa()
        self._flush_delayed()
        box7 = self.env.scene.box_pose()
        with self._lock:
            self._box7 = box7
        self.ticks += 1

    def _move_box(self, seed: int, distribution: str) -> None:
        """Place the box where `env.reset(seed, distribution)` would, at rest (no rebuild: a
        rebuild would stall the 5 ms cycle past the connector's watchdog)."""
        box = sample_box_pose(np.random.default_rng(seed), distribution)
        c, scene = self.env.scene.client, self.env.scene
        quat = (0.0, 0.0, math.sin(box.theta / 2), math.cos(box.theta / 2))
        c.resetBasePositionAndOrientation(scene.box, (box.x, box.y, layout.BOX_HALF_Z), quat)
        c.resetBaseVelocity(scene.box, (0, 0, 0), (0, 0, 0))

    def _measure(self) -> tuple[np.ndarray, np.ndarray]:
        scene = self.env.scene
        q = scene.joints()
        tau = np.asarray(
            [s[3] for arm in scene.arms for s in scene.client.getJointStates(arm, ARM_JOINTS)]
        )
        raw = (q - self._q_prev) / self.config.time_step
        self._velocity += self._alpha * (raw - self._velocity)
        self._q_prev = q
        return q, tau

    def _publish_iiwa(self) -> None:
        q, tau = self._measure()
        host = proto.now_utime()
        for a, ch in enumerate(self.channels):
            dev = self.iiwa[a]
            sl = slice(7 * a, 7 * a + 7)
            now = time.monotonic()
            if dev.first_publish is None:
                dev.first_publish = now
            warm = dev.published < self.config.warmup_statuses
            utime = proto.NO_TIME if warm else host
            q_meas = q[sl]
            if dev.faults.kind == "nan":
                q_meas = np.full(7, np.nan)
            # The driver reports torques with the sign opposite to Drake's.
            msg = proto.iiwa_status(
                utime, q_meas, self._velocity[sl], self.q_commanded[sl], -tau[sl]
            )
            tele = proto.iiwa_telemetry(host, host)
            dev.published += 1
            self._emit(dev, ch.iiwa_status, msg.encode(), now, extra=(ch.iiwa_telemetry, tele))

    def _emit(
        self, dev: _Device, channel: str, data: bytes, now: float, extra: tuple | None = None
    ) -> None:
        """Publish `data` (and `extra` = (channel, message)) through the device's fault."""
        fault = dev.faults
        items = [(channel, data)]
        if extra is not None:
            items.append((extra[0], extra[1].encode()))
        if fault.kind == "drop":
            return
        if fault.kind == "freeze":
            if fault.frozen is None:
                fault.frozen = data
            items[0] = (channel, fault.frozen)
        if fault.kind == "delay":
            for ch, payload in items:
                self._seq += 1
                heapq.heappush(self._delayed, (now + fault.delay_s, self._seq, ch, payload))
            return
        for ch, payload in items:
            self.bus.publish(ch, payload)

    def _flush_delayed(self) -> None:
        now = time.monotonic()
        while self._delayed and self._delayed[0][0] <= now:
            _, _, ch, payload = heapq.heappop(self._delayed)
            self.bus.publish(ch, payload)

    def _widths_mm(self) -> np.ndarray:
        return self.env.scene.finger_openings().sum(axis=1) * 1000.0

    def _wsg_task(self) -> None:
        """drake-schunk-driver's Task(): act on the newest command, then report."""
        scene = self.env.scene
        with self._lock:
            commands = [dev.command for dev in self.wsg]
        for a, cmd in enumerate(commands):
            if cmd is not None:
                width = min(max(cmd.target_position_mm, 0.0), proto.WSG_STROKE_MM)
                self.grip[a] = proto.mm_to_grip(width)
        width = self._widths_mm()
        speed = (width - self._width) / self.config.wsg_period
        self._width = width
        now = time.monotonic()
        utime = proto.now_utime()
        for a, ch in enumerate(self.channels):
            states = scene.client.getJointStates(scene.arms[a], FINGER_JOINTS)
            force = float(sum(abs(s[3]) for s in states))
            signed = force if speed[a] > 0 else -force  # the real driver signs it by motion
            msg = proto.wsg_status(utime, width[a], signed, speed[a])
            dev = self.wsg[a]
            if dev.first_publish is None:
                dev.first_publish = now
            dev.published += 1
            self._emit(dev, ch.wsg_status, msg.encode(), now)

    def report(self) -> dict:
        return {
            "ticks": self.ticks,
            "overruns": self.overruns,
            "aborted": self.aborted,
            "iiwa_commands": [d.commands for d in self.iiwa],
            "wsg_commands": [d.commands for d in self.wsg],
            "verdict": self.env.verdict().to_dict(),  # the sim's judge; a cell has none
        }


def _floats(text: str, n: int, name: str) -> tuple[float, ...]:
    values = tuple(float(v) for v in text.split(","))
    if len(values) != n:
        raise argparse.ArgumentTypeError(f"{name}: {n} comma-separated numbers")
    return values


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description="Simulated drake-iiwa-driver + drake-schunk-driver")
    ap.add_argument("--lcm-url", default="", help="LCM provider URL (default: LCM's default)")
    ap.add_argument("--world", default=DEFAULT_WORLD, choices=sorted(WORLDS))
    ap.add_argument("--suffixes", default=",".join(proto.SUFFIXES), help="left,right")
    ap.add_argument("--q0", help="14 comma-separated start joint angles (rad)")
    ap.add_argument("--box", help="x,y,theta of the box (m, m, rad)")
    ap.add_argument("--seed", type=int, default=0, help="box sample seed when --box is absent")
    ap.add_argument("--duration", type=float, help="exit after this many seconds")
    ap.add_argument("--realtime-priority", type=int, help="SCHED_FIFO priority (root)")
    args = ap.parse_args(argv)
    suffixes = tuple(args.suffixes.split(","))
    if len(suffixes) != 2:
        ap.error("--suffixes: two comma-separated suffixes")
    config = FakeDriverConfig(
        world=args.world,
        suffixes=suffixes,  # type: ignore[arg-type]
        q0=_floats(args.q0, 14, "--q0") if args.q0 else None,
        box=_floats(args.box, 3, "--box") if args.box else None,  # type: ignore[arg-type]
        seed=args.seed,
        realtime_priority=args.realtime_priority,
    )
    bus = Bus(args.lcm_url, realtime_priority=args.realtime_priority)
    driver = FakeDriver(bus, config)
    signal.signal(signal.SIGTERM, lambda *_: driver.stop())
    bus.start()
    print(f"fake driver: {','.join(suffixes)} on {args.lcm_url or 'default LCM'}", flush=True)
    try:
        driver.run(args.duration)
    except KeyboardInterrupt:
        pass
    finally:
        bus.close()
        driver.env.close()
    print(json.dumps(driver.report()), flush=True)
    return 1 if driver.aborted else 0


if __name__ == "__main__":
    raise SystemExit(main())
