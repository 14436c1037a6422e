"""Grasp calibration (issue 14, docs/WORLD.md): the grasp-model options leave today's worlds
as they were, the compliant wrist mount's internal force on constructed holds matches its
spring model, the offset edit and the cell statistics, and a slow check that in the chosen
world a 3 cm / 6 deg offset fails more often than a clean carry."""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.stats import binomtest

from control.world import WORLDS, resolve_world
from worker.demos.expert import Demonstrator, ExpertConfig
from worker.episode.stream import TeleopStream
from worker.evaluation.calibration import (
    Cell,
    MeteredEnv,
    calibrate,
    grid,
    offset_edit,
    offset_G,
    summarize_cell,
)
from worker.sim import layout
from worker.sim.gripper import GripperSpec, arm_with_gripper_urdf_text
from worker.sim.world import env_config

CHOSEN = "compliant-9N"
MU = layout.BOX_FRICTION * 1.0
MG = layout.BOX_MASS * 9.81


def test_default_worlds_keep_the_rigid_grasp():
    """None options: the URDF text and the gripper spec of tight-9N / firm-16N are today's."""
    for name in ("tight-9N", "firm-16N"):
        spec = env_config(WORLDS[name]).scene.gripper
        assert spec.mount_stiffness is None and spec.pad_stiffness is None
        assert spec == GripperSpec(finger_force=WORLDS[name].grip_force_n)
    rigid = arm_with_gripper_urdf_text("primitive")
    assert '<joint name="gripper_mount" type="fixed">' in rigid
    soft = arm_with_gripper_urdf_text("primitive", compliant_mount=True)
    assert '<joint name="gripper_mount" type="prismatic"><axis xyz="1 0 0"/>' in soft
    assert soft.replace(soft[soft.index('<joint name="gripper_mount"') :].split("\n")[0], "") == (
        rigid.replace('<joint name="gripper_mount" type="fixed">', "")
    )
    assert WORLDS[CHOSEN].gripper.mount_stiffness is not None


def test_world_fields_validate():
    w = resolve_world("firm-16N", {"gripper.mount_stiffness": 500})
    assert w.gripper.mount_stiffness == 500 and w.name == "firm-16N*"
    with pytest.raises(ValueError, match="world.gripper.mount_stiffness"):
        resolve_world("firm-16N", {"gripper.mount_stiffness": -1})


def test_offset_in_the_tool_frame():
    X = offset_G("stretch", 0.02, 0.0)
    np.testing.assert_allclose(X[:3, 3], [-0.02, 0, 0])  # G x points to the box centre
    X = offset_G("sideways", 0.01, math.radians(90))
    np.testing.assert_allclose(X[:3, 3], [0, 0.01, 0])
    np.testing.assert_allclose(X[:3, :3] @ [1, 0, 0], [0, 1, 0], atol=1e-12)  # about G z
    X = offset_G("twist", 0.03, math.radians(90))
    np.testing.assert_allclose(X[:3, 3], 0)
    np.testing.assert_allclose(X[:3, :3] @ [0, 1, 0], [0, 0, 1], atol=1e-12)  # about G x
    with pytest.raises(ValueError, match="family"):
        offset_G("bend", 0.01, 0.0)


def _stream(n: int = 300) -> TeleopStream:
    phase = np.array(["approach"] * 100 + ["lift"] * 50 + ["carry"] * 100 + ["place"] * 50)
    X = np.tile(np.eye(4), (n, 2, 1, 1))
    return TeleopStream(
        t=0.01 * np.arange(1, n + 1), X_WG=X, psi=np.zeros((n, 2)),
        lock=np.r_[np.zeros(100, bool), np.ones(200, bool)], control_arm=np.zeros(n, np.int8),
        grip=np.ones((n, 2)), phase=phase[:n],
    )  # fmt: skip


@pytest.mark.parametrize("mode", ["abrupt", "drift"])
def test_offset_edit_moves_the_right_gripper_after_the_lift(mode):
    s = _stream()
    marks: dict = {}
    out = offset_edit("stretch", mode, 0.03, 0.0, marks)(s)
    assert marks["t_offset"] == pytest.approx(1.5)  # end of the lift
    dx = out.X_WG[:, 1, 0, 3]
    np.testing.assert_array_equal(dx[:150], 0.0)  # untouched before
    np.testing.assert_array_equal(out.X_WG[:, 0], s.X_WG[:, 0])  # the left arm never
    assert not out.lock[150:].any() and out.lock[100:150].all()
    np.testing.assert_allclose(dx[-1], -0.03)  # kept to the end
    full = np.flatnonzero(np.isclose(dx, -0.03))[0]
    # abrupt: 0.5 s after the lift; drift: at the end of the carry (linear)
    assert full == (199 if mode == "abrupt" else 249)
    if mode == "drift":
        np.testing.assert_allclose(np.diff(dx[151:249]), -0.03 / 100, rtol=1e-6)
    assert offset_edit("stretch", mode, 0.0, 0.0)(s) is s  # clean carry: unchanged


