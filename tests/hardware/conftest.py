"""Fixtures for the hardware connector: an in-process cell on `memq://`, a bus probe, and a
private network namespace for cross-process tests (multicast never touches the host network).
"""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
import threading
import time
from collections.abc import Iterator
from dataclasses import dataclass, field, replace
from pathlib import Path

import pytest

from worker.hardware.bus import Bus
from worker.hardware.fake_driver import FakeDriver, FakeDriverConfig
from worker.hardware.lcm_robot import LcmRobot, LcmRobotConfig
from worker.hardware.realtime import frozen_heap, realtime

REPO = Path(__file__).resolve().parents[2]
NS_URL = "udpm://239.255.76.67:7667?ttl=0"  # only ever used inside a private namespace
# The cycle threads run SCHED_FIFO where allowed (root), as the real driver's --realtime: at
# normal priority a busy host stalls a Python 5 ms loop past the watchdog.
RT_PRIORITY = 10
ROBOT_CONFIG = LcmRobotConfig(realtime_priority=RT_PRIORITY)


@dataclass
class Record:
    t_recv: float  # monotonic
    t_wall: float
    data: bytes


@dataclass
class Probe:
    """Everything heard on a set of channels, with receive times."""

    records: dict[str, list[Record]] = field(default_factory=dict)
    lock: threading.Lock = field(default_factory=threading.Lock)

    def listen(self, bus: Bus, *channels: str) -> Probe:
        for ch in channels:
            self.records.setdefault(ch, [])
            bus.subscribe(ch, lambda d, t, ch=ch: self._add(ch, d, t))
        return self

    def _add(self, channel: str, data: bytes, t: float) -> None:
        with self.lock:
            self.records[channel].append(Record(t, time.time(), data))

    def get(self, channel: str, msg_type: type | None = None) -> list:
        with self.lock:
            recs = list(self.records[channel])
        return recs if msg_type is None else [(r, msg_type.decode(r.data)) for r in recs]


@dataclass
class Cell:
    bus: Bus
    driver: FakeDriver


@pytest.fixture
def make_cell(tmp_path: Path) -> Iterator:
    """make_cell(config=None, log=True, start=True) -> Cell: a fake driver on a shared memq bus
    (memq is one instance's loopback, so driver and robot share the Bus)."""
    cells: list[Cell] = []

    def make(config: FakeDriverConfig | None = None, log: bool = True, start: bool = True) -> Cell:
        log_path = tmp_path / "session.lcmlog" if log else None
        bus = Bus("memq://", log_path=log_path, realtime_priority=RT_PRIORITY)
        driver = FakeDriver(
            bus, replace(config or FakeDriverConfig(), realtime_priority=RT_PRIORITY)
        )
        bus.start()
        if start:
            driver.start()
        cell = Cell(bus, driver)
        cells.append(cell)
        return cell

    # The test's thread runs real-time too (it shares the GIL with the cell's), and the suite's
    # heap is frozen: a full collection of it stalls every thread past the 50 ms watchdog.
    with realtime(RT_PRIORITY), frozen_heap():
        yield make
        for cell in cells:
            cell.driver.close()
            cell.bus.close()


@pytest.fixture
def cell(make_cell) -> Cell:
    return make_cell()


@pytest.fixture
def robot(cell: Cell) -> Iterator[LcmRobot]:
    r = LcmRobot(ROBOT_CONFIG, bus=cell.bus).connect()
    yield r
    r.close()


class Netns:
    """A fresh network namespace with loopback up and a multicast route on it; `popen` runs a
    command inside (nsenter). Root only."""

    def __init__(self) -> None:
        setup = (
            "ip link set lo up && ip route add 224.0.0.0/4 dev lo && echo ready && exec sleep 600"
        )
        self._holder = subprocess.Popen(
            ["unshare", "--net", "sh", "-c", setup], stdout=subprocess.PIPE, text=True
        )
        line = self._holder.stdout.readline() if self._holder.stdout else ""
        if line.strip() != "ready":
            self._holder.kill()
            raise RuntimeError("could not set up the network namespace")
        self.procs: list[subprocess.Popen] = []

    def argv(self, *cmd: str) -> list[str]:
        return ["nsenter", f"--net=/proc/{self._holder.pid}/ns/net", *cmd]

    def popen(self, *cmd: str, **kw) -> subprocess.Popen:
        kw.setdefault("cwd", REPO)
        kw.setdefault("env", {**os.environ, "PYTHONUNBUFFERED": "1"})
        proc = subprocess.Popen(self.argv(*cmd), **kw)
        self.procs.append(proc)
        return proc

    def python(self, *args: str, **kw) -> subprocess.Popen:
        return self.popen(sys.executable, *args, **kw)

    def close(self) -> None:
        for proc in self.procs:
            if proc.poll() is None:
                proc.terminate()
                try:
                    proc.wait(5)
                except subprocess.TimeoutExpired:
                    proc.kill()
        self._holder.kill()
        self._holder.wait()


@pytest.fixture
def netns() -> Iterator[Netns]:
    if os.geteuid() != 0:
        pytest.skip("cross-process LCM tests need root for a private network namespace")
    if not (shutil.which("unshare") and shutil.which("nsenter") and shutil.which("ip")):
        pytest.skip("cross-process LCM tests need unshare, nsenter and ip (util-linux, iproute2)")
    ns = Netns()
    yield ns
    ns.close()
