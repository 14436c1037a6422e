"""A hardware session's plot series (worker/hardware/session_series.py) from an LCM log built
here with known statuses, against the values those statuses imply: the grid over both arms'
valid statuses, the newest measured joints, tracking, torques, fingers and the status age."""

from __future__ import annotations

import json

import lcm
import numpy as np
import pytest

from worker.hardware import protocol as proto
from worker.hardware import session_log
from worker.hardware.session_series import (
    MAX_SAMPLES,
    peak_status_age_ms,
    session_series,
    write_series,
)

T0 = 1_700_000_000_000_000  # host us of the log's first event
L, R = proto.channels()
OFFSET = np.array([0, 0, 0.01, 0, 0, 0, 0])  # left arm: joint 3 lags its command by 0.01 rad
TAU_LEFT = np.array([3.0, 4.0, 0, 0, 0, 0, 0])  # norm 5 N m
EXT_LEFT = np.array([0, 0, 0, 0, 0, 0, 3.0])  # joint 7: 3 / (60 * 0.1) of the stop
EXT_RIGHT = np.array([12.0, 0, 0, 0, 0, 0, 0])  # joint 1: 12 / 60 of the stop
HOLE = (500_000, 540_000)  # the right arm's statuses skip this span (us after T0)


def q_at(us: int, arm: int) -> np.ndarray:
    return 0.1 * np.arange(7) + 0.2 * us * 1e-6 + arm


def write_log(path, end_us: int = 1_000_000) -> None:
    log = lcm.EventLog(str(path), "w", overwrite=True)
    for us in range(0, end_us + 1, 5000):
        warm = us < 15_000  # the left arm's first three statuses are warm-up (utime -1)
        q = q_at(us, 0)
        left = proto.iiwa_status(proto.NO_TIME if warm else T0 + us, q, np.zeros(7), q + OFFSET,
                                 TAU_LEFT, EXT_LEFT)  # fmt: skip
        log.write_event(T0 + us, L.iiwa_status, left.encode())
        if us >= 20_000 and not HOLE[0] < us < HOLE[1]:
            q = q_at(us, 1)
            right = proto.iiwa_status(T0 + us, q, np.zeros(7), q, np.zeros(7), EXT_RIGHT)
            log.write_event(T0 + us, R.iiwa_status, right.encode())
        if us % 20_000 == 0:
            left_mm = 80.0 if us < 500_000 else 20.0
            for ch, mm in ((L, left_mm), (R, 60.0)):
                wsg = proto.wsg_status(T0 + us, mm, 0, 0)
                log.write_event(T0 + us, ch.wsg_status, wsg.encode())
    log.close()


@pytest.fixture
def log(tmp_path) -> session_log.SessionLog:
    write_log(tmp_path / "s.lcmlog")
    return session_log.read(tmp_path / "s.lcmlog")


def test_series_holds_what_the_statuses_say(log) -> None:
    s = session_series(log)
    t = np.asarray(s["t"])
    # the grid starts where both arms report valid status (right: 20 ms) and ends at the last
    np.testing.assert_allclose(t, np.arange(50) * 0.02, atol=1e-9)
    us = 20_000 + np.round(t * 1e6).astype(int)
    joints = np.asarray(s["joints"])
    for arm in (0, 1):
        # newest status at or before each grid time: inside the hole, the one before it
        src = np.where((us > HOLE[0]) & (us < HOLE[1]) & (arm == 1), HOLE[0], us)
        want = np.stack([q_at(u, arm) for u in src])
        np.testing.assert_allclose(joints[:, 7 * arm : 7 * arm + 7], want, atol=1e-5)
    np.testing.assert_allclose(np.asarray(s["tracking_deg"]), [[np.degrees(0.01), 0]] * 50,
                               atol=1e-4)  # fmt: skip
    np.testing.assert_allclose(np.asarray(s["torque_nm"]), [[5.0, 0.0]] * 50, atol=1e-3)
    np.testing.assert_allclose(np.asarray(s["ext_torque_share"]), [[0.5, 0.2]] * 50, atol=1e-4)
    sep = np.asarray(s["separation_mm"])
    np.testing.assert_allclose(sep[:, 0], np.where(us < 500_000, 80.0, 20.0))
    np.testing.assert_allclose(sep[:, 1], 60.0)


def test_status_age_is_the_watchdogs_measure(log) -> None:
    age = np.asarray(session_series(log)["status_age_ms"])
    np.testing.assert_allclose(age[1:, 0], 5.0, atol=1e-9)  # left: a status every 5 ms
    assert age[0, 0] == pytest.approx(5.0)  # the gap that ends at the grid's first time
    assert age[0, 1] == 0.0  # right's first valid status is the grid's first time
    # the hole: last status at 500 ms, next at 540 ms; grid times 500, 520, 540 ms
    k = {round(20 + 20 * i): i for i in range(50)}
    assert age[k[520], 1] == pytest.approx(20.0)  # 20 ms since the last status, none yet
    assert age[k[540], 1] == pytest.approx(40.0)  # the whole gap, just before 540 ms
    others = np.delete(age[1:, 1], [k[520] - 1, k[540] - 1])
    np.testing.assert_allclose(others, 5.0, atol=1e-9)


def test_peak_age_within_an_interval() -> None:
    grid = np.array([100, 200, 300, 400])
    status = np.array([90, 150, 160, 390])  # gaps 60, 10, 230 end at 150, 160, 390
    # (0, 100]: 10 since 90; (100, 200]: gap 60; (200, 300]: 140 since 160; (300, 400]: 230
    np.testing.assert_allclose(peak_status_age_ms(status, grid), [0.01, 0.06, 0.14, 0.23])


def test_a_long_session_is_sampled_coarser(tmp_path) -> None:
    write_log(tmp_path / "long.lcmlog", end_us=200_000_000)  # 200 s
    s = session_series(session_log.read(tmp_path / "long.lcmlog"))
    assert len(s["t"]) <= MAX_SAMPLES + 1
    assert s["t"][1] == pytest.approx(200 / MAX_SAMPLES, rel=1e-3)


def test_write_series_records_the_file_or_why_not(tmp_path) -> None:
    (tmp_path / "hardware").mkdir()
    write_log(tmp_path / "hardware" / "session_000007.lcmlog")
    rel = write_series(tmp_path, 7, proto.SUFFIXES, 50.0)
    assert rel == "hardware/session_000007.series.json"
    data = json.loads((tmp_path / rel).read_text())
    assert data["status_timeout_ms"] == 50.0 and len(data["t"]) == 50
    assert write_series(tmp_path, 8, proto.SUFFIXES, 50.0).startswith("no series: ")  # no log
    lone = lcm.EventLog(str(tmp_path / "hardware" / "session_000009.lcmlog"), "w")
    q = np.zeros(7)
    status = proto.iiwa_status(T0, q, q, q, q)
    lone.write_event(T0, L.iiwa_status, status.encode())  # the right arm never reported
    lone.close()
    why = write_series(tmp_path, 9, proto.SUFFIXES, 50.0)
    assert why.startswith("no series: ") and R.iiwa_status in why
