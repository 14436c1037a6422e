"""`hardware_session` job: connect to the cell (or the simulated one), hold, report live status.

The connector runs in a child process of the worker (`IsolatedLcmRobot`, with the simulated
drivers beside it when asked) and holds the measured pose; the job writes its state into the
job's `live` column ten times a second, which is what the Hardware page shows. Cancelling the
job is the dashboard's e-stop: the next beat (within about 0.1 s) e-stops the robot, waits for
the hold, and closes; the job ends cancelled. A watchdog e-stop leaves the job running in
e-stop, for the page to show, until it is stopped. The session's LCM log is
`data_dir/hardware/session_<job id>.lcmlog`.
"""

from __future__ import annotations

import time
from typing import Any

from control.job_kinds import HardwareSessionParams
from worker.hardware import session_log
from worker.hardware.fake_driver import FakeDriverConfig
from worker.hardware.isolated import IsolatedLcmRobot
from worker.hardware.lcm_robot import LcmRobotConfig
from worker.jobs.context import JobCancelled, JobContext, JobInterrupted

BEAT_S = 0.1


def _config(params: HardwareSessionParams) -> LcmRobotConfig:
    return LcmRobotConfig(
        lcm_url=params.lcm_url,
        suffixes=(params.suffix_left, params.suffix_right),
        status_timeout=params.status_timeout_ms * 1e-3,
        velocity_scale=params.velocity_scale,
        realtime_priority=params.realtime_priority,
    )


def live_state(robot: IsolatedLcmRobot, log: str, simulated: bool) -> dict[str, Any]:
    """The connector's state in JSON for the page (NaN rates become None)."""
    state = robot.state()
    for dev in state["watchdog"]["devices"]:
        if dev["rate_hz"] != dev["rate_hz"]:
            dev["rate_hz"] = None
    state["log"] = log
    state["simulated"] = simulated
    state["status"] = "e-stop: " + state["estop"]["reason"] if state["estop"] else "streaming"
    return state


def _hold_and_report(
    ctx: JobContext, robot: IsolatedLcmRobot, params: HardwareSessionParams, rel: str
) -> None:
    """Report the connector's state at 10 Hz until the duration is up; a cancel e-stops."""
    t0 = time.monotonic()
    while (elapsed := time.monotonic() - t0) < params.max_duration_s:
        live = live_state(robot, rel, params.simulated)
        ctx.set_live(live)
        try:
            ctx.progress(elapsed / params.max_duration_s, live["status"], force=True)
        except (JobCancelled, JobInterrupted):
            robot.estop("e-stop from the dashboard (job cancelled)")
            robot.wait_hold(1.0)
            raise
        time.sleep(BEAT_S)


def run_hardware_session(ctx: JobContext, params: HardwareSessionParams) -> dict[str, Any]:
    rel = f"hardware/session_{ctx.job_id:06d}.lcmlog"
    config = _config(params)
    simulate = None
    if params.simulated:
        simulate = FakeDriverConfig(world=params.world, realtime_priority=params.realtime_priority)
    robot = IsolatedLcmRobot(config, log_path=ctx.data_dir / rel, simulate=simulate)
    ctx.set_live({"status": "connecting", "log": rel, "simulated": params.simulated})
    ctx.progress(0.0, "connecting", force=True)
    with robot:
        _hold_and_report(ctx, robot, params, rel)
        estop = robot.state()["estop"]
    report = session_log.check(session_log.read(ctx.data_dir / rel), config.suffixes)
    return {"stopped": "max duration", "log": rel, "estop": estop, "log_check": report}
