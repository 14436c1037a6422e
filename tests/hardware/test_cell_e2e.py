"""Cross-process: the simulated drivers and the connector as separate processes on UDP
multicast, inside a private network namespace (never the host network). The connector side
(tests/hardware/cell_client.py) runs the same episode-loop code as the simulation."""

from __future__ import annotations

import json
import subprocess
from dataclasses import dataclass
from pathlib import Path

import lcm
import numpy as np
import pytest

from tests.hardware.conftest import NS_URL, RT_PRIORITY, Netns
from worker.hardware import protocol as proto
from worker.hardware import session_log
from worker.hardware.fake_driver import GUARD_ABORT
from worker.hardware.lcmtypes.drake import lcmt_iiwa_status
from worker.robot.geometry import pose_error
from worker.robot.kinematics import X_LR_batch

DRIVER = ("-m", "worker.hardware.fake_driver", "--lcm-url", NS_URL)
RT = ("--realtime-priority", str(RT_PRIORITY))
# Scenarios that test something other than the watchdog run with a wider window: a CI host may
# refuse real-time scheduling, and then one scheduling hiccup past 50 ms (seen once in CI, 51 ms)
# e-stops a test of recording or replay. The 50 ms default is what motion_then_fault and the
# in-process watchdog tests hold the connector to.
WIDE_WATCHDOG = ("--status-timeout", "0.25")
BOX = (0.0, 0.6, 0.0)
EARLY_COMMAND = f"""
import lcm
from worker.hardware import protocol as proto
lc = lcm.LCM({NS_URL!r})
def first(channel, data):
    msg = proto.iiwa_command(proto.now_utime(), [0.0] * 7)
    lc.publish("IIWA_COMMAND_LEFT", msg.encode())
    raise SystemExit(0)
lc.subscribe("IIWA_STATUS_LEFT", first)
while True:
    lc.handle()
"""


@dataclass
class CellRun:
    result: dict
    driver: dict  # the fake driver's final report (its sim's verdict included)
    log: session_log.SessionLog  # the connector's session log
    reference_log: Path | None  # what lcm-logger recorded of the same bus


def run_cell(
    netns: Netns, tmp: Path, scenario: str, *client_args: str, driver_args=(), logger=False
) -> CellRun:
    if scenario != "motion_then_fault":
        client_args = (*WIDE_WATCHDOG, *client_args)
    driver = netns.python(*DRIVER, *RT, *driver_args, stdout=subprocess.PIPE, text=True)
    ref = tmp / "lcm-logger.lcmlog" if logger else None
    if ref is not None:
        exe = str(Path(lcm.LCM_BIN_DIR) / "lcm-logger")
        rt = ("chrt", "-f", str(RT_PRIORITY))  # at normal priority it drops packets when busy
        ref_proc = netns.popen(*rt, exe, f"--lcm-url={NS_URL}", "-q", "-f", str(ref))
    out, log = tmp / "client.json", tmp / "session.lcmlog"
    client = netns.python(
        "-m", "tests.hardware.cell_client", "--lcm-url", NS_URL, "--log", str(log),
        "--out", str(out), "--scenario", scenario, *RT, *client_args,
    )  # fmt: skip
    assert client.wait(120) == 0
    if ref is not None:
        ref_proc.terminate()
        ref_proc.wait(5)
    driver.terminate()
    report = json.loads(driver.communicate(timeout=10)[0].strip().splitlines()[-1])
    assert report["aborted"] is None
    return CellRun(json.loads(out.read_text()), report, session_log.read(log), ref)


def assert_session_ok(log: session_log.SessionLog) -> None:
    report = session_log.check(log)
    assert report["ok"], report
    for arm in report["arms"].values():
        assert arm["rate_hz"] == pytest.approx(200, rel=0.05)


def test_driver_process_aborts_on_a_command_inside_the_guard(netns: Netns) -> None:
    driver = netns.python(*DRIVER, stderr=subprocess.PIPE, stdout=subprocess.PIPE, text=True)
    client = netns.python("-c", EARLY_COMMAND)
    assert client.wait(20) == 0
    _, err = driver.communicate(timeout=20)
    assert driver.returncode == 1
    assert GUARD_ABORT in err


def test_watchdog_across_processes(netns: Netns, tmp_path: Path) -> None:
    run = run_cell(netns, tmp_path, "motion_then_fault", logger=True)
    r = run.result
    assert r["moved_s"] == pytest.approx(1.5, abs=0.1)  # real time, 100 Hz for 150 ticks
    assert "iiwa right" in r["estop_reason"]
    assert r["estop_after_fault_s"] <= 0.100
    assert r["estop_after_last_status_s"] <= 0.100
    assert r["hold"][1] is None and r["hold"][0] is not None
    assert_session_ok(run.log)
    # lcm-logger, the reference recorder, heard the same conversation, and it decodes too.
    theirs = session_log.read(run.reference_log)
    for ch in proto.channels():
        for name in (ch.iiwa_command, ch.iiwa_status, ch.wsg_command, ch.wsg_status):
            assert theirs.stream(name).messages, name
    ours_u, _ = session_log.commanded_joints(run.log, "_LEFT")
    theirs_u, _ = session_log.commanded_joints(theirs, "_LEFT")
    assert set(theirs_u) <= set(ours_u) and len(theirs_u) >= 0.99 * len(ours_u)


