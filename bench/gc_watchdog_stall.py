"""Why a connector session freezes the heap (worker/hardware/realtime.py `frozen_heap`): a full
garbage collection stops every thread, and in a process holding a test suite's or an app's heap
it lasts longer than the 50 ms watchdog window, so a healthy simulated cell e-stops.

    .venv/bin/python bench/gc_watchdog_stall.py [--objects 3000000]

Prints the full-collection time of the imported stack and of the padded heap, then runs the
same 1 s session (in-process memq cell, a full collection every 0.1 s) without and with the
heap frozen, and whether each ended in an e-stop.
"""

from __future__ import annotations

import argparse
import contextlib
import gc
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

import app.main  # noqa: E402, F401 - the app's imports, as a test process has them
import worker.runner  # noqa: E402, F401 - and the worker's
from worker.hardware.bus import Bus  # noqa: E402
from worker.hardware.fake_driver import FakeDriver, FakeDriverConfig  # noqa: E402
from worker.hardware.lcm_robot import LcmRobot, LcmRobotConfig  # noqa: E402
from worker.hardware.realtime import frozen_heap, realtime  # noqa: E402
from worker.hardware.safety import EStopped  # noqa: E402

RT = 10


def full_collection_s() -> float:
    t = time.perf_counter()
    gc.collect()
    return time.perf_counter() - t


def session(freeze: bool) -> str:
    """A 1 s session of small steps with a full collection every 10 commands."""
    with realtime(RT), frozen_heap() if freeze else contextlib.nullcontext():
        bus = Bus("memq://", realtime_priority=RT)
        driver = FakeDriver(bus, FakeDriverConfig(realtime_priority=RT))
        bus.start()
        driver.start()
        try:
            with LcmRobot(LcmRobotConfig(realtime_priority=RT), bus=bus) as robot:
                target = robot.command
                for i in range(100):
                    target[[0, 7]] += 0.002
                    robot.apply(target, 0.01)
                    if i % 10 == 0:
                        gc.collect()
            return "no e-stop"
        except EStopped as err:
            return f"e-stop: {err}"
        finally:
            driver.close()
            bus.close()


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--objects", type=int, default=3_000_000, help="heap padding (lists)")
    args = ap.parse_args()
    print(f"imported stack: {len(gc.get_objects()):,} objects, full collection "
          f"{full_collection_s() * 1e3:.0f} ms")  # fmt: skip
    padding = [[i] for i in range(args.objects)]
    print(f"padded heap: {len(gc.get_objects()):,} objects, full collection "
          f"{full_collection_s() * 1e3:.0f} ms")  # fmt: skip
    for freeze in (False, True):
        print(f"session, heap {'frozen' if freeze else 'not frozen'}: {session(freeze)}")
    del padding


if __name__ == "__main__":
    main()
