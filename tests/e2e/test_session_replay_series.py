"""Headless Chromium on the whole system (app + worker): a hardware session's replay page plots
the session's series under the viser view (measured joints per arm, tracking, torques, fingers,
status age beside the watchdog window), decoded by the worker from the session's LCM log, and
the plots' time cursor follows the replay's step slider. A session whose log is gone says so
in words."""

from __future__ import annotations

import httpx
import pytest

from tests.conftest import wait_until
from tests.e2e.conftest import screenshot
from tests.e2e.test_dataset_visualizer import _cursor
from tests.hardware.conftest import RT_PRIORITY
from tests.teleop.viser_client import ViserClient

pytestmark = pytest.mark.e2e

PANELS = {"session-arm-left": 7, "session-arm-right": 7, "session-tracking": 2,
          "session-torque": 4, "session-fingers": 2, "session-ages": 3}  # fmt: skip


def _y(page, plot_id: str) -> list:
    return page.evaluate(
        "(id) => document.getElementById(id).data.map(t => Array.from(t.y))", plot_id
    )


def _cursor_at(t: float) -> str:
    return (
        "() => ['" + "','".join(PANELS) + "'].every(id => { const d = document.getElementById(id);"
        " const s = d.layout && d.layout.shapes; return s && Math.abs(s[s.length - 1].x0 - "
        f"{t}) < 1e-6; }})"
    )


def _session(url: str, params: dict) -> int:
    r = httpx.post(f"{url}/api/jobs", json={"kind": "hardware_session", "params": params})
    assert r.status_code == 201, r.text
    return r.json()["id"]


def test_session_replay_plots_its_log(system, browser_page):
    url, page = system.url, browser_page
    errors: list[str] = []
    page.on("pageerror", lambda err: errors.append(str(err)))
    job_id = _session(url, {"simulated": True, "realtime_priority": RT_PRIORITY,
                            "max_duration_s": 4.0})  # fmt: skip
    job = wait_until(
        lambda: (j := httpx.get(f"{url}/api/jobs/{job_id}", timeout=10).json())["state"]
        in ("succeeded", "failed") and j,
        timeout=180, what="the hold session to end",
    )  # fmt: skip
    assert job["state"] == "succeeded", job
    assert job["result"]["series"] == f"hardware/session_{job_id:06d}.series.json"
    series = httpx.get(f"{url}/api/hardware/sessions/{job_id}/series.json", timeout=10).json()

    page.goto(f"{url}/replay/sessions/{job_id}")
    page.wait_for_selector("#session-ages .scatterlayer .trace", timeout=60_000)
    for pid, n in PANELS.items():
        assert page.locator(f"#{pid} .scatterlayer .trace").count() == n, pid
    assert page.locator("#no-session-plots").is_hidden()
    tracking = _y(page, "session-tracking")
    assert tracking == [[row[a] for row in series["tracking_deg"]] for a in (0, 1)]
    ages = _y(page, "session-ages")
    assert ages[2] == [series["status_timeout_ms"]] * 2  # the watchdog window, dashed
    assert ages[:2] == [[row[a] for row in series["status_age_ms"]] for a in (0, 1)]

    page.wait_for_selector("#replay-frame:not([hidden])", timeout=120_000)
    replay_id = int(page.locator("#replay-job").inner_text().split()[0].lstrip("#"))

    def session() -> dict:
        return httpx.get(f"{url}/api/teleop/sessions/{replay_id}", timeout=10).json()

    first = wait_until(lambda: (s := session())["t"] is not None and s, timeout=60, what="t")
    page.wait_for_function(_cursor_at(0.0), timeout=30_000)
    client = ViserClient(first["url"])
    try:
        wait_until(lambda: "Step" in client.labels, timeout=30, what="the step slider")
        k = 40
        client.set_gui(client.labels["Step"], k)
        want = series["t"][k]
        wait_until(lambda: session()["t"] == pytest.approx(want), timeout=30, what="the time")
        page.wait_for_function(_cursor_at(want), timeout=30_000)
        for pid in PANELS:
            cur = _cursor(page, pid)
            assert cur["name"] == "cursor" and cur["drawn"] == pytest.approx(cur["want"], abs=2)
        screenshot(page, "session_replay_series")
    finally:
        client.close()
        httpx.post(f"{url}/api/jobs/{replay_id}/cancel", timeout=10)

    # a session whose log and series are gone: a sentence where the plots would be
    wait_until(lambda: session()["job"]["state"] != "running", timeout=60, what="replay end")
    for name in (f"session_{job_id:06d}.series.json", f"session_{job_id:06d}.lcmlog"):
        (system.data_dir / "hardware" / name).unlink()
    page.goto(f"{url}/replay/sessions/{job_id}")
    note = page.locator("#no-session-plots")
    note.wait_for(state="visible", timeout=30_000)
    assert f"No plots for hardware session #{job_id}: no series was written" in note.inner_text()
    assert page.locator("#session-plot").is_hidden()
    assert not errors, errors
