"""Headless Chromium: start a teleop session from the Teleop page, see the viser view connect
and its controls, open the view in its own tab from the page's link, toggle the lock in the
viser GUI and see the status change, move the follower's elbow slider while locked and see its
commanded elbow change, record an episode from the GUI, stop the session (the link goes), then
open that episode's replay from the dataset page (its link too)."""

from __future__ import annotations

import re

import pytest

from tests.e2e.conftest import screenshot

pytestmark = pytest.mark.e2e


def assert_view_link(page, frame_id: str) -> None:
    """The page's "own tab" link is shown, points at the iframe's URL, and opens the view."""
    link = page.locator(f"#{frame_id}-link")
    assert link.is_visible() and link.inner_text() == "open the 3D view in its own tab"
    src = page.locator(f"#{frame_id}").get_attribute("src")
    assert src and link.get_attribute("href") == src and link.get_attribute("target") == "_blank"
    with page.expect_popup() as popup:
        link.click()
    tab = popup.value
    tab.locator("canvas").first.wait_for(state="visible", timeout=60_000)
    assert tab.url == src
    tab.close()


def test_teleop_session_lock_record_and_replay(system, browser_page):
    page = browser_page
    page.goto(f"{system.url}/teleop")
    page.fill("#tel-idle", "300")
    page.fill("#tel-dataset", "e2e-teleop")
    link = page.locator("#teleop-frame-link")
    assert link.is_hidden()  # no view, no link
    page.click("#teleop-start")
    page.wait_for_selector("#teleop-frame:not([hidden])", timeout=90_000)
    view = page.frame_locator("#teleop-frame")
    view.locator("canvas").first.wait_for(state="visible", timeout=60_000)
    assert_view_link(page, "teleop-frame")
    status = page.locator("#teleop-status")
    # the viser client in the iframe counts as connected on the worker side
    page.wait_for_function(
        "() => /clients [1-9]/.test(document.querySelector('#teleop-status').textContent)",
        timeout=60_000,
    )
    assert "unlocked" in status.inner_text()
    # the page's notice follows the session: no stale "queued" once it runs
    page.wait_for_function(
        "() => /^Session #\\d+ running: .*clients [1-9]/"
        ".test(document.querySelector('#notice').textContent)",
        timeout=30_000,
    )
    assert "queued" not in page.locator("#notice").inner_text()
    for label in ("left elbow psi (deg)", "right elbow psi (deg)", "Transform lock",
                  "Start recording", "Stop & save"):  # fmt: skip
        view.get_by_text(label, exact=True).first.wait_for(state="visible", timeout=30_000)

    view.get_by_text("Start recording", exact=True).click()
    page.wait_for_function(
        "() => /rec [1-9]/.test(document.querySelector('#teleop-status').textContent)",
        timeout=30_000,
    )
    # click, not check(): viser's checkbox shows the server's value, so under load it may not
    # have flipped yet when Playwright's check() looks; the status line below is what counts
    view.get_by_label("Transform lock").click()
    page.wait_for_function(
        "() => document.querySelector('#teleop-status').textContent.includes('locked (left')",
        timeout=30_000,
    )
    view.get_by_text(re.compile(r"status:.*ok · locked")).wait_for(timeout=30_000)
    # the follower's (right) elbow slider while locked: 20 keyboard steps of 0.5 deg
    elbows = view.get_by_text(re.compile(r"elbow psi \(commanded\)"))
    elbows.wait_for(timeout=30_000)
    assert "right 90.0 deg" in elbows.inner_text()
    view.get_by_role("slider").nth(1).focus()
    for _ in range(20):
        page.keyboard.press("ArrowRight")
    view.get_by_text(re.compile(r"elbow psi \(commanded\): left 90\.0 deg, right 100\.0 deg")
                     ).wait_for(timeout=30_000)  # fmt: skip
    view.get_by_text(re.compile(r"status:.*ok · locked")).wait_for(timeout=30_000)
    page.wait_for_function(
        "() => /rec ([2-9]\\d|1\\d)/.test(document.querySelector('#teleop-status').textContent)",
        timeout=30_000,
    )
    view.get_by_text("Stop & save", exact=True).click()
    view.get_by_text(re.compile(r"saved episode 0 \(\d+ steps\)")).wait_for(timeout=30_000)
    screenshot(page, "teleop_page")

    page.click("#teleop-stop")
    page.wait_for_function(
        "() => document.querySelector('#teleop-job').textContent === 'none'", timeout=30_000
    )
    assert link.is_hidden() and link.get_attribute("href") is None
    page.goto(f"{system.url}/datasets")
    page.click("#datasets-table a:has-text('e2e-teleop')")
    page.wait_for_selector("#episodes-table tr[data-episode-id]", timeout=10_000)
    page.click("#episodes-table a.replay-link")
    page.wait_for_selector("#replay-frame:not([hidden])", timeout=90_000)
    replay = page.frame_locator("#replay-frame")
    replay.locator("canvas").first.wait_for(state="visible", timeout=60_000)
    replay.get_by_text("Playing", exact=True).wait_for(timeout=30_000)
    replay.get_by_text(re.compile(r"e2e-teleop · episode 0")).wait_for(timeout=30_000)
    assert_view_link(page, "replay-frame")
    screenshot(page, "replay_page")
    page.click("#replay-stop")
