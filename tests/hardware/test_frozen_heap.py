"""`frozen_heap`: the objects alive at entry leave the collector's scans for the block and come
back after it, so a garbage cycle from before the block is still collected afterwards."""

from __future__ import annotations

import gc
import weakref

from worker.hardware.realtime import frozen_heap


class _Node:
    def __init__(self) -> None:
        self.me = self  # a reference cycle: only the cyclic collector frees it


def test_objects_alive_at_entry_are_frozen_for_the_block_only() -> None:
    gc.disable()  # no automatic collection between the steps below
    try:
        _check_freeze_and_thaw()
    finally:
        gc.enable()


def _check_freeze_and_thaw() -> None:
    before = gc.get_freeze_count()
    cycle = _Node()
    alive = weakref.ref(cycle)
    del cycle  # garbage now, but held by its own cycle until a collection
    with frozen_heap():
        assert gc.get_freeze_count() > before
        gc.collect()
        assert alive() is not None  # frozen: the full collection did not scan it
        made_inside = _Node()
        inside = weakref.ref(made_inside)
        del made_inside
        gc.collect()
        assert inside() is None  # what the block allocates is still collected
    assert gc.get_freeze_count() == before
    gc.collect()
    assert alive() is None  # handed back: the old cycle is freed after the block
