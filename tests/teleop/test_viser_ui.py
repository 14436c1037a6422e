"""The GUI's callbacks fire from a real websocket client (what the browser sends) and reach
the session: a gizmo drag moves the target (docs/pitfalls.md: viser gizmos once stopped sending
updates), the lock checkbox engages the lock, the elbow slider sets psi."""

from __future__ import annotations

import math

import numpy as np
import pytest

from tests.conftest import wait_until
from tests.teleop.viser_client import ViserClient

LEFT, RIGHT = 0, 1


@pytest.fixture
def ui(session):
    from worker.jobs.teleop import start_viser
    from worker.teleop.viser_ui import TeleopUI

    saved = []
    server, url = start_viser((18300, 18399))
    ui = TeleopUI(server, session, lambda ep, name: saved.append((ep, name)) or "saved")
    client = ViserClient(url)
    wait_until(lambda: server.get_clients(), timeout=10, what="client connect")
    yield ui, client, saved
    client.close()
    server.stop()


def test_gizmo_drag_reaches_session(ui, session):
    ui_, client, _ = ui
    X = session.intent_pose(LEFT)
    target = X[:3, 3] + [0.02, -0.01, 0.03]
    client.drag_gizmo("/target_left", ui_.gizmos[LEFT].wxyz, target)
    wait_until(lambda: np.allclose(session.intent_pose(LEFT)[:3, 3], target, atol=1e-9),
               timeout=10, what="gizmo callback")  # fmt: skip
    for _ in range(30):
        session.step()
    from worker.robot.kinematics import fk_world

    assert np.allclose(fk_world(session.q)[LEFT][:3, 3], target, atol=1e-9)


def test_lock_checkbox_and_slider_through_gui(ui, session):
    ui_, client, _ = ui
    client.set_gui(ui_.control._impl.uuid, "right")
    wait_until(lambda: ui_.control.value == "right", timeout=10, what="dropdown update")
    client.set_gui(ui_.lock._impl.uuid, True)
    wait_until(lambda: session.lock_requested, timeout=10, what="lock callback")
    session.step()
    st = session.status()
    assert st.locked and st.control_arm == RIGHT
    ui_.refresh()
    assert "locked" in ui_.status.content and ui_.gizmos[LEFT].disable_axes
    client.set_gui(ui_.sliders[LEFT]._impl.uuid, 40.0)
    wait_until(lambda: math.isclose(session.intent().psi[LEFT], math.radians(40.0)),
               timeout=10, what="slider callback")  # fmt: skip


def test_held_arm_turns_its_marker_red_and_subordinate_gizmo_follows(ui, session):
    from worker.robot.kinematics import fk_world
    from worker.teleop.viser_ui import HELD_RGB, OK_RGB

    ui_, client, _ = ui
    X = session.intent_pose(RIGHT)
    client.drag_gizmo("/target_right", ui_.gizmos[RIGHT].wxyz, X[:3, 3] + [0.0, 1.5, 0.0])
    wait_until(lambda: session.intent_pose(RIGHT)[1, 3] > X[1, 3] + 1.0, timeout=10,
               what="gizmo callback")  # fmt: skip
    for _ in range(600):
        session.step()
        if not session.status().ok:
            break
    ui_.refresh()
    assert tuple(ui_.markers[RIGHT].color) == HELD_RGB
    assert tuple(ui_.markers[LEFT].color) == OK_RGB
    # bring it back, lock with the left arm in control, move it: the right gizmo follows
    session.set_target(RIGHT, fk_world(session.q)[RIGHT])
    session.set_lock(True, LEFT)
    session.step()
    Xl = session.intent_pose(LEFT)
    Xl[:3, 3] += [0.0, 0.0, 0.05]
    session.set_target(LEFT, Xl)
    for _ in range(30):
        session.step()
    ui_.refresh()
    assert np.allclose(ui_.gizmos[RIGHT].position, fk_world(session.q)[RIGHT][:3, 3], atol=1e-9)
    assert ui_.gizmos[RIGHT].disable_axes and not ui_.gizmos[LEFT].disable_axes
