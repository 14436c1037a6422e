"""A real browser launches jobs from the Jobs page and watches their progress bars finish."""

from __future__ import annotations

import re

import pytest

from tests.e2e.conftest import screenshot

pytestmark = pytest.mark.e2e


def test_jobs_page_noop_and_selftest_run_to_done(system, browser_page):
    page = browser_page
    page.goto(f"{system.url}/jobs")
    assert page.locator("nav a[data-nav='jobs']").get_attribute("class") == "active"

    page.select_option("#job-kind", "noop")
    page.fill("#job-seconds", "1.5")
    page.click("#job-submit")
    row = page.locator("#jobs-table tbody tr[data-job-id]").first
    row.wait_for(timeout=10_000)
    bar = row.locator("[role=progressbar]")
    # Live progress: the bar passes through intermediate values before it reaches 100.
    page.wait_for_function(
        "() => { const b = document.querySelector('#jobs-table [role=progressbar]');"
        " return b && +b.getAttribute('aria-valuenow') > 0; }",
        timeout=30_000,
    )
    page.wait_for_selector("#jobs-table tr[data-state='succeeded']", timeout=60_000)
    assert bar.get_attribute("aria-valuenow") == "100"
    created = row.locator(".job-created").inner_text()  # ISO UTC, as the other pages write it
    assert re.fullmatch(r"\d{4}-\d\d-\d\d \d\d:\d\d:\d\d UTC", created), created

    page.select_option("#job-kind", "selftest")
    page.click("#job-submit")
    page.wait_for_selector("#jobs-table tbody tr[data-state='succeeded'] >> nth=1", timeout=120_000)
    newest = page.locator("#jobs-table tbody tr").first
    assert newest.get_attribute("data-state") == "succeeded"
    text = newest.inner_text()
    for name in ("torch", "pinocchio", "pybullet", "viser"):
        assert name in text
    screenshot(page, "jobs_page")


def test_bad_input_shows_a_notice_and_queues_nothing(system, browser_page):
    page = browser_page
    page.goto(f"{system.url}/jobs")
    page.select_option("#job-kind", "noop")
    page.fill("#job-seconds", "-4")
    page.click("#job-submit")
    notice = page.locator("#notice")
    notice.wait_for(state="visible", timeout=10_000)
    assert "seconds" in notice.inner_text()
    assert page.locator("#jobs-table tbody tr[data-job-id]").count() == 0
