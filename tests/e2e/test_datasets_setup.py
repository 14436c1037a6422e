"""Set-up a new user meets before the Datasets page: the API page renders from the app's own
Swagger UI copy with no request leaving the machine, inside the app's nav (a way back); and
tools/ensure_browser.sh finds a browser or names the command that installs one."""

from __future__ import annotations

import os
import subprocess
from urllib.parse import urlparse

import pytest

from tests.conftest import REPO
from tests.e2e.conftest import screenshot

pytestmark = pytest.mark.e2e
SCRIPT = REPO / "tools" / "ensure_browser.sh"


def test_api_docs_are_local_and_inside_the_nav(system, browser_page):
    page = browser_page
    hosts: set[str] = set()
    page.on("request", lambda r: hosts.add(urlparse(r.url).hostname or ""))
    page.goto(f"{system.url}/docs")
    page.wait_for_selector("#swagger-ui .opblock", timeout=30_000)
    assert hosts == {"127.0.0.1"}, hosts  # no CDN
    assert page.locator("#swagger-ui .opblock-summary-path:has-text('/api/jobs')").count() >= 1
    api = page.locator("nav a[data-nav='docs']")
    assert "active" in api.get_attribute("class")
    page.locator("nav a[data-nav='datasets']").click()  # the way back
    page.wait_for_url(f"{system.url}/datasets")
    page.go_back()
    page.wait_for_selector("#swagger-ui .opblock", timeout=30_000)
    screenshot(page, "api_docs")


def _run(env: dict[str, str]) -> subprocess.CompletedProcess:
    return subprocess.run(
        [str(SCRIPT), str(REPO / ".venv/bin/python")],
        env={**os.environ, **env},
        capture_output=True,
        text=True,
        timeout=60,
    )


def test_ensure_browser_prints_the_browser_it_finds(tmp_path):
    fake = tmp_path / "chromium"
    fake.write_text("#!/bin/sh\n")
    fake.chmod(0o755)
    r = _run({"CLAB_CHROMIUM": "", "CLAB_BROWSER_CANDIDATES": f"/nonexistent {fake}"})
    assert r.returncode == 0 and r.stdout.strip() == str(fake)
    r = _run({"CLAB_CHROMIUM": str(fake), "CLAB_BROWSER_CANDIDATES": ""})
    assert r.returncode == 0 and r.stdout.strip() == str(fake)


def test_ensure_browser_names_the_install_command_when_it_cannot(tmp_path):
    r = _run(
        {"CLAB_CHROMIUM": str(tmp_path / "gone"), "CLAB_BROWSER_CANDIDATES": "/nonexistent",
         "CLAB_BROWSER_NO_INSTALL": "1"}
    )  # fmt: skip
    assert r.returncode == 1 and r.stdout == ""
    assert "is not an executable" in r.stderr
    assert "apt-get install -y chromium" in r.stderr
    assert "-m playwright install chromium" in r.stderr
