"""The hardware_session job in a real worker process, through the app's API: live status of the
simulated cell (in-process memq://, no network), the dashboard's e-stop, the session log."""

from __future__ import annotations

import json
import time

import httpx
import numpy as np
import pytest

from control.job_kinds import hardware_series_name
from tests.conftest import wait_until
from tests.hardware.conftest import RT_PRIORITY
from worker.hardware import session_log
from worker.hardware.lcmtypes.drake import lcmt_iiwa_command


def test_session_streams_shows_status_and_estops(queue, workers, data_dir) -> None:
    workers.start()
    job = queue.enqueue("hardware_session", {"simulated": True, "realtime_priority": RT_PRIORITY})

    def streaming():
        live = queue.get(job.id).live
        return live if live and live.get("status") == "streaming" else None

    wait_until(streaming, timeout=90, what="a streaming session")
    time.sleep(1.0)
    live = queue.get(job.id).live
    devices = {d["name"]: d for d in live["watchdog"]["devices"]}
    assert sorted(devices) == ["iiwa left", "iiwa right", "wsg left", "wsg right"]
    assert devices["iiwa left"]["rate_hz"] == pytest.approx(200, rel=0.1)
    assert devices["wsg right"]["rate_hz"] == pytest.approx(20, rel=0.2)
    assert live["estop"] is None and live["stats"]["sent"] > 100
    assert live["log"] == f"hardware/session_{job.id:06d}.lcmlog"

    t_estop = time.time()
    queue.cancel(job.id)  # what the page's e-stop (POST /api/hardware/sessions/{id}/estop) does
    wait_until(lambda: queue.get(job.id).state == "cancelled", timeout=30, what="the end")

    log = session_log.read(data_dir / live["log"])
    report = session_log.check(log)
    assert report["ok"], report
    # Commanding stopped soon after the e-stop request: the next beat plus the hold.
    last = max(log.stream("IIWA_COMMAND_LEFT").t_log) * 1e-6
    assert last - t_estop < 0.5
    assert isinstance(log.stream("IIWA_COMMAND_LEFT").messages[-1], lcmt_iiwa_command)

    # The plot series is written after a cancel too, from the same log.
    series = json.loads((data_dir / hardware_series_name(job.id)).read_text())
    assert series["t"][-1] > 1.0 and series["status_timeout_ms"] == 50.0
    age = np.asarray(series["status_age_ms"])
    # 200 Hz statuses: the longest gap in a 20 ms interval is one period plus the host's jitter
    assert np.all((np.median(age, axis=0) >= 4.9) & (np.median(age, axis=0) < 10.0)), age
    grid = session_log.status_grid(log, hz=1 / (series["t"][1] - series["t"][0]))
    np.testing.assert_allclose(series["t"], grid.t.round(4))  # the replay's clock
    assert np.asarray(series["joints"]).shape == (len(series["t"]), 14)


def test_page_estop_route_and_validation(live_app, queue) -> None:
    page = httpx.get(f"{live_app.url}/hardware", timeout=10)
    assert page.status_code == 200
    assert "E-STOP" in page.text and ">Hardware</a>" in page.text
    job = queue.enqueue("hardware_session", {"simulated": True})  # no worker: stays queued
    listed = httpx.get(f"{live_app.url}/api/hardware/sessions", timeout=10).json()
    assert [s["job"]["id"] for s in listed] == [job.id]
    r = httpx.post(f"{live_app.url}/api/hardware/sessions/{job.id}/estop", timeout=10)
    assert r.status_code == 200 and r.json()["job"]["state"] == "cancelled"
    assert httpx.post(f"{live_app.url}/api/hardware/sessions/999/estop").status_code == 404
    r = httpx.get(f"{live_app.url}/api/hardware/sessions/{job.id}/series.json", timeout=10)
    assert r.status_code == 404 and "no series written yet" in r.json()["detail"][0]["msg"]
    bad = {"kind": "hardware_session", "params": {"suffix_left": "_A", "suffix_right": "_A"}}
    r = httpx.post(f"{live_app.url}/api/jobs", json=bad)
    assert r.status_code == 422 and "suffix" in r.text


def test_series_route_serves_what_the_worker_wrote(live_app, queue, settings) -> None:
    job = queue.enqueue("hardware_session", {"simulated": True})
    other = queue.enqueue("generate_demos", {"name": "g", "n_episodes": 1})
    base = f"{live_app.url}/api/hardware/sessions"
    assert httpx.get(f"{base}/{other.id}/series.json", timeout=10).status_code == 404
    assert httpx.get(f"{base}/99999/series.json", timeout=10).status_code == 404
    path = settings.data_dir / hardware_series_name(job.id)
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(json.dumps({"t": [0.0, 0.02], "status_timeout_ms": 50.0}))
    r = httpx.get(f"{base}/{job.id}/series.json", timeout=10)
    assert r.status_code == 200 and r.headers["content-type"] == "application/json"
    assert r.json() == {"t": [0.0, 0.02], "status_timeout_ms": 50.0}
