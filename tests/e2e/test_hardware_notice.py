"""Headless Chromium on the whole system: the Hardware page's notice about the session it
started says the session's current state. It used to keep launchJob's "Job N (hardware_session)
queued" line on screen while the session streamed; now it reads "Session #N running: <the
connector's status>" while it runs (the same status the page shows beside the session) and
"Session #N ended (...)" with the job's final state once the e-stop ended it."""

from __future__ import annotations

import json

import httpx
import pytest

from tests.conftest import wait_until
from tests.e2e.conftest import screenshot
from tests.hardware.conftest import RT_PRIORITY

pytestmark = pytest.mark.e2e


def test_the_session_notice_follows_the_job(system, browser_page):
    url, page = system.url, browser_page
    errors: list[str] = []
    page.on("pageerror", lambda err: errors.append(str(err)))

    def with_priority(route) -> None:  # noqa: ANN001
        """The form's request, with the cycle threads' real-time priority the hardware tests
        use (a busy host stalls the simulated drivers' 5 ms loop past the watchdog)."""
        body = json.loads(route.request.post_data or "{}")
        if route.request.method == "POST" and body.get("kind") == "hardware_session":
            body["params"]["realtime_priority"] = RT_PRIORITY
            route.continue_(post_data=json.dumps(body))
        else:
            route.continue_()

    page.route("**/api/jobs", with_priority)
    page.goto(f"{url}/hardware")
    page.check("#hw-sim")
    page.fill("#hw-timeout", "100")
    page.click("#hw-start")
    page.wait_for_function(
        "() => / \\(running\\)$/.test(document.getElementById('hw-job').textContent)"
        " && document.getElementById('hw-status').textContent === 'streaming'",
        timeout=120_000,
    )
    job_id = int(page.locator("#hw-job").inner_text().split()[0].lstrip("#"))
    seen = page.evaluate(
        "() => [document.getElementById('notice').textContent,"
        " document.getElementById('hw-status').textContent]"
    )
    assert seen == [f"Session #{job_id} running: streaming", "streaming"], seen
    assert "queued" not in seen[0]
    screenshot(page, "hardware_notice_running")

    page.click("#hw-estop")
    final = wait_until(
        lambda: (
            (j := httpx.get(f"{url}/api/jobs/{job_id}", timeout=10).json())["state"]
            not in ("queued", "running")
            and j
        ),
        timeout=90,
        what="the session to end after the e-stop",
    )
    stopped = (final["result"] or {}).get("stopped")
    want = f"Session #{job_id} ended ({final['state']}{f': {stopped}' if stopped else ''})"
    notice = page.locator("#notice")
    notice.filter(has_text=want).wait_for(timeout=30_000)
    assert notice.inner_text() == want
    assert page.locator("#hw-job").inner_text() == "none"
    screenshot(page, "hardware_notice_ended")
    assert not errors, errors
