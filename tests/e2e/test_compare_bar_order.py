"""Headless Chromium: the comparison page draws its outcome bars top to bottom in the order of
its table's rows (Plotly lays horizontal bar categories out bottom-up unless told otherwise),
so the first row's run is the top bar, on the seeded runs of test_evaluation_pages."""

from __future__ import annotations

import pytest

from tests.e2e.conftest import screenshot
from tests.e2e.test_evaluation_pages import _seed

pytestmark = pytest.mark.e2e


def test_success_bars_follow_the_table_rows(settings, live_app, browser_page):
    _seed(settings.data_dir)
    page = browser_page
    errors: list[str] = []
    page.on("pageerror", lambda err: errors.append(str(err)))
    page.goto(f"{live_app.url}/evaluation/compare?runs=3,1,2")
    page.wait_for_selector("#success-bars .errorbar path", state="attached", timeout=30_000)
    rows = page.locator("#compare-table tbody tr td:first-child").all_inner_texts()
    assert len(rows) == 3 and len(set(rows)) == 3
    # the bars' labels as drawn, top to bottom on the screen
    ticks = page.evaluate(
        """() => [...document.querySelectorAll('#success-bars .yaxislayer-above .ytick text')]
          .map(t => [t.getBoundingClientRect().top, t.textContent])
          .sort((a, b) => a[0] - b[0]).map(x => x[1])"""
    )
    assert ticks == rows
    # and each run's bars sit at its label's height: run of row i has the i-th highest bars
    bar_tops = page.evaluate(
        """() => { const div = document.getElementById('success-bars');
          const ya = div._fullLayout.yaxis;
          return div.data[0].y.map(label => [label, ya.l2p(ya.d2l(label))]); }"""
    )
    assert [label for label, _ in sorted(bar_tops, key=lambda x: x[1])] == rows
    screenshot(page, "compare_bar_order")
    assert not errors, errors
