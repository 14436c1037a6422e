"""A real browser generates a small dataset in a named world from the form and browses it."""

from __future__ import annotations

import pytest

from tests.e2e.conftest import screenshot

pytestmark = pytest.mark.e2e


def test_generate_from_form_then_browse_episodes_and_plot(system, browser_page):
    page = browser_page
    page.goto(f"{system.url}/datasets")
    page.fill("#gen-name", "e2e-demos")
    page.fill("#gen-n", "1")
    page.fill("#gen-seed", "11")
    page.select_option("#gen-world", "firm-16N")
    page.click("#gen-submit")
    page.wait_for_selector("#dataset-jobs tr[data-job-id]", timeout=10_000)
    # the page reloads itself when the job succeeds and lists the new dataset
    page.wait_for_selector("#datasets-table a:has-text('e2e-demos')", timeout=300_000)
    row = page.locator("#datasets-table tr", has=page.locator("a:has-text('e2e-demos')"))
    assert row.locator(".world-label").inner_text() == "firm-16N (16 N)"
    page.click("#datasets-table a:has-text('e2e-demos')")
    page.wait_for_selector("#episodes-table tr[data-episode-id]", timeout=10_000)
    # the dataset's world: its label, and the full config in a folded block
    assert page.locator("#world .world-label").inner_text() == "firm-16N (16 N)"
    page.click("#world summary")
    assert '"finger_force_n": 16.0' in page.locator("#world .world-config").inner_text()
    assert page.locator("#episodes-table tr[data-episode-id]").count() == 1
    # plotly draws the episode's joints and constraint error
    page.wait_for_selector("#episode-plot .main-svg", timeout=30_000)
    assert page.locator("#episode-plot .scatterlayer .trace").count() >= 14
    page.wait_for_function(
        "() => { const i = document.querySelector('#episodes-table img.thumb');"
        " return i && i.complete && i.naturalWidth > 0; }",
        timeout=10_000,
    )
    # edit a label through the UI and see it stick after a reload
    row = page.locator("#episodes-table tr[data-episode-id]").first
    row.locator(".lbl-tags").fill("push, e2e")
    row.locator(".lbl-save").click()
    page.wait_for_selector("#notice.info", timeout=10_000)
    page.reload()
    assert page.locator(".lbl-tags").first.input_value() == "push, e2e"
    screenshot(page, "dataset_page")


def test_bad_generate_params_show_the_field(system, browser_page):
    page = browser_page
    page.goto(f"{system.url}/datasets")
    page.fill("#gen-n", "0")
    page.click("#gen-submit")
    notice = page.locator("#notice")
    notice.wait_for(state="visible", timeout=10_000)
    assert "n_episodes" in notice.inner_text()
