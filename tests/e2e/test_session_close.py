"""Headless Chromium: a replay job lives while its page is open and ends by itself, as
succeeded with "closed: page gone", once the page navigates away or is closed (heartbeats
stop; the pagehide beacon says so), long before its idle timeout. A replay page whose job waits
for a session slot, and the Jobs page, say why it waits."""

from __future__ import annotations

import httpx
import pytest

from tests.app.test_session_slots import synthetic_episodes
from tests.conftest import wait_until
from tests.e2e.conftest import screenshot

pytestmark = pytest.mark.e2e
HEARTBEAT_TIMEOUT_S = 4.0  # short, so the test needs no long wait; the idle timeout is 600 s


def test_replay_ends_when_its_page_goes_away(system, browser_page, data_dir):
    from control.settings import Settings

    first, second = synthetic_episodes(Settings(data_dir=data_dir), 2)
    open_then_leave(system.url, browser_page, first, "navigate away")
    open_then_leave(system.url, browser_page, second, "close the page")


def open_then_leave(url: str, page, episode_id: int, leave: str) -> None:  # noqa: ANN001
    """Open the episode's replay page on a replay job with a short heartbeat timeout, see the
    job outlive that timeout while the page is open, leave, and see the job end by itself."""

    def job() -> dict:
        return httpx.get(f"{url}/api/jobs/{job_id}", timeout=10).json()

    def beats(j: dict) -> int:
        return int(((j.get("live") or {}).get("page") or {}).get("beats", 0))

    params = {"episode_id": episode_id, "heartbeat_timeout_s": HEARTBEAT_TIMEOUT_S}
    r = httpx.post(f"{url}/api/jobs", json={"kind": "teleop_replay", "params": params})
    job_id = r.json()["id"]
    page.goto(f"{url}/replay/episodes/{episode_id}")  # the page reuses this live replay job
    page.wait_for_function(
        f"() => document.querySelector('#replay-job').textContent.startsWith('#{job_id} ')",
        timeout=30_000,
    )
    page.wait_for_selector("#replay-frame:not([hidden])", timeout=120_000)
    running = wait_until(
        lambda: (j := job())["state"] == "running" and beats(j) > 0 and j,
        timeout=120,
        what="the replay to run with its page beating",
    )
    # while the page is open the job outlives its heartbeat timeout: three more beats (3 s
    # apart) span more than HEARTBEAT_TIMEOUT_S
    wait_until(lambda: beats(job()) >= beats(running) + 3, timeout=60, what="three more beats")
    assert job()["state"] == "running"
    if leave == "navigate away":
        page.goto(f"{url}/datasets")
    else:
        page.close()
    final = wait_until(
        lambda: (j := job())["state"] != "running" and j,
        timeout=90,
        what=f"the replay to end after we {leave}",
    )
    assert final["state"] == "succeeded", final["error"]
    assert final["result"]["stopped"] == "closed: page gone"


def test_a_waiting_session_and_job_say_why(system, browser_page, data_dir):
    """`app serve --workers 1` with its 2 default session slots: a long noop holds the batch
    worker and two replays hold both slots, so a third replay page and a second noop wait."""
    from control.settings import Settings

    url, page = system.url, browser_page
    eps = synthetic_episodes(Settings(data_dir=data_dir), 3)

    def post(path: str, body: dict) -> int:
        return httpx.post(f"{url}{path}", json=body, timeout=10).json()["id"]

    def state(job_id: int) -> str:
        return httpx.get(f"{url}/api/jobs/{job_id}", timeout=10).json()["state"]

    long = post("/api/jobs", {"kind": "noop", "params": {"seconds": 600}})
    held = [
        post("/api/jobs", {"kind": "teleop_replay", "params": {"episode_id": e}}) for e in eps[:2]
    ]
    for job_id in (long, *held):
        wait_until(lambda j=job_id: state(j) == "running", timeout=180, what=f"job {job_id}")
    waiting = post("/api/jobs", {"kind": "noop", "params": {"seconds": 0}})
    page.goto(f"{url}/replay/episodes/{eps[2]}")
    status = page.locator("#replay-status")
    status.filter(has_text="waiting for a session slot: 2 of 2 in use").wait_for(timeout=30_000)
    assert page.locator("#replay-job").inner_text().endswith("(queued)")
    page.goto(f"{url}/jobs")
    row = page.locator(f"#jobs-table tr[data-job-id='{waiting}'] .job-line")
    row.filter(has_text="waiting for a worker: 1 batch job(s) running").wait_for(timeout=30_000)
    screenshot(page, "jobs_waiting")
    for job_id in (long, *held):
        httpx.post(f"{url}/api/jobs/{job_id}/cancel", timeout=10)
