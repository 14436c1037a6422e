"""What the operator sees after a hold: the status follows the latest solve (issue 20).

An elbow slider thrown into the joint-limit band holds the arm ("held: ... joint limit"). A
later reachable gizmo target must clear it (it used to stay held: every later solve reused the
stale elbow request), and the slider then shows the elbow the arm holds. The follower's elbow
slider while locked moves only its elbow: checked against forward kinematics."""

from __future__ import annotations

import math

import numpy as np
import pytest

from tests.conftest import wait_until
from tests.teleop.viser_client import ViserClient
from worker.robot.geometry import pose_error
from worker.robot.ik import IKStatus, SewIK, reason
from worker.robot.kinematics import X_LR, fk_world
from worker.robot.model import X_WB
from worker.robot.sew import psi

LEFT, RIGHT = 0, 1
ARM = (slice(0, 7), slice(7, 14))
# psi in the left arm's joint-limit band at the session's start pose (seed 3): [-159, -21] deg
IN_BAND = math.radians(-90.0)
HELD_TEXT = f"held: left arm {reason(IKStatus.JOINT_LIMIT)}"


def steps(session, n: int) -> None:
    for _ in range(n):
        session.step()


def solvable(arm: int, X_WG: np.ndarray, psi_: float) -> bool:
    """Ground truth: some IK branch of `arm` reaches X_WG at elbow psi within the limits."""
    return bool(SewIK().ik_all(np.linalg.inv(X_WB[arm]) @ X_WG, psi_).feasible.any())


def hold_on_elbow(session, arm: int = LEFT) -> np.ndarray:
    """Throw `arm`'s elbow into the band; the arm holds at the band's edge. The held q."""
    X = fk_world(session.q)[arm]
    assert not solvable(arm, X, IN_BAND)
    session.set_psi(arm, IN_BAND)
    steps(session, 300)  # 1 rad/s: the walk reaches the band's edge within 120 ticks
    assert not session.status().ok
    return session.q.copy()


def test_reachable_gizmo_target_after_elbow_hold_clears_the_status(session):
    q_held = hold_on_elbow(session)
    st = session.status()
    assert st.text == HELD_TEXT and st.arms == (HELD_TEXT, "ok")
    psi_held = psi(q_held[ARM[LEFT]])
    steps(session, 20)  # nothing changes by itself: still held, right there
    assert np.array_equal(session.q, q_held) and session.status().text == HELD_TEXT
    X = fk_world(q_held)[LEFT]
    X[:3, 3] += [0.02, -0.01, 0.03]
    assert solvable(LEFT, X, psi_held)  # reachable with the elbow the arm holds
    session.set_target(LEFT, X)
    steps(session, 30)
    st = session.status()
    assert st.ok and st.text == "ok" and st.arms == ("ok", "ok")
    p, r = pose_error(X, fk_world(session.q)[LEFT])
    assert p <= 1e-9 and r <= 1e-9  # it went there
    assert math.isclose(psi(session.q[ARM[LEFT]]), psi_held, abs_tol=1e-9)
    assert math.isclose(session.intent().psi[LEFT], psi_held, abs_tol=1e-12)
    assert session.elbow_resets == [1, 0]


def test_elbow_slider_back_out_of_the_band_clears_the_status(session):
    q_held = hold_on_elbow(session)
    back = psi(q_held[ARM[LEFT]]) + math.radians(20.0)  # back the way it came
    session.set_psi(LEFT, back)
    steps(session, 60)
    st = session.status()
    assert st.ok and st.text == "ok"
    assert math.isclose(psi(session.q[ARM[LEFT]]), back, abs_tol=1e-9)
    assert session.elbow_resets == [0, 0]  # the slider's own value was used


def test_unreachable_target_still_holds(session):
    """A new target clears a hold only by solving: out of reach stays held."""
    hold_on_elbow(session)
    X = session.intent_pose(LEFT)
    X[:3, 3] += [0.0, 1.5, 0.0]
    session.set_target(LEFT, X)
    steps(session, 400)
    st = session.status()
    assert not st.ok and st.arms[LEFT].startswith("held: left arm out of reach")


