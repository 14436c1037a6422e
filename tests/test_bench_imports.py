"""Every benchmark script imports: `make bench` runs them all, and nothing else in the suite
executes them, so a moved name (a config class that left control.vocab) would break the
benchmarks silently. Loading a module runs its imports and definitions, not its `main()`."""

from __future__ import annotations

import runpy
from pathlib import Path

import pytest

BENCH = Path(__file__).resolve().parents[1] / "bench"


@pytest.mark.parametrize("script", sorted(p.name for p in BENCH.glob("*.py")))
def test_benchmark_script_imports(script: str) -> None:
    namespace = runpy.run_path(str(BENCH / script), run_name="bench_import_check")
    assert callable(namespace.get("main")), f"{script} has no main()"
