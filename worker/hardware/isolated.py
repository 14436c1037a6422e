"""`IsolatedLcmRobot`: the connector in a process of its own, behind the same `Robot` calls.

The 5 ms stream and the watchdog are Python threads; in the caller's process they share the
GIL with whatever else runs there (a planner, zarr's I/O thread, a GUI), and a thread that holds
the GIL while the OS has preempted it stalls them, on a busy host for longer than the watchdog's
window, so a healthy cell looks silent (docs/HARDWARE.md). Here the
`LcmRobot` runs in a child process that does nothing else, at real-time priority; each call
is one request over a pipe (tens of microseconds). The child e-stops on its own when the
parent goes away, and a parent's exception in a `with` body e-stops as in-process.
"""

from __future__ import annotations

import multiprocessing as mp
import threading
from collections.abc import Callable
from multiprocessing.connection import Connection
from pathlib import Path
from typing import Any

import numpy as np

from control.vocab import OBS_BOX_POSE
from worker.episode.robot import Robot
from worker.hardware.bus import Bus
from worker.hardware.fake_driver import FakeDriver, FakeDriverConfig
from worker.hardware.lcm_robot import LcmRobot, LcmRobotConfig, hand_labelled_verdict
from worker.hardware.realtime import frozen_heap, make_realtime
from worker.robot import kinematics

CALLS = ("apply", "begin_episode", "check_start", "drain", "estop", "reset_estop", "state",
         "wait_hold", "observe", "measured_joints")  # fmt: skip


def _props(robot: LcmRobot) -> dict[str, Any]:
    ev = robot.estop_event
    return {"time": robot.time, "command": robot.command, "utime": robot.utime,
            "estop": None if ev is None else ev.reason}  # fmt: skip


def _serve(
    conn: Connection,
    config: LcmRobotConfig,
    log_path: str | None,
    simulate: FakeDriverConfig | None,
) -> None:
    """The child: connect, then answer (name, args) requests until told to close or orphaned."""
    make_realtime(config.realtime_priority)
    with frozen_heap():  # the child's imports: never scanned mid-cycle
        _run(conn, config, log_path, simulate)


def _run(
    conn: Connection,
    config: LcmRobotConfig,
    log_path: str | None,
    simulate: FakeDriverConfig | None,
) -> None:
    cell: tuple[Bus, FakeDriver] | None = None
    if simulate is None:
        robot = LcmRobot(config, log_path=log_path)
    else:  # the simulated drivers share this process's memq bus with the connector
        bus = Bus("memq://", log_path=log_path, realtime_priority=config.realtime_priority)
        cell = (bus, FakeDriver(bus, simulate))
        bus.start()
        cell[1].start()
        robot = LcmRobot(config, bus=bus, box_pose=cell[1].box_pose)  # simulated motion capture
    try:
        _answer(conn, robot, None if cell is None else cell[1])
    finally:
        robot.close()
        if cell is not None:
            cell[1].close()
            cell[0].close()


def _answer(conn: Connection, robot: LcmRobot, driver: FakeDriver | None = None) -> None:
    try:
        robot.connect()
        conn.send(("ok", _props(robot)))
    except Exception as err:  # noqa: BLE001 - handed to the parent
        conn.send(("error", err))
        return
    while True:
        try:
            name, args = conn.recv()
        except EOFError:  # the parent is gone: nobody commands any more
            robot.estop("connector's parent process went away")
            robot.wait_hold(0.5)
            return
        if name == "close":
            robot.drain()
            conn.send(("ok", _props(robot)))
            return
        try:
            if name == "place_box":
                if driver is None:
                    raise RuntimeError("the real box is placed by hand")
                value = driver.place_box(*args)
            else:
                value = getattr(robot, name)(*args) if name in CALLS else None
            conn.send(("ok", (value, _props(robot))))
        except Exception as err:  # noqa: BLE001 - re-raised in the parent
            conn.send(("error", err))


