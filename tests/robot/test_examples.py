"""The numbered example runs and reports an exact lock."""

from __future__ import annotations

import pathlib
import subprocess
import sys

ROOT = pathlib.Path(__file__).resolve().parents[2]


def test_example_01_ik_runs():
    out = subprocess.run(
        [sys.executable, str(ROOT / "examples" / "01_ik.py")],
        capture_output=True, text=True, timeout=120, check=True,
    )  # fmt: skip
    assert "ik_all: OK" in out.stdout
    assert "far target: out of reach" in out.stdout
    err = float(out.stdout.split("lock error ")[1].split(" m")[0])
    assert err < 1e-10