def _window(log: session_log.SessionLog, u0: int, u1: int) -> np.ndarray:
    """Both arms' commands (N, 14) with u0 < utime <= u1, paired by their shared utime."""
    u, q = session_log.paired_commands(log)
    return q[(u > u0) & (u <= u1)]


def _rows_in(rows: np.ndarray, sent: np.ndarray) -> bool:
    sent_set = {tuple(r) for r in sent}
    return all(tuple(r) in sent_set for r in rows)


def test_teleop_lock_record_and_replay(netns: Netns, tmp_path: Path) -> None:
    run = run_cell(netns, tmp_path, "teleop_lock", "--store", str(tmp_path / "store"))
    r = run.result
    assert r["state"]["estop"] is None and r["state"]["stats"]["limited"] == 0
    assert r["lift_m"] == pytest.approx(0.05, abs=1e-6)
    # The follower's relative-pose error at the commanded positions, from the wire.
    locked = _window(run.log, r["u_lock"], r["u_end"])
    assert len(locked) >= 400
    pos, rot = pose_error(np.asarray(r["latch"]), X_LR_batch(locked))
    assert pos.max() <= 1e-9 and rot.max() <= 1e-9
    assert r["cmd_lock_error_max"]["pos"] <= 1e-9  # the recorder agrees
    # The drivers executed exactly those positions (nothing clamped or altered).
    for a, ch in enumerate(proto.channels()):
        cmds = np.asarray([m.joint_position for m in run.log.stream(ch.iiwa_command).messages])
        seen = [
            m.joint_position_commanded
            for m in run.log.stream(ch.iiwa_status).messages
            if m.utime != proto.NO_TIME and r["u_lock"] < m.utime <= r["u_end"]
        ]
        assert seen and _rows_in(np.asarray(seen), cmds), f"arm {a}"
    assert isinstance(run.log.stream(proto.Channels("_LEFT").iiwa_status).messages[0],
                      lcmt_iiwa_status)  # fmt: skip
    # The recorded episode: through the store and back, outcome left to the operator.
    assert r["store_round_trip"] and r["n_samples"] == 21
    assert r["stored_attrs"]["outcome"]["outcome"] is None
    # Replayed to the robot: every recorded action is a command on the wire, at its knot.
    actions = np.asarray(r["replay"]["actions"])
    replayed = _window(run.log, r["replay"]["u0"], r["replay"]["u1"])
    assert _rows_in(actions[:, :14], replayed)
    np.testing.assert_array_equal(replayed[-1], actions[-1, :14])
    assert r["replay_final_error"] < 0.005
    assert_session_ok(run.log)


def test_policy_rollout_commands_the_policy(netns: Netns, tmp_path: Path) -> None:
    box = [str(v) for v in BOX]
    run = run_cell(
        netns, tmp_path, "rollout", "--box", *box, "--time-limit", "3",
        driver_args=("--box", ",".join(box)),
    )  # fmt: skip
    r = run.result
    assert r["robot_time"] == pytest.approx(3.0)
    assert r["trial_info"]["plan_outcome"] == "I"  # the baseline planned a success for this box
    executed = np.asarray(r["executed"])
    assert executed.shape == (30, 16)
    sent = _window(run.log, r["u0"], r["u1"])
    assert len(sent) >= 600  # 3 s at 200 Hz
    assert _rows_in(executed[:, :14], sent)  # each knot of the policy is on the wire
    assert r["state"]["stats"]["limited"] == 0
    assert_session_ok(run.log)


@pytest.mark.slow
def test_policy_rollout_places_the_box(netns: Netns, tmp_path: Path) -> None:
    """The whole scripted rollout through the connector: the simulated cell's own judge sees
    the box carried and placed (a real cell has no judge: trials are labelled by hand). In the
    firm world: the two drivers take a command in whichever 5 ms cycle it reaches them, so the
    arms can be a cycle apart, as on a cell, and the tight world drops the box on such offsets."""
    box = [str(v) for v in BOX]
    world = ("--world", "firm-16N")
    run = run_cell(
        netns, tmp_path, "rollout", "--box", *box, "--time-limit", "15", *world,
        driver_args=("--box", ",".join(box), *world),
    )  # fmt: skip
    assert run.driver["verdict"]["outcome"] == "I", run.driver["verdict"]
    assert_session_ok(run.log)
