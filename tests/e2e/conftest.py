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
        self.log = data_dir / "server.log"  # shown with a failing test's report (hook below)
        with self.log.open("wb") as log:
            self.proc = subprocess.Popen(
                [sys.executable, "-m", "app", "serve", "--workers", str(workers)],
                cwd=REPO,
                env=env,
                stdout=log,
                stderr=subprocess.STDOUT,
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


@pytest.hookimpl(hookwrapper=True)
def pytest_runtest_makereport(item, call):  # noqa: ANN001, ANN201
    """A failing browser test's report also shows where the page was, what it said, and the
    end of the server's log: a flake on a loaded CI machine is then diagnosable from the log."""
    outcome = yield
    report = outcome.get_result()
    if report.when != "call" or not report.failed:
        return
    page, sysm = item.funcargs.get("browser_page"), item.funcargs.get("system")
    if page is not None:
        try:
            text = page.locator("body").inner_text(timeout=2_000)[:2_000]
            report.sections.append(("page", f"{page.url}\n{text}"))
        except Exception as err:  # noqa: BLE001 - a diagnostic must not mask the failure
            report.sections.append(("page", f"unreadable: {err}"))
    if isinstance(sysm, RunningSystem) and sysm.log.exists():
        tail = sysm.log.read_text(errors="replace").splitlines()[-60:]
        report.sections.append(("server log (last 60 lines)", "\n".join(tail)))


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
