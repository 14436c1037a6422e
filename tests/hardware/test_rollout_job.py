"""A policy rollout on the (simulated) cell as a hardware_session job run inline: the trial is
recorded like a simulated one, stored unlabelled in a hand-labelled evaluation run with its LCM
window, and the session log checks out. The connector and the simulated drivers run in the
job's child process (memq://, no network)."""

from __future__ import annotations

import json
import threading

import numpy as np
import pytest

from tests.hardware.conftest import RT_PRIORITY
from worker.hardware import protocol as proto
from worker.hardware import session_log


def test_rollout_records_an_unlabelled_hardware_run(queue, settings) -> None:
    from control.db import session_scope
    from control.job_kinds import HardwareSessionParams
    from control.models import EvalRun
    from worker.evaluation.record import load_trial
    from worker.jobs.context import JobContext
    from worker.jobs.hardware import Q_START, run_hardware_session

    params = {"mode": "rollout", "simulated": True, "baseline": "scripted", "n_trials": 1,
              "trial_time_s": 2.0, "realtime_priority": RT_PRIORITY,
              "status_timeout_ms": 100.0}  # fmt: skip
    job = queue.enqueue("hardware_session", params)
    assert queue.claim("test", job_id=job.id) is not None
    ctx = JobContext(job.id, "test", queue, settings, threading.Event())
    result = run_hardware_session(ctx, HardwareSessionParams.model_validate(params))
    assert result["stopped"] == "completed" and result["trials"] == 1, result
    assert result["estop"] is None and result["log_check"]["ok"], result["log_check"]
    with session_scope(queue.sessions) as s:
        run = s.get(EvalRun, result["run_id"])
        assert run.params["labelled_by_hand"] and run.job_id == job.id
        (trial,) = run.trials
        assert trial.outcome is None and len(trial.box_pose) == 3
        m = trial.metrics
        assert m["stop_reason"] == "time limit" and m["lcm_log"] == result["log"]
        assert run.summary["hardware"]["n_trials"] == 1
        assert run.summary["hardware"]["n_labelled"] == 0
        assert run.summary["status"] == "awaiting labels (1 of 1 trials)"
        out_dir = settings.data_dir / run.params["out_dir"]
    rec = load_trial(out_dir, 0)
    assert rec.meta["outcome"] is None and rec.meta["t_end"] == pytest.approx(2.0)
    assert rec.arrays["joints"].shape == (21, 14)  # 20 knots at 10 Hz and the start
    np.testing.assert_allclose(rec.arrays["joints"][0], Q_START, atol=0.05)
    # The executed commands are on the wire inside the trial's LCM window.
    log = session_log.read(settings.data_dir / result["log"])
    u, q = session_log.paired_commands(log)
    u0, u1 = m["lcm_window_utime"]
    sent = {tuple(r) for r in q[(u > u0) & (u <= u1)]}
    # A command whose 5 ms knots stay inside the iiwa 14 velocity limits, starting from a
    # command that was reached, goes on the wire bit for bit, however the caller's timing falls
    # (idle cycles only hold a reached command). One past the limits is spread over more cycles
    # and may be reached later or not at all; the stream still ends on the last command.
    commands = rec.arrays["command"][:, :14]
    step_max = np.tile(proto.V_MAX, 2) * proto.IIWA_PERIOD
    n_knots = round(0.1 / proto.IIWA_PERIOD)
    ratio = np.max(np.abs(np.diff(commands, axis=0)) / n_knots / step_max, axis=1)
    on_wire = [True] + [tuple(r) in sent for r in commands[1:]]  # the trial starts settled
    within = ratio <= 1.0 - 1e-9
    assert within.sum() >= len(within) // 2  # the implication below is not vacuous
    for i in np.flatnonzero(within):
        assert on_wire[i + 1] or not on_wire[i], (i, ratio.round(2), on_wire)
    assert on_wire[-1]
    assert result["log_check"]["arms"]["_LEFT"]["max_step_ratio"] <= 1.0 + 1e-9
    # The session's log replays in the viewer: measured joints at 50 Hz over the session.
    from control.job_kinds import hardware_series_name
    from worker.jobs.teleop import load_session_log

    series = ctx.data_dir / result["series"]
    assert result["series"] == hardware_series_name(job.id) and series.is_file()
    series.unlink()  # as for a session that never ended: opening its replay writes it
    data, attrs, _ = load_session_log(ctx, job.id)
    assert attrs["policy_hz"] == 50.0 and data["joints"].shape[1] == 14
    assert len(data["joints"]) >= 50 * 4  # the move to the start, the settle and the trial
    plots = json.loads(series.read_text())
    np.testing.assert_allclose(plots["joints"], data["joints"], atol=1e-5)  # the same grid
    assert plots["status_timeout_ms"] == 100.0  # the session's own watchdog window
