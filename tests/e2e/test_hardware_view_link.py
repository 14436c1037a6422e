"""Headless Chromium: the Hardware page's teleop view has the "open the 3D view in its own tab"
link (viser.js), shown with the view, pointing at its URL, and gone once the session ends.
The teleop and replay pages' links are checked in test_teleop_page.py."""

from __future__ import annotations

import httpx
import pytest

from tests.e2e.test_teleop_page import assert_view_link
from tests.hardware.conftest import RT_PRIORITY

pytestmark = pytest.mark.e2e


def test_hardware_teleop_view_link(system, browser_page):
    url, page = system.url, browser_page
    page.goto(f"{url}/hardware")
    link = page.locator("#hw-frame-link")
    assert link.is_hidden()
    params = {"mode": "teleop", "simulated": True, "realtime_priority": RT_PRIORITY,
              "status_timeout_ms": 100.0, "teleop_hz": 100.0}  # fmt: skip
    r = httpx.post(f"{url}/api/jobs", json={"kind": "hardware_session", "params": params})
    assert r.status_code == 201, r.text
    job_id = r.json()["id"]
    page.wait_for_selector("#hw-frame:not([hidden])", timeout=120_000)
    page.frame_locator("#hw-frame").locator("canvas").first.wait_for(timeout=60_000)
    assert_view_link(page, "hw-frame")
    r = httpx.post(f"{url}/api/jobs/{job_id}/cancel", timeout=10)
    assert r.status_code == 200, r.text
    page.wait_for_function(
        "() => document.getElementById('hw-job').textContent === 'none'", timeout=90_000
    )
    assert link.is_hidden() and link.get_attribute("href") is None
