"""Real-time scheduling for the threads that keep the 5 ms cycle (drake-iiwa-driver's
`--realtime`): a Python thread at normal priority on a busy host misses the watchdog's window.

Every thread of a connector process that runs Python wants the same treatment, not only the
bus thread: a normal-priority thread preempted while it holds the GIL stalls the real-time ones
behind it (priority inversion), which is how a 50 ms gap appears on a loaded host.

The cyclic garbage collector is the other stall: a full collection stops every thread while it
scans the heap, and in a process that has imported the whole stack (torch, PyBullet, the app)
that scan takes longer than the watchdog's window. `frozen_heap` takes what already exists out of
the collector's scans for the duration of a session.
"""

from __future__ import annotations

import gc
import os
import warnings
from collections.abc import Iterator
from contextlib import contextmanager


def make_realtime(priority: int | None) -> bool:
    """Put the calling thread under SCHED_FIFO at `priority` (None: leave it); False, with a
    warning, where the OS refuses (not root, or no RT scheduling)."""
    if priority is None:
        return False
    try:
        os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(priority))
    except (AttributeError, OSError) as err:
        warnings.warn(f"real-time priority {priority} refused: {err}", stacklevel=2)
        return False
    return True


@contextmanager
def realtime(priority: int | None) -> Iterator[bool]:
    """`make_realtime` for the calling thread for the duration of the block, then back."""
    policy, param = os.sched_getscheduler(0), os.sched_getparam(0)
    changed = make_realtime(priority)
    try:
        yield changed
    finally:
        if changed:
            os.sched_setscheduler(0, policy, param)


@contextmanager
def frozen_heap() -> Iterator[None]:
    """Move every object alive now to the collector's permanent generation for the block (so a
    full collection only scans what the block allocates), then hand them back; garbage among them
    waits for the next collection after the block."""
    gc.freeze()
    try:
        yield
    finally:
        gc.unfreeze()