def test_locked_follower_elbow_hold_then_control_target_clears_it(session):
    session.set_lock(True, RIGHT)  # right controls, left follows
    session.step()
    latch = X_LR(session.q)
    session.set_psi(LEFT, IN_BAND)
    steps(session, 300)
    st = session.status()
    assert st.locked and st.text == f"{HELD_TEXT} (locked)"
    X_WL, X = fk_world(session.q)
    X_RL = np.linalg.inv(X) @ X_WL  # the latched follower pose in the leader's frame
    X[:3, 3] += [0.02, 0.0, 0.0]
    assert solvable(RIGHT, X, psi(session.q[ARM[RIGHT]]))  # reachable at the held elbows
    assert solvable(LEFT, X @ X_RL, psi(session.q[ARM[LEFT]]))
    session.set_target(RIGHT, X)
    steps(session, 30)
    st = session.status()
    assert st.ok and st.locked and st.text == "ok"
    assert np.allclose(fk_world(session.q)[RIGHT][:3, 3], X[:3, 3], atol=1e-9)
    p, r = pose_error(latch, X_LR(session.q))
    assert p <= 1e-10 and r <= 1e-9


@pytest.fixture
def ui(session):
    from worker.jobs.teleop import start_viser
    from worker.teleop.viser_ui import TeleopUI

    server, url = start_viser((18300, 18399))
    ui = TeleopUI(server, session, lambda ep, name: "saved")
    client = ViserClient(url)
    wait_until(lambda: server.get_clients(), timeout=10, what="client connect")
    yield ui, client
    client.close()
    server.stop()


def test_gui_status_and_slider_after_elbow_hold_and_gizmo_move(ui, session):
    ui_, client = ui
    client.set_gui(ui_.sliders[LEFT]._impl.uuid, math.degrees(IN_BAND))
    wait_until(lambda: session.intent().psi[LEFT] == pytest.approx(IN_BAND), timeout=10,
               what="slider callback")  # fmt: skip
    steps(session, 300)
    ui_.refresh()
    assert ui_.status.content == f"**status:** {HELD_TEXT} · unlocked"
    psi_held = psi(session.q[ARM[LEFT]])
    X = fk_world(session.q)[LEFT]
    target = X[:3, 3] + [0.02, -0.01, 0.03]
    client.drag_gizmo("/target_left", ui_.gizmos[LEFT].wxyz, target)
    wait_until(lambda: session.elbow_resets[LEFT] == 1, timeout=10, what="gizmo callback")
    steps(session, 30)
    ui_.refresh()
    assert ui_.status.content == "**status:** ok · unlocked"
    # the slider shows the elbow the arm holds, and setting it did not move the intent
    assert ui_.sliders[LEFT].value == pytest.approx(math.degrees(psi_held), abs=1e-9)
    assert session.intent().psi[LEFT] == pytest.approx(psi_held, abs=1e-12)
    assert np.allclose(fk_world(session.q)[LEFT][:3, 3], target, atol=1e-9)


@pytest.mark.parametrize("control", [LEFT, RIGHT])
def test_gui_follower_elbow_slider_while_locked_moves_only_its_elbow(ui, session, control):
    ui_, client = ui
    follower = 1 - control
    client.set_gui(ui_.control._impl.uuid, ("left", "right")[control])
    wait_until(lambda: ui_.control.value == ("left", "right")[control], timeout=10,
               what="dropdown update")  # fmt: skip
    client.set_gui(ui_.lock._impl.uuid, True)
    wait_until(lambda: session.lock_requested, timeout=10, what="lock callback")
    session.step()
    assert session.status().locked
    q0 = session.q.copy()
    X_f0, latch = fk_world(q0)[follower], X_LR(q0)
    psi0 = psi(q0[ARM[follower]])
    new = math.degrees(psi0) + 30.0
    client.set_gui(ui_.sliders[follower]._impl.uuid, new)
    wait_until(lambda: session.intent().psi[follower] == pytest.approx(math.radians(new)),
               timeout=10, what="slider callback")  # fmt: skip
    for _ in range(80):  # 30 deg at 1 rad/s: 53 ticks
        session.step()
        p, r = pose_error(X_f0, fk_world(session.q)[follower])
        assert p <= 1e-9 and r <= 1e-9  # the follower's gripper stays put
        p, r = pose_error(latch, X_LR(session.q))
        assert p <= 1e-10 and r <= 1e-9  # the locked relative transform stays
    q = session.q
    assert np.array_equal(q[ARM[control]], q0[ARM[control]])  # the leader did not move
    assert np.abs(q[ARM[follower]] - q0[ARM[follower]]).max() > 0.1  # the follower's joints did
    assert psi(q[ARM[follower]]) == pytest.approx(math.radians(new), abs=1e-9)
    ui_.refresh()
    assert ui_.status.content.startswith("**status:** ok · locked")
    assert f"{('left', 'right')[follower]} {new:.1f}" in ui_.elbows.content
