"""Test-only policies for the Ray tests, importable by Ray worker processes: a trial that
stalls (so a test can kill its process or node, or cancel it) and reports where it runs."""

from __future__ import annotations

import os
import time
from pathlib import Path

from worker.evaluation.baselines import HoldPolicy

STALL_S = 600.0  # far longer than any test: a stalled trial ends only by kill or cancel


def _stall() -> None:
    deadline = time.monotonic() + STALL_S
    while time.monotonic() < deadline:
        time.sleep(0.05)


def _where() -> str:
    """'<pid> <ray node id>' of this process."""
    import ray

    return f"{os.getpid()} {ray.get_runtime_context().get_node_id()}"


class StallOncePolicy(HoldPolicy):
    """HoldPolicy whose trial with `stall_seed` writes '<pid> <node id>' to `marker` and
    stalls, the first time only (the marker remembers it across processes and nodes)."""

    name = "stall-once"

    def __init__(self, stall_seed: int, marker: str) -> None:
        super().__init__()
        self.stall_seed = stall_seed
        self.marker = Path(marker)

    def reset(self, seed: int) -> None:
        super().reset(seed)
        if seed == self.stall_seed and not self.marker.exists():
            tmp = self.marker.with_suffix(".tmp")
            tmp.write_text(_where())
            tmp.replace(self.marker)
            _stall()


class StallPolicy(HoldPolicy):
    """HoldPolicy whose every trial writes `started_dir/<seed>` ('<pid> <node id>') at its
    reset and then stalls."""

    name = "stall"

    def __init__(self, started_dir: str) -> None:
        super().__init__()
        self.started_dir = Path(started_dir)

    def reset(self, seed: int) -> None:
        super().reset(seed)
        (self.started_dir / str(seed)).write_text(_where())
        _stall()
