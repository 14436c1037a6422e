"""Browser fixtures: the whole system (`python -m app serve`: app + worker) on a free port,
and headless Debian Chromium driven by Playwright. Screenshots go to test-artifacts/."""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
import tempfile
from collections.abc import Iterator
from pathlib import Path

import httpx
import pytest

from tests.conftest import REPO, free_port, wait_until, worker_env

CHROMIUM = os.environ.get("CLAB_CHROMIUM", "/usr/bin/chromium")
CHROMIUM_ARGS = [
    "--no-sandbox",
    "--disable-gpu",
    "--disable-background-networking",
    "--disable-component-update",
    "--no-first-run",
    "--disable-sync",
    "--enable-unsafe-swiftshader",
]
ARTIFACTS = REPO / "test-artifacts"


class RunningSystem:
    def __init__(self, data_dir: Path, workers: int = 1) -> None:
        self.port = free_port()
        self.data_dir = data_dir
        env = worker_env(data_dir, CLAB_PORT=str(self.port), CLAB_HOST="127.0.0.1")
        self.proc = subprocess.Popen(
            [sys.executable, "-m", "app", "serve", "--workers", str(workers)],
            cwd=REPO,
            env=env,
            stdout=subprocess.DEVNULL,
            stderr=subprocess.DEVNULL,
        )

    @property
    def url(self) -> str:
        return f"http://127.0.0.1:{self.port}"

    def wait_ready(self) -> None:
        def up() -> bool:
            if self.proc.poll() is not None:
                raise AssertionError(f"server exited with {self.proc.returncode}")
            try:
                return httpx.get(f"{self.url}/api/health", timeout=1).status_code == 200
            except httpx.HTTPError:
                return False

        wait_until(up, timeout=300, what="app to serve")

    def stop(self) -> None:
        if self.proc.poll() is None:
            self.proc.terminate()
            try:
                self.proc.wait(timeout=30)
            except subprocess.TimeoutExpired:
                self.proc.kill()


@pytest.fixture
def system(data_dir: Path) -> Iterator[RunningSystem]:
    sysm = RunningSystem(data_dir)
    try:
        sysm.wait_ready()
        yield sysm
    finally:
        sysm.stop()


@pytest.fixture
def browser_page():
    if not Path(CHROMIUM).exists():
        pytest.fail(f"Chromium not found at {CHROMIUM}: `apt-get install chromium` (see .ci/run)")
    from playwright.sync_api import sync_playwright

    profile = tempfile.mkdtemp(prefix="clab-chromium-")
    with sync_playwright() as pw:
        context = pw.chromium.launch_persistent_context(
            profile, executable_path=CHROMIUM, headless=True, args=CHROMIUM_ARGS
        )
        page = context.new_page()
        try:
            yield page
        finally:
            context.close()
            shutil.rmtree(profile, ignore_errors=True)


def screenshot(page, name: str) -> Path:
    ARTIFACTS.mkdir(exist_ok=True)
    path = ARTIFACTS / f"{name}.png"
    page.screenshot(path=str(path), full_page=True)
    return path
