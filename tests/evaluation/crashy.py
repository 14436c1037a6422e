"""Test-only policies importable by spawned pool processes."""

from __future__ import annotations

import os
from pathlib import Path

from worker.evaluation.baselines import HoldPolicy


class CrashOncePolicy(HoldPolicy):
    """HoldPolicy whose process dies (os._exit) at the reset of the trial with `crash_seed`,
    the first time only (a marker file remembers it across processes)."""

    name = "crash-once"

    def __init__(self, crash_seed: int, marker: str) -> None:
        super().__init__()
        self.crash_seed = crash_seed
        self.marker = Path(marker)

    def reset(self, seed: int) -> None:
        super().reset(seed)
        if seed == self.crash_seed and not self.marker.exists():
            self.marker.write_text("crashed")
            os._exit(3)
