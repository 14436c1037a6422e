"""`python -m worker` sets OpenMP to wait passively before torch loads (busy-waiting threads
on a machine with no free core made a training step 20-25x slower), and keeps an explicit
setting."""

from __future__ import annotations

import os
import subprocess
import sys

from tests.conftest import REPO

PROBE = (
    "import runpy, sys, os\n"
    "sys.argv = ['worker', '--help']\n"
    "try:\n"
    "    runpy.run_module('worker', run_name='__main__')\n"
    "except SystemExit:\n"
    "    pass\n"
    "import torch  # loaded after the entry point, as the jobs load it\n"
    "print('OMP', os.environ.get('OMP_WAIT_POLICY'))\n"
)


def _policy(env_value: str | None) -> str:
    env = {k: v for k, v in os.environ.items() if k != "OMP_WAIT_POLICY"}
    if env_value is not None:
        env["OMP_WAIT_POLICY"] = env_value
    out = subprocess.run([sys.executable, "-c", PROBE], cwd=REPO, env=env, capture_output=True,
                         text=True, timeout=120, check=True)  # fmt: skip
    return [line for line in out.stdout.splitlines() if line.startswith("OMP ")][-1]


def test_the_worker_entry_point_sets_passive_waiting_unless_told_otherwise() -> None:
    assert _policy(None) == "OMP PASSIVE"
    assert _policy("ACTIVE") == "OMP ACTIVE"
