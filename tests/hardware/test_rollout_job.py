"""A policy rollout on the (simulated) cell as a hardware_session job run inline: the trial is
recorded like a simulated one, stored unlabelled in a hand-labelled evaluation run with its LCM
window, and the session log checks out. The connector and the simulated drivers run in the
job's child process (memq://, no network)."""

from __future__ import annotations

import threading

import numpy as np
import pytest

from tests.hardware.conftest import RT_PRIORITY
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
    # A knot the connector had to spread over more cycles (a step past the iiwa 14 velocity
    # limits) reaches the wire later; the stream still ends on the policy's last command.
    on_wire = [tuple(r[:14]) in sent for r in rec.arrays["command"][1:]]
    assert on_wire[-1] and sum(on_wire) >= 0.75 * len(on_wire)
    assert result["log_check"]["arms"]["_LEFT"]["max_step_ratio"] <= 1.0 + 1e-9
    # The session's log replays in the viewer: measured joints at 50 Hz over the session.
    from worker.jobs.teleop import load_session_log

    data, attrs, _ = load_session_log(ctx, job.id)
    assert attrs["policy_hz"] == 50.0 and data["joints"].shape[1] == 14
    assert len(data["joints"]) >= 50 * 4  # the move to the start, the settle and the trial
