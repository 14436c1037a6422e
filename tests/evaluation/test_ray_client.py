"""CLAB_RAY_ADDRESS=ray://host:port (Ray Client, the `ray` extra's grpcio): a local head with a
client server on a free loopback port, the scripted-baseline evaluation through it, trial for
trial the same as the local pool's.

The check runs in a fresh process (tests/evaluation/ray_client_driver.py): Ray Client keeps
per-process state that this pytest process, which runs `ray.init` drivers in other tests, would
carry into it. Ray's logs go to a directory of the test's own, and a failure shows the client
servers' logs."""

from __future__ import annotations

import json
import shutil
import subprocess
import sys
import tempfile
from pathlib import Path

from tests.conftest import REPO, worker_env
from tests.evaluation.test_ray_trials import _same_trials


def _client_server_logs(temp: Path) -> str:
    logs = sorted((temp / "session_latest" / "logs").glob("ray_client_server*"))
    return "\n".join(f"== {p.name}\n{p.read_text(errors='replace')[-3000:]}" for p in logs)


def test_scripted_baseline_through_ray_client_equals_the_local_pool(tmp_path):
    # short: Ray's socket paths must stay under the OS limit of ~107 characters
    temp = Path(tempfile.mkdtemp(prefix="clab-rc-", dir="/tmp"))
    try:
        out = subprocess.run(
            [sys.executable, "-m", "tests.evaluation.ray_client_driver", str(tmp_path), str(temp)],
            cwd=REPO, env=worker_env(tmp_path), capture_output=True, text=True, timeout=900,
        )  # fmt: skip
        assert out.returncode == 0, f"{out.stderr[-4000:]}\n{_client_server_logs(temp)}"
    finally:
        shutil.rmtree(temp, ignore_errors=True)
    got = json.loads(out.stdout.strip().splitlines()[-1])
    pool, on_ray = got["pool"], got["ray"]
    assert got["address"].startswith("ray://127.0.0.1:")
    assert got["connected"]  # the trials really went through the client
    assert on_ray["status"] == pool["status"] == "completed" and on_ray["n_done"] == 3
    assert on_ray["outcomes"] == pool["outcomes"] and on_ray["counts"] == pool["counts"]
    assert on_ray["counts"]["I"] >= 1  # the demonstrator really succeeded somewhere
    assert on_ray["error_table"] == pool["error_table"] and on_ray["restarts"] == 0
    _same_trials(tmp_path / "pool", tmp_path / "ray", 3)
