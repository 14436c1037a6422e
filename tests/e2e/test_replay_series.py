"""Headless Chromium on the whole system (app + worker): an episode's replay page plots the
episode's recorded series under the viser view, from its summary.json, as the dataset page
does (joints per arm, measured and commanded constraint error, curvature), and the plots' time
cursor follows the replay: moving the view's step slider or playing it (driven here through
viser's own websocket messages, as the view's browser client sends them) moves the cursor to
the step's time. An episode without a summary says so in words."""

from __future__ import annotations

import httpx
import pytest

from tests.conftest import wait_until
from tests.data.test_lerobot_jobs import add_dataset
from tests.e2e.conftest import screenshot
from tests.e2e.test_dataset_visualizer import HZ, PANELS, _cursor, _error_traces, _with_summaries
from tests.teleop.viser_client import ViserClient
from worker.data import artifacts

pytestmark = pytest.mark.e2e


def _cursor_at(t: float) -> str:
    """A JS predicate: every shown plot's cursor is at t (the page moved it)."""
    return (
        "() => ['" + "','".join(PANELS) + "'].every(id => { const d = document.getElementById(id);"
        " const s = d.layout && d.layout.shapes; return s && Math.abs(s[s.length - 1].x0 - "
        f"{t}) < 1e-6; }})"
    )


def test_replay_plots_follow_the_replay_time(settings, system, browser_page):
    url, page = system.url, browser_page
    ds_id = add_dataset(settings, "replay-series", (), include=(True, True))
    summaries = _with_summaries(settings, ds_id, "replay-series")
    eps = httpx.get(f"{url}/api/datasets/{ds_id}/episodes", timeout=10).json()
    errors: list[str] = []
    page.on("pageerror", lambda err: errors.append(str(err)))

    page.goto(f"{url}/replay/episodes/{eps[0]['id']}")
    page.wait_for_selector("#plot-curvature .scatterlayer .trace", timeout=30_000)
    for pid, n in zip(PANELS, (7, 7, 4, 1), strict=True):
        assert page.locator(f"#{pid} .scatterlayer .trace").count() == n, pid
    s0 = summaries[0]
    assert [t["y"] for t in _error_traces(page)] == [
        s0["measured_pos_err_cm"], s0["measured_rot_err_deg"], s0["pos_err_cm"], s0["rot_err_deg"]
    ]  # fmt: skip
    assert page.locator("#no-plots").is_hidden()

    page.wait_for_selector("#replay-frame:not([hidden])", timeout=120_000)
    job_id = int(page.locator("#replay-job").inner_text().split()[0].lstrip("#"))

    def session() -> dict:
        return httpx.get(f"{url}/api/teleop/sessions/{job_id}", timeout=10).json()

    first = wait_until(
        lambda: (s := session())["t"] is not None and s, timeout=60, what="a published time"
    )
    assert first["t"] == 0.0  # the replay opens at its first step
    page.wait_for_function(_cursor_at(0.0), timeout=30_000)

    client = ViserClient(first["url"])
    try:
        wait_until(lambda: {"Step", "Playing"} <= set(client.labels), timeout=30, what="GUI")
        k = 25
        client.set_gui(client.labels["Step"], k)
        want = s0["t"][k]
        assert want == pytest.approx(k / HZ)
        wait_until(
            lambda: session()["t"] == pytest.approx(want),
            timeout=30,
            what="the replay to publish the slider's time",
        )
        page.wait_for_function(_cursor_at(want), timeout=30_000)
        for pid in PANELS:  # drawn where the plot's own time axis puts that time
            cur = _cursor(page, pid)
            assert cur["name"] == "cursor" and cur["drawn"] == pytest.approx(cur["want"], abs=2)
        screenshot(page, "replay_series_cursor")
        # played, the replay advances by itself and the cursor with it
        client.set_gui(client.labels["Playing"], True)
        page.wait_for_function(
            "() => { const s = document.getElementById('plot-arm-left').layout.shapes;"
            f" return s[s.length - 1].x0 > {want} + 0.5; }}",
            timeout=30_000,
        )
    finally:
        client.close()
        httpx.post(f"{url}/api/jobs/{job_id}/cancel", timeout=10)

    # an episode without a summary: a sentence where the plots would be
    store = settings.data_dir / "datasets/replay-series/store.zarr"
    (artifacts.episode_dir(store, 1) / "summary.json").unlink()
    page.goto(f"{url}/replay/episodes/{eps[1]['id']}")
    note = page.locator("#no-plots")
    note.wait_for(state="visible", timeout=30_000)
    assert "no plot summary was written for it" in note.inner_text()
    assert page.locator("#episode-plot").is_hidden()
    assert not errors, errors