class IsolatedLcmRobot(Robot):
    def __init__(
        self,
        config: LcmRobotConfig | None = None,
        log_path: Path | str | None = None,
        box_pose: Callable[[], np.ndarray] | None = None,
        simulate: FakeDriverConfig | None = None,
    ) -> None:
        """simulate: run the simulated drivers in the child, on its memq bus (no network)."""
        self.config = config or LcmRobotConfig()
        self.simulate = simulate
        self.log_path = None if log_path is None else str(log_path)
        self.box_pose = box_pose
        self._conn: Connection | None = None
        self._proc: mp.process.BaseProcess | None = None
        self._props: dict[str, Any] = {"time": 0.0, "command": np.zeros(16), "utime": 0}
        # One request at a time on the pipe: a teleop loop and the job's status beat share it.
        self._pipe_lock = threading.Lock()

    # -- process ------------------------------------------------------------------------------
    def connect(self) -> IsolatedLcmRobot:
        ctx = mp.get_context("spawn")  # never fork a process that runs threads and PyBullet
        parent, child = ctx.Pipe()
        self._proc = ctx.Process(
            target=_serve,
            args=(child, self.config, self.log_path, self.simulate),
            name="lcm-connector",
        )
        self._proc.start()
        child.close()
        self._conn = parent
        self._props = self._reply()
        return self

    def _reply(self) -> Any:
        assert self._conn is not None
        status, value = self._conn.recv()
        if status == "error":
            raise value
        return value

    def _call(self, name: str, *args: Any) -> Any:
        with self._pipe_lock:
            if self._conn is None:
                raise RuntimeError("not connected")
            self._conn.send((name, args))
            value, self._props = self._reply()
        return value

    def close(self) -> None:
        with self._pipe_lock:
            if self._conn is not None:
                try:
                    self._conn.send(("close", ()))
                    self._props = self._reply()
                except (EOFError, BrokenPipeError, OSError):
                    pass
                self._conn.close()
                self._conn = None
        if self._proc is not None:
            self._proc.join(timeout=5.0)
            if self._proc.is_alive():
                self._proc.terminate()
            self._proc = None

    def __enter__(self) -> IsolatedLcmRobot:
        return self.connect()

    def __exit__(self, exc_type: type | None, exc: BaseException | None, tb: object) -> None:
        if exc is not None and self._conn is not None:
            self._call("estop", f"exception: {exc!r}")
            self._call("wait_hold", 0.5)
        self.close()

    # -- Robot and the connector's own calls ----------------------------------------------------
    @property
    def time(self) -> float:
        return self._props["time"]

    @property
    def command(self) -> np.ndarray:
        return self._props["command"].copy()

    @property
    def utime(self) -> int:
        return self._props["utime"]

    @property
    def estopped(self) -> bool:
        return self._props["estop"] is not None

    def apply(self, command: np.ndarray, duration: float) -> None:
        self._call("apply", np.asarray(command, dtype=float), float(duration))

    def observe(self, images: bool = False) -> dict[str, np.ndarray]:
        obs = self._call("observe", images)
        if self.box_pose is not None:
            obs[OBS_BOX_POSE] = np.asarray(self.box_pose(), dtype=float)
        return obs

    def measured_joints(self) -> np.ndarray:
        return self._call("measured_joints")

    def tool_poses_measured(self) -> tuple[np.ndarray, np.ndarray]:
        return kinematics.fk_world(self.measured_joints())

    def begin_episode(self, q_start: np.ndarray | None = None, tolerance: float | None = None):
        self._call("begin_episode", q_start, tolerance)

    def check_start(self, q_start: np.ndarray, tolerance: float | None = None) -> None:
        self._call("check_start", q_start, tolerance)

    def drain(self, timeout: float = 5.0) -> None:
        self._call("drain", timeout)

    def estop(self, reason: str = "e-stop requested") -> None:
        self._call("estop", reason)

    def reset_estop(self) -> None:
        self._call("reset_estop")

    def wait_hold(self, timeout: float) -> bool:
        return self._call("wait_hold", timeout)

    def state(self) -> dict:
        return self._call("state")

    def place_box(self, seed: int, distribution: str = "eval") -> None:
        """The simulated cell only: put its box where `seed` draws it (`FakeDriver.place_box`)."""
        self._call("place_box", seed, distribution)

    def start_outcome(self) -> None:
        """Nothing to start: no classifier watches the real box."""

    def verdict(self) -> dict:
        return hand_labelled_verdict()
