"""Gripper: generated URDF (meshes from pybullet_data, never copied), coupled fingers,
force-limited grip near the friction limit (a weaker grip cannot lift the 2 kg box)."""

import re
from pathlib import Path

import numpy as np
import pybullet_data
import pytest

from worker.demos.expert import Demonstrator, ExpertConfig
from worker.episode.stream import TeleopStream
from worker.sim import layout
from worker.sim.env import BimanualBoxEnv, EnvConfig
from worker.sim.gripper import FINGER_LINKS, GripperSpec, arm_with_gripper_urdf_text
from worker.sim.scene import BoxPose2D, Scene, SceneConfig


@pytest.mark.parametrize("visual", ["mesh", "primitive"])
def test_urdf_uses_absolute_pybullet_data_meshes(visual):
    text = arm_with_gripper_urdf_text(visual)
    meshes = re.findall(r'filename="([^"]+)"', text)
    assert meshes and all(m.startswith(pybullet_data.getDataPath()) for m in meshes)
    assert all(Path(m).is_file() for m in meshes)
    assert text.count('type="prismatic"') == 2 and text.count('type="revolute"') == 7
    repo = Path(__file__).resolve().parents[2]
    assert not list((repo / "worker").rglob("*.stl")) and not list((repo / "worker").rglob("*.obj"))


@pytest.fixture(scope="module")
def scene():
    s = Scene()
    yield s
    s.close()


def test_fingers_are_coupled(scene):
    """Drive finger a only (b's motor off): the gear constraint makes b follow."""
    scene.reset(BoxPose2D(0.0, 0.6, 0.0))
    c, arm = scene.client, scene.arms[0]
    a, b = FINGER_LINKS
    c.setJointMotorControl2(arm, b, c.VELOCITY_CONTROL, force=0)
    c.setJointMotorControl2(arm, a, c.POSITION_CONTROL, targetPosition=0.02, force=40)
    for _ in range(240):
        scene.step()
    qa, qb = (c.getJointState(arm, j)[0] for j in (a, b))
    assert qa == pytest.approx(0.02, abs=2e-3) and qb == pytest.approx(qa, abs=1e-3)


def _until(phase):
    """Stream edit: stop the plan after the last tick of `phase`."""

    def edit(st):
        k = int(np.flatnonzero(st.phase == phase)[-1]) + 1
        return TeleopStream(st.t[:k], st.X_WG[:k], st.psi[:k], st.lock[:k], st.control_arm[:k],
                            st.grip[:k], st.phase[:k])  # fmt: skip

    return edit


def _expert(force: float):
    cfg = EnvConfig(scene=SceneConfig(gripper=GripperSpec(finger_force=force)), cameras=None)
    env = BimanualBoxEnv(cfg)
    return env, Demonstrator(env, ExpertConfig(images=False))


def test_closed_grip_squeezes_with_the_force_limit():
    env, d = _expert(9.0)
    d.run(0, box=BoxPose2D(0.0, 0.6, 0.0), edit=_until("settle"))
    f = env.scene.finger_box_forces()
    env.close()
    assert np.all(f > 0)
    # each finger pushes with its drive's force limit (gear constraint shares the load)
    assert f.sum(axis=1) == pytest.approx([18.0, 18.0], rel=0.15)


def test_grip_below_the_friction_limit_cannot_carry_the_box():
    """4 fingers x mu 0.6 x 6 N = 14.4 N < 19.6 N box weight: the same demo fails."""
    env, d = _expert(6.0)
    ep = d.run(0, box=BoxPose2D(0.0, 0.6, 0.0))
    env.close()
    assert ep.outcome in ("III", "IV")
    assert layout.BOX_MASS * 9.81 > 4 * layout.BOX_FRICTION * 6.0
