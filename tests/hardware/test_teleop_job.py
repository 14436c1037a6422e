"""The hardware_session job in teleop mode (simulated cell in the job's child process, run
inline): the viser view is served, nothing is commanded until the dead-man button's hold
messages arrive, commanding stops once they stop, and the dashboard's cancel ends the job."""

from __future__ import annotations

import threading
import time

import numpy as np

from control.job_kinds import hardware_log_name
from tests.conftest import wait_until
from tests.hardware.conftest import RT_PRIORITY
from tests.teleop.viser_client import ViserClient
from worker.hardware import session_log
from worker.robot.kinematics import fk_world
from worker.sim.scene import Q_HOME
from worker.teleop.viser_ui import wxyz_of


def test_teleop_job_deadman_and_cancel(queue, settings) -> None:
    from viser import _messages

    from control.job_kinds import HardwareSessionParams
    from worker.jobs.context import JobCancelled, JobContext
    from worker.jobs.hardware import run_hardware_session
    from worker.teleop.viser_ui import DEADMAN_HZ

    params = {"mode": "teleop", "simulated": True, "realtime_priority": RT_PRIORITY,
              "status_timeout_ms": 100.0, "teleop_hz": 100.0}  # fmt: skip
    job = queue.enqueue("hardware_session", params)
    queue.claim("test", job_id=job.id)
    ctx = JobContext(job.id, "test", queue, settings, threading.Event())
    errors: list[BaseException] = []

    def run() -> None:
        try:
            run_hardware_session(ctx, HardwareSessionParams.model_validate(params))
        except BaseException as err:  # noqa: BLE001 - checked below
            errors.append(err)

    thread = threading.Thread(target=run, daemon=True)
    thread.start()
    live = wait_until(lambda: (queue.get(job.id).live or {}).get("url") and queue.get(job.id).live,
                      timeout=240, what="viser URL")  # fmt: skip
    client = ViserClient(live["url"])
    try:
        wait_until(lambda: "dead-man" in (queue.get(job.id).live or {}).get("teleop", ""),
                   timeout=30, what="released status")  # fmt: skip
        t_cmd = queue.get(job.id).live["time"]  # commanded time: runs only while commanding
        time.sleep(0.5)
        assert queue.get(job.id).live["time"] == t_cmd
        uuid = wait_until(lambda: next((u for lb, u in client.labels.items() if "dead-man" in lb),
                                       None), timeout=10, what="the dead-man button")  # fmt: skip
        stop = threading.Event()

        last_hold = [0.0]

        def hold() -> None:  # the browser: hold messages at DEADMAN_HZ while pressed
            while not stop.wait(1.0 / DEADMAN_HZ):
                client.send(_messages.GuiButtonHoldMessage(uuid=uuid, frequency=DEADMAN_HZ))
                last_hold[0] = time.time()

        holder = threading.Thread(target=hold, daemon=True)
        holder.start()
        wait_until(lambda: queue.get(job.id).live.get("enabled"), timeout=20, what="enabled")
        # The operator drags the left gripper 35 cm up: at 0.5 m/s the arm is still on its way
        # when the window lapses, so the lapse is what stops it.
        X = fk_world(np.asarray(Q_HOME * 2))[0]
        client.drag_gizmo("/target_left", wxyz_of(X), X[:3, 3] + [0.0, 0.0, 0.35])
        wait_until(lambda: queue.get(job.id).live["time"] > t_cmd, timeout=20,
                   what="commands while enabled")  # fmt: skip
        stop.set()
        holder.join()
        wait_until(lambda: not queue.get(job.id).live.get("enabled"), timeout=20,
                   what="the enable lapsing")  # fmt: skip
        t_lapse_seen = time.time()
        t_cmd = queue.get(job.id).live["time"]
        time.sleep(0.5)
        live = queue.get(job.id).live
        assert live["time"] == t_cmd and live["holds"] > 0 and live["estop"] is None
    finally:
        client.close()
        t_cancel = time.time()  # the session's end moves the arms to their measured pose
        queue.cancel(job.id)
        thread.join(60)
    assert not thread.is_alive()
    assert len(errors) == 1 and isinstance(errors[0], JobCancelled)
    # On the wire: the commands stop changing after the last hold message (the lapse).
    log = session_log.read(settings.data_dir / hardware_log_name(job.id))
    s = log.stream("IIWA_COMMAND_LEFT")
    q = np.asarray([m.joint_position for m in s.messages])
    t = np.asarray(s.t_log) * 1e-6
    t_new = t[1:][np.any(np.diff(q, axis=0) != 0, axis=1)]  # when a command differed
    t_new = t_new[t_new < t_cancel]
    assert len(t_new) and t_new[-1] > last_hold[0]  # it moved until after the last hold
    # Nothing new went on the wire once the worker had reported the lapse.
    assert t_new[-1] < t_lapse_seen, (t_new[-1], t_lapse_seen)
    print(f"dead-man: last new command {1e3 * (t_new[-1] - last_hold[0]):.0f} ms "
          f"after the last hold message (deadman_ms 500)")  # fmt: skip
