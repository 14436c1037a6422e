"""A real browser submits a one-cell study from the Studies form (after refusals of a YAML file
and of the form, each shown next to its field), follows the live grid to `succeeded` and sees
the Fig. 3-style chart drawn."""

from __future__ import annotations

import pytest

from tests.e2e.conftest import screenshot

pytestmark = pytest.mark.e2e


def test_submit_a_study_from_the_form_and_watch_it_finish(system, browser_page):
    url, page = system.url, browser_page
    page.goto(f"{url}/studies")
    page.fill("#study-name", "e2e-study")
    page.fill("#src-n", "4")
    page.fill("#src-seed", "1")
    page.select_option("#src-world", "firm-16N")
    page.fill("#study-levels", "L0=0")
    page.select_option("#train-preset", "smoke")
    page.fill("#train-overrides", '{"train.num_steps": 20, "train.checkpoint_every": 20}')
    page.fill("#eval-trials", "1")
    page.fill("#eval-duration", "5")
    page.uncheck("#study-analysis")

    bad = {
        "name": "bad.yaml",
        "mimeType": "application/yaml",
        "buffer": b"name: b\nsizes: [2, 2]\n",
    }
    page.set_input_files("#yaml-file", files=[bad])
    page.click("#yaml-submit")
    page.locator("#yaml-file + .field-error").wait_for(timeout=10_000)
    assert "distinct" in page.locator("#yaml-file + .field-error").text_content()

    page.fill("#study-sizes", "2, x")  # refused: the error sits next to the sizes field
    page.click("#study-submit")
    error = page.locator("#study-sizes + .field-error")
    error.wait_for(timeout=10_000)
    assert "integer" in error.text_content()
    assert "sizes" in page.locator("#notice").text_content()
    screenshot(page, "studies_refused")

    page.fill("#study-sizes", "2")
    page.click("#study-submit")
    page.wait_for_url("**/studies/*", timeout=30_000)
    cell = page.locator('#grid tr[data-cell="2/L0/s0"]')
    cell.wait_for(timeout=30_000)
    page.wait_for_selector("#study-state:text('succeeded')", timeout=900_000)
    page.wait_for_function("() => document.getElementById('fig3').dataset.cells === '1'")
    assert page.locator("#fig3 g.barlayer path").count() >= 1
    assert cell.get_attribute("data-state") == "succeeded"
    links = [
        cell.locator(f'[data-stage="{s}"] a.stage-link') for s in ("dataset", "train", "evaluate")
    ]
    assert [a.get_attribute("href").split("/")[1] for a in links] == [
        "datasets", "training", "evaluation"]  # fmt: skip
    assert page.locator("#outcomes-table tbody tr").count() == 1
    assert page.locator("#table1 tbody tr").count() == 1
    assert "too few cells" in page.locator("#glm-status").text_content()
    # a finished study offers neither cancel nor resume
    assert page.locator("#study-cancel").is_disabled()
    assert page.locator("#study-resume").is_disabled()
    assert "nothing to resume" in page.locator("#study-resume").get_attribute("title")
    screenshot(page, "study_detail")