def test_cell_summary_and_wilson():
    trials = [{"outcome": o, "f_mean": f, "f_max": f, "tension_mean": f, "tension_max": f,
               "tau_mean": 0.1, "pad_normal_mean": 36.0}
              for o, f in [("I", 1.0), ("III", 3.0), ("II", None), ("III", 2.0)]]  # fmt: skip
    row = summarize_cell(Cell("stretch", "abrupt", 0.02, 4.0), trials)
    assert row["n"] == 4 and row["failures"] == 2 and row["fail_rate"] == 0.5
    ci = binomtest(2, 4).proportion_ci(0.95, method="wilson")
    assert row["fail_low"] == pytest.approx(ci.low) and row["fail_high"] == pytest.approx(ci.high)
    assert row["outcomes"] == {"I": 1, "II": 1, "III": 2, "IV": 0}
    assert row["f_int_mean"] == pytest.approx(2.0)  # None (never carried) left out
    cells = grid(["stretch", "twist"], ["abrupt", "drift"], [(0.0, 0.0), (0.01, 2.0)])
    assert cells[0] == Cell("stretch", "abrupt", 0.0, 0.0) and len(cells) == 5


def test_calibrate_on_a_tiny_grid():
    cells = [Cell("stretch", "abrupt", 0.0, 0.0), Cell("sideways", "drift", 0.01, 2.0)]
    out = calibrate(WORLDS["firm-16N"], [2000], cells)
    assert [(c["family"], c["mode"], c["n"]) for c in out["cells"]] == [
        ("stretch", "abrupt", 1), ("sideways", "drift", 1)]  # fmt: skip
    assert len(out["trials"]) == 2 and out["world"]["name"] == "firm-16N"
    for c in out["cells"]:
        assert c["failures"] == 0 and c["fail_low"] == 0.0 and 0.7 < c["fail_high"] < 0.85
        assert c["pad_normal_mean"] == pytest.approx(4 * 16.0, rel=0.05)  # four 16 N fingers


def _hold_after_lift(stretch: float, hold_s: float = 3.0):
    """An edit: the pick-and-place stream up to the end of the lift, then (unlocked) the
    right gripper moved `stretch` outward along the box in 0.5 s and everything held."""

    def edit(s: TeleopStream) -> TeleopStream:
        k0 = int(np.flatnonzero(s.phase == "lift")[-1]) + 1
        n = round(hold_s * 100)
        dt = float(s.t[1] - s.t[0])
        t = np.r_[s.t[:k0], s.t[k0 - 1] + dt * np.arange(1, n + 1)]

        def rep(a: np.ndarray) -> np.ndarray:
            return np.concatenate([a[:k0], np.repeat(a[k0 - 1 : k0], n, axis=0)])

        phase = np.r_[s.phase[:k0], ["hold"] * n]
        held = TeleopStream(
            t, rep(s.X_WG), rep(s.psi), rep(s.lock), rep(s.control_arm), rep(s.grip), phase
        )
        return offset_edit("stretch", "abrupt", stretch, 0.0)(held)

    return edit


@pytest.fixture(scope="module")
def holds():
    """Still and 1 cm stretched holds in the chosen world, measured from 1 s after the lift."""
    env = MeteredEnv(WORLDS[CHOSEN])
    demo = Demonstrator(env, ExpertConfig(images=False))
    out = {}
    try:
        for name, d in (("still", 0.0), ("stretch", 0.01)):
            edit = _hold_after_lift(d)
            env.meter.rows = []

            def arm(s, edit=edit):
                env.meter.t_from = float(s.t[np.flatnonzero(s.phase == "lift")[-1]]) + 1.0
                return edit(s)

            demo.run(2000, "eval", edit=arm)
            out[name] = env.meter.summary()
    finally:
        env.close()
    return out


def test_static_hold_is_free_of_internal_force(holds):
    """Hanging still in the compliant mounts: |f_int| a small fraction of one gripper's friction
    capacity mu (N_a + N_b), the baseline the internal force is judged by."""
    s = holds["still"]
    capacity = MU * s["pad_normal_mean"] / 2
    assert s["n_steps"] > 400 and capacity > 9.0
    assert s["f_mean"] < 0.1 * capacity and abs(s["tension_mean"]) < 0.5


def test_commanded_stretch_matches_the_mount_springs(holds):
    """A 1 cm stretch loads the two mounts in series: the tension from the contact forces is
    the springs' k x read from the joint states (within 10 %), and k / 2 x 1 cm within 25 %
    (below the Coulomb limit sqrt((mu (N_a + N_b))^2 - (m g / 2)^2), so nothing slides)."""
    s, k = holds["stretch"], WORLDS[CHOSEN].gripper.mount_stiffness
    N = s["pad_normal_mean"] / 2
    limit = math.sqrt((MU * N) ** 2 - (MG / 2) ** 2)
    assert k / 2 * 0.01 < limit
    assert s["tension_mean"] == pytest.approx(s["mount_force_mean"], rel=0.1)
    assert s["tension_mean"] == pytest.approx(k / 2 * 0.01, rel=0.25)
    assert s["tension_mean"] > 5 * abs(holds["still"]["tension_mean"])


@pytest.mark.slow
def test_offset_fails_more_often_than_a_clean_carry_in_the_chosen_world():
    seeds = list(range(2000, 2010))
    cells = [Cell("stretch", "abrupt", 0.0, 0.0), Cell("stretch", "abrupt", 0.03, 6.0)]
    clean, off = calibrate(WORLDS[CHOSEN], seeds, cells)["cells"]
    print(f"failures: clean {clean['failures']}/10, 3 cm / 6 deg {off['failures']}/10")
    assert clean["failures"] <= 1
    assert off["failures"] >= clean["failures"] + 3
