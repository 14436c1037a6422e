"""Cameras: the scene cameras see the box and both grippers at reset; a wrist camera sees the
box when its gripper is at the pre-grasp pose (segmentation masks, real rendering)."""

import numpy as np
import pytest

from control.vocab import CAMERA_NAMES
from worker.demos.plan import grasp_points, grasp_yaws
from worker.demos.stream import top_down
from worker.robot import model
from worker.robot.geometry import inverse
from worker.robot.ik import SewIK
from worker.sim.cameras import CameraConfig, Cameras, intrinsics, split_segmentation
from worker.sim.gripper import FINGER_LINKS, PALM_LINK
from worker.sim.scene import BoxPose2D, Scene

GRIPPER_LINKS = (PALM_LINK, *FINGER_LINKS)


@pytest.fixture(scope="module")
def scene():
    s = Scene()
    yield s
    s.close()


def _pixels(mask: np.ndarray, body: int, links=None) -> int:
    b, link = split_segmentation(mask)
    sel = b == body
    if links is not None:
        sel &= np.isin(link, links)
    return int(sel.sum())


@pytest.mark.parametrize("box", [BoxPose2D(0.0, 0.6, 0.0), BoxPose2D(-0.18, 0.56, 0.35)])
def test_scene_cameras_see_box_and_both_grippers(scene, box):
    scene.reset(box)
    cams = Cameras(scene, CameraConfig(width=96, height=96))
    for name in ("cam_front", "cam_side"):
        rgb, _, mask = cams.render(name, segmentation=True)
        assert rgb.shape == (96, 96, 3) and rgb.dtype == np.uint8
        assert _pixels(mask, scene.box) >= 20, name
        for arm in scene.arms:
            assert _pixels(mask, arm, GRIPPER_LINKS) >= 3, (name, arm)


def test_all_four_cameras_render_distinct_images(scene):
    scene.reset(BoxPose2D(0.05, 0.6, 0.1))
    cams = Cameras(scene, CameraConfig(width=64, height=48, depth=True))
    imgs = cams.render_all()
    for n in CAMERA_NAMES:
        assert imgs[n].shape == (48, 64, 3)
        assert imgs[f"{n}_depth"].shape == (48, 64)
        assert imgs[n].std() > 5  # not a blank frame
    assert not np.array_equal(imgs["cam_front"], imgs["cam_side"])


def test_wrist_camera_sees_box_at_pregrasp(scene):
    box = BoxPose2D(0.03, 0.62, -0.2)
    scene.reset(box)
    g = grasp_points(box.x, box.y, box.theta) + [0, 0, 0.10]
    yaw = grasp_yaws(box.theta)
    ik = SewIK()
    q = np.array(scene.joints())
    for a, psi in ((0, 0.5), (1, np.pi - 0.5)):
        X_BG = inverse(model.X_WB[a]) @ top_down(g[a], yaw[a])
        r = ik.ik_nearest(X_BG, psi, q[7 * a : 7 * a + 7])
        assert r.ok, r.reason
        q[7 * a : 7 * a + 7] = r.q
    scene.reset(box, q)
    cams = Cameras(scene)
    for name in ("cam_wrist_left", "cam_wrist_right"):
        _, _, mask = cams.render(name, segmentation=True)
        frac = _pixels(mask, scene.box) / mask.size
        assert frac > 0.05, (name, frac)


def test_intrinsics_match_projection_of_a_known_point(scene):
    """Project the box centre with K and the camera pose; the box must be at that pixel."""
    box = BoxPose2D(0.1, 0.6, 0.0)
    scene.reset(box)
    cams = Cameras(scene, CameraConfig(width=96, height=96))
    X_WC = cams.camera_pose("cam_front")
    p_C = inverse(X_WC) @ np.array([box.x, box.y, 0.04, 1.0])
    K = intrinsics("cam_front", 96, 96)
    u, v, w = K @ p_C[:3]
    _, _, mask = cams.render("cam_front", segmentation=True)
    body, _ = split_segmentation(mask)
    assert body[int(v / w), int(u / w)] == scene.box
