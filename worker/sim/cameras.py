"""Scene and wrist cameras rendered with PyBullet's TinyRenderer (CPU, deterministic).

Cameras (pinhole, square pixels, principal point at the image centre; OpenGL look-at):

| name | mount | eye (m) | looks at | vertical FOV |
|---|---|---|---|---|
| cam_front | world | (0, 1.55, 1.10) | (0, 0.38, 0.22) | 55 deg |
| cam_side | world | (1.05, 0.95, 1.05) | (0, 0.38, 0.18) | 55 deg |
| cam_wrist_left / _right | link_7 | (0.045, 0, 0.09) in link_7 | (0, 0, 0.30) in link_7 | 75 deg |

Intrinsics for an H x W image: f_y = (H/2) / tan(fov/2), f_x = f_y (aspect 1), c = (W/2, H/2).
Extrinsics: `view_matrix(name)` is the OpenGL world-to-camera matrix (column-major 16), and
`camera_pose(name)` the camera pose X_WC (camera z = viewing direction, y = image down).
The wrist camera sits beside the palm on link_7's +x side (toward the box centre in the grasp
the demonstrator uses) and looks along the approach axis past the fingers.

Why these render settings: with no shadows, no segmentation buffer unless asked, flat lighting
and the projection matrix built once, TinyRenderer at 96x96 costs a few ms per camera (see
bench/bench_sim.py).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import pybullet as p

from control.vocab import CAMERA_NAMES, LEFT, RIGHT, SCENE_CAMERAS, WRIST_CAMERAS
from worker.sim.scene import Scene

_FRONT, _SIDE = SCENE_CAMERAS
# Scene cameras: (eye, look-at point) in W. Wrist cameras: the arm whose link_7 carries them.
SCENE_EYE_TARGET: dict[str, tuple[tuple[float, ...], tuple[float, ...]]] = {
    _FRONT: ((0.0, 1.55, 1.10), (0.0, 0.38, 0.22)),
    _SIDE: ((1.05, 0.95, 1.05), (0.0, 0.38, 0.18)),
}
WRIST_ARM: dict[str, int] = dict(zip(WRIST_CAMERAS, (LEFT, RIGHT), strict=True))
SCENE_FOV = 55.0
WRIST_FOV = 75.0
P_7C_EYE = np.array([0.045, 0.0, 0.09])  # wrist camera eye in link_7
P_7C_TARGET = np.array([0.0, 0.0, 0.30])
NEAR, FAR = 0.02, 4.0


@dataclass(frozen=True)
class CameraConfig:
    width: int = 96
    height: int = 96
    names: tuple[str, ...] = CAMERA_NAMES
    depth: bool = False


def intrinsics(name: str, width: int, height: int) -> np.ndarray:
    """3x3 pinhole K of camera `name` at the given resolution."""
    fov = WRIST_FOV if name in WRIST_CAMERAS else SCENE_FOV
    f = (height / 2) / math.tan(math.radians(fov) / 2)
    return np.array([[f, 0, width / 2], [0, f, height / 2], [0, 0, 1.0]])


def _look_at_pose(eye: np.ndarray, target: np.ndarray, up: np.ndarray) -> np.ndarray:
    z = target - eye
    z = z / np.linalg.norm(z)
    x = np.cross(-up, z)
    x = x / np.linalg.norm(x)
    y = np.cross(z, x)
    X = np.eye(4)
    X[:3, :3] = np.c_[x, y, z]
    X[:3, 3] = eye
    return X


def split_segmentation(mask: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(body ids, link indices) of a segmentation image; background has body -1."""
    body = np.where(mask >= 0, mask & ((1 << 24) - 1), -1)
    link = np.where(mask >= 0, (mask >> 24) - 1, -2)
    return body, link


class Cameras:
    """Renders the configured cameras of one scene; projection matrices are built once."""

    def __init__(self, scene: Scene, config: CameraConfig | None = None) -> None:
        self.scene = scene
        self.config = config or CameraConfig()
        aspect = self.config.width / self.config.height
        c = scene.client
        self._proj = {
            n: c.computeProjectionMatrixFOV(
                WRIST_FOV if n in WRIST_CAMERAS else SCENE_FOV, aspect, NEAR, FAR
            )
            for n in self.config.names
        }
        self._static_view = {
            n: c.computeViewMatrix(eye, tgt, (0, 0, 1))
            for n, (eye, tgt) in SCENE_EYE_TARGET.items()
        }

    def eye_target_up(self, name: str) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        if name in SCENE_EYE_TARGET:
            eye, tgt = SCENE_EYE_TARGET[name]
            return np.asarray(eye), np.asarray(tgt), np.array([0.0, 0, 1])
        c = self.scene.client
        s = c.getLinkState(self.scene.arms[WRIST_ARM[name]], 6, computeForwardKinematics=True)
        R = np.asarray(c.getMatrixFromQuaternion(s[5])).reshape(3, 3)
        p0 = np.asarray(s[4])
        return p0 + R @ P_7C_EYE, p0 + R @ P_7C_TARGET, R[:, 1]

    def camera_pose(self, name: str) -> np.ndarray:
        """X_WC (z along the view, y down the image)."""
        return _look_at_pose(*self.eye_target_up(name))

    def view_matrix(self, name: str) -> tuple:
        if name in self._static_view:
            return self._static_view[name]
        eye, tgt, up = self.eye_target_up(name)
        return self.scene.client.computeViewMatrix(tuple(eye), tuple(tgt), tuple(up))

    def render(
        self, name: str, segmentation: bool = False
    ) -> tuple[np.ndarray, np.ndarray | None, np.ndarray | None]:
        """(rgb (H, W, 3) uint8, depth (H, W) metres or None, segmentation or None).

        Segmentation pixels are body_id + ((link_index + 1) << 24), -1 for background
        (`split_segmentation` separates them)."""
        cfg = self.config
        flags = (
            p.ER_SEGMENTATION_MASK_OBJECT_AND_LINKINDEX
            if segmentation
            else p.ER_NO_SEGMENTATION_MASK
        )
        w, h, rgba, zbuf, seg = self.scene.client.getCameraImage(
            cfg.width, cfg.height, self.view_matrix(name), self._proj[name],
            shadow=0, renderer=p.ER_TINY_RENDERER, flags=flags,
        )  # fmt: skip
        rgb = np.asarray(rgba, dtype=np.uint8).reshape(h, w, 4)[:, :, :3]
        depth = None
        if cfg.depth:
            z = np.asarray(zbuf, dtype=np.float64).reshape(h, w)
            depth = FAR * NEAR / (FAR - (FAR - NEAR) * z)
        mask = np.asarray(seg, dtype=np.int32).reshape(h, w) if segmentation else None
        return rgb, depth, mask

    def render_all(self) -> dict[str, np.ndarray]:
        """RGB of every configured camera (and `<name>_depth` when depth is on)."""
        out: dict[str, np.ndarray] = {}
        for n in self.config.names:
            rgb, depth, _ = self.render(n)
            out[n] = rgb
            if depth is not None:
                out[f"{n}_depth"] = depth.astype(np.float32)
        return out
