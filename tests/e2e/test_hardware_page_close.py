"""Headless Chromium: the Hardware page keeps its hardware_session alive with heartbeats (the
same `keepSessionAlive` as the teleop and replay pages), and when the page goes away the session
ends by itself: the arms held (an e-stop saying why), the connector closed, the job succeeded
with "closed: page gone", its LCM log intact. Inline (no browser), the rollout and teleop modes
honour the page too: a rollout whose page goes away mid-trial stops that trial (kept,
unlabelled) and runs no further one."""

from __future__ import annotations

import threading
import time

import httpx
import pytest

from tests.conftest import wait_until
from tests.hardware.conftest import RT_PRIORITY
from worker.jobs.hardware import PAGE_GONE_ESTOP

HEARTBEAT_TIMEOUT_S = 4.0  # short, so the test needs no long wait; max_duration_s is 3600 s


@pytest.mark.e2e
def test_hardware_session_ends_when_its_page_goes_away(system, browser_page):
    url, page = system.url, browser_page

    def job() -> dict:
        return httpx.get(f"{url}/api/jobs/{job_id}", timeout=10).json()

    def beats(j: dict) -> int:
        return int(((j.get("live") or {}).get("page") or {}).get("beats", 0))

    params = {
        "simulated": True,
        "realtime_priority": RT_PRIORITY,
        "heartbeat_timeout_s": HEARTBEAT_TIMEOUT_S,
    }
    r = httpx.post(f"{url}/api/jobs", json={"kind": "hardware_session", "params": params})
    assert r.status_code == 201, r.text
    job_id = r.json()["id"]
    # the beat routes take a hardware session, and still no other kind of job
    noop = httpx.post(f"{url}/api/jobs", json={"kind": "noop", "params": {"seconds": 0}}).json()
    r = httpx.post(f"{url}/api/teleop/sessions/{noop['id']}/heartbeat", timeout=10)
    assert r.status_code == 404 and r.json()["detail"][0]["loc"] == ["path", "job_id"]

    page.goto(f"{url}/hardware")
    page.wait_for_function(
        f"() => document.getElementById('hw-job').textContent === '#{job_id} (running)'",
        timeout=120_000,
    )
    page.wait_for_function(
        "() => document.getElementById('hw-status').textContent === 'streaming'", timeout=120_000
    )
    running = wait_until(
        lambda: (j := job())["state"] == "running" and beats(j) > 0 and j,
        timeout=60,
        what="the session to run with its page beating",
    )
    # while the page is open the session outlives its heartbeat timeout: three more beats
    # (3 s apart) span more than HEARTBEAT_TIMEOUT_S
    wait_until(lambda: beats(job()) >= beats(running) + 3, timeout=60, what="three more beats")
    assert job()["state"] == "running"
    assert job()["live"]["estop"] is None

    page.goto(f"{url}/datasets")  # the page goes away: its pagehide beacon says so
    final = wait_until(
        lambda: (j := job())["state"] not in ("queued", "running") and j,
        timeout=90,
        what="the session to end after its page went away",
    )
    assert final["state"] == "succeeded", final["error"]
    result = final["result"]
    assert result["stopped"] == "closed: page gone"
    assert result["mode"] == "hold"
    assert result["estop"]["reason"] == PAGE_GONE_ESTOP  # the arms were held before closing
    assert result["log_check"]["ok"], result["log_check"]
    # the page no longer lists it: the connector is closed and a new session may start
    assert httpx.get(f"{url}/api/hardware/sessions", timeout=10).json() == []


def _run_with_page(queue, settings, params: dict, closes) -> dict:  # noqa: ANN001
    """Run a session inline with a page that is the app's beat counter (`JobQueue.page_seen`,
    what the heartbeat and close routes call): it beats until `closes(live)`, then says it
    closes; the session's result."""
    from control.job_kinds import HardwareSessionParams
    from worker.jobs.context import JobContext
    from worker.jobs.hardware import run_hardware_session

    job = queue.enqueue("hardware_session", params)
    assert queue.claim("test", job_id=job.id) is not None
    queue.page_seen(job.id)
    done = threading.Event()

    def page() -> None:
        while not done.is_set():
            if closes(queue.get(job.id).live or {}):
                queue.page_seen(job.id, closing=True)
                return
            queue.page_seen(job.id)
            time.sleep(0.2)

    beater = threading.Thread(target=page, daemon=True)
    beater.start()
    ctx = JobContext(job.id, "test", queue, settings, threading.Event())
    try:
        return run_hardware_session(ctx, HardwareSessionParams.model_validate(params))
    finally:
        done.set()
        beater.join(timeout=10)


def test_a_rollout_whose_page_goes_away_stops_mid_trial(queue, settings) -> None:
    from control.db import session_scope
    from control.models import EvalRun

    params = {"mode": "rollout", "simulated": True, "baseline": "scripted", "n_trials": 3,
              "trial_time_s": 60.0, "realtime_priority": RT_PRIORITY,
              "status_timeout_ms": 100.0, "heartbeat_timeout_s": 600.0}  # fmt: skip
    result = _run_with_page(
        queue, settings, params, lambda live: live.get("trial") == "trial 0: running"
    )
    assert result["stopped"] == "closed: page gone" and result["trials"] == 1, result
    assert result["estop"]["reason"] == PAGE_GONE_ESTOP
    assert result["log_check"]["ok"], result["log_check"]
    with session_scope(queue.sessions) as s:
        (trial,) = s.get(EvalRun, result["run_id"]).trials
        assert trial.outcome is None
        assert trial.metrics["stop_reason"] == "closed: page gone"
        assert trial.metrics["t_end"] < params["trial_time_s"]  # cut short, not timed out


def test_a_teleop_session_whose_page_goes_away_ends(queue, settings) -> None:
    """No viser view connected: the closed page is the whole story."""
    params = {"mode": "teleop", "simulated": True, "realtime_priority": RT_PRIORITY,
              "status_timeout_ms": 100.0, "teleop_hz": 100.0,
              "heartbeat_timeout_s": 600.0}  # fmt: skip
    result = _run_with_page(queue, settings, params, lambda live: bool(live.get("url")))
    assert result["stopped"] == "closed: page gone", result
    assert result["estop"]["reason"] == PAGE_GONE_ESTOP
    assert result["log_check"]["ok"], result["log_check"]
