"""`make run` installs neither Ray nor PostgreSQL's driver (issue 16): `app serve` with its workers
must start, take jobs and finish them with both absent. The test shadows them with packages that
refuse to import, so any import of either, at module level or lazily on a default code path,
fails the job or the server."""

from __future__ import annotations

import signal
import subprocess
import sys
from pathlib import Path

import httpx

from tests.conftest import REPO, free_port, serving, wait_until, worker_env

BLOCKED = ("ray", "psycopg", "psycopg2")


def _shadow(root: Path) -> Path:
    for name in BLOCKED:
        pkg = root / name
        pkg.mkdir(parents=True)
        (pkg / "__init__.py").write_text(
            f"raise ImportError('{name} is not installed by make run (blocked by the test)')\n"
        )
    return root


def test_serve_runs_jobs_with_neither_ray_nor_psycopg(data_dir: Path, tmp_path: Path) -> None:
    port = free_port()
    env = worker_env(data_dir, CLAB_PORT=str(port))
    env.pop("CLAB_RAY_ADDRESS", None)
    env.pop("CLAB_DATABASE_URL", None)
    env["PYTHONPATH"] = f"{_shadow(tmp_path / 'shadow')}:{REPO}"
    probe = subprocess.run(
        [sys.executable, "-c", "import ray"], env=env, cwd=REPO, capture_output=True, text=True
    )
    assert "blocked by the test" in probe.stderr  # the shadow is what an import finds
    log_path = data_dir / "serve.log"
    serve = subprocess.Popen(
        [sys.executable, "-m", "app", "serve", "--workers", "1"], cwd=REPO, env=env,
        stdout=subprocess.DEVNULL, stderr=log_path.open("w"),
    )  # fmt: skip
    base = f"http://127.0.0.1:{port}"

    try:
        wait_until(lambda: serving(base), timeout=300, what="app to serve")
        jobs = [
            httpx.post(f"{base}/api/jobs", json={"kind": kind, "params": params}, timeout=10)
            for kind, params in (
                ("generate_demos", {"name": "no-extras", "n_episodes": 1, "seed": 3}),
                ("evaluate", {"baseline": "scripted", "n_trials": 1, "seed": 2}),
            )
        ]
        assert all(r.status_code in (200, 201) for r in jobs), [r.text for r in jobs]

        def finished() -> list[dict] | None:
            got = [httpx.get(f"{base}/api/jobs/{r.json()['id']}", timeout=10).json() for r in jobs]
            return got if all(j["state"] in ("succeeded", "failed") for j in got) else None

        final = wait_until(finished, timeout=600, interval=0.5, what="both jobs to finish")
        assert [j["state"] for j in final] == ["succeeded", "succeeded"], final
    finally:
        serve.send_signal(signal.SIGTERM)
        serve.wait(timeout=60)
    assert "blocked by the test" not in log_path.read_text()
