"""The iiwa serial chain as arrays, for batched kinematics in numpy and torch.

Two independent sources of the same geometry: ``chain_from_kinematics`` (the joint origins
of worker.robot.kinematics, full-precision pi, used by the analytic route) and
``chain_from_urdf_xml`` (rpy/xyz read from pybullet_data's URDF here, used by the autodiff
route), so the curvature routes share no kinematics code. Every joint of
kuka_iiwa/model.urdf is revolute about its own z axis; link_7's frame is joint 7's frame.
The URDF writes pi with 11 digits (docs/pitfalls.md); ``exact_pi`` patches them as the robot
package does, so both sources agree to ~1e-16 instead of ~1e-11.
"""

from __future__ import annotations

import math
import pathlib
import xml.etree.ElementTree as ET
from dataclasses import dataclass
from functools import lru_cache

import numpy as np

from worker.robot.model import X_7G, X_WL0, X_WR0, iiwa_urdf_path

N_ARM = 7


@dataclass(frozen=True)
class BimanualChain:
    """Fixed geometry of the two-arm system.

    X_PJ: (7, 4, 4) pose of joint i's frame in joint i-1's frame at q_i = 0 (joint 0's
    parent is the arm base, URDF link_0). X_WB: (2, 4, 4) base poses [left, right] in W.
    X_7G: (4, 4) tool frame G in link_7. Joint i rotates about the z axis of its frame.
    """

    X_PJ: np.ndarray
    X_WB: np.ndarray
    X_7G: np.ndarray


def _rpy_matrix(r: float, p: float, y: float) -> np.ndarray:
    """URDF fixed-axis roll-pitch-yaw: R = Rz(y) Ry(p) Rx(r)."""
    cr, sr, cp, sp, cy, sy = np.cos(r), np.sin(r), np.cos(p), np.sin(p), np.cos(y), np.sin(y)
    Rx = np.array([[1, 0, 0], [0, cr, -sr], [0, sr, cr]])
    Ry = np.array([[cp, 0, sp], [0, 1, 0], [-sp, 0, cp]])
    Rz = np.array([[cy, -sy, 0], [sy, cy, 0], [0, 0, 1]])
    return Rz @ Ry @ Rx


def _bimanual(X_PJ: np.ndarray) -> BimanualChain:
    X_PJ.setflags(write=False)
    X_WB = np.stack([X_WL0, X_WR0])
    X_WB.setflags(write=False)
    return BimanualChain(X_PJ=X_PJ, X_WB=X_WB, X_7G=np.asarray(X_7G))


@lru_cache(maxsize=4)
def chain_from_urdf_xml(path: pathlib.Path | None = None, exact_pi: bool = True) -> BimanualChain:
    """Joint placements read from the URDF's <origin> tags (revolute joints, axis z checked)."""
    text = pathlib.Path(path or iiwa_urdf_path()).read_text()
    if exact_pi:
        text = text.replace("1.57079632679", repr(math.pi / 2))
        text = text.replace("3.14159265359", repr(math.pi))
    root = ET.fromstring(text)
    joints = [j for j in root.findall("joint") if j.get("type") == "revolute"]
    if len(joints) != N_ARM:
        raise ValueError(f"expected {N_ARM} revolute joints, found {len(joints)}")
    X_PJ = np.tile(np.eye(4), (N_ARM, 1, 1))
    for i, joint in enumerate(joints):
        axis = np.array([float(v) for v in joint.find("axis").get("xyz").split()])
        if not np.allclose(axis, [0.0, 0.0, 1.0]):
            raise ValueError(f"joint {joint.get('name')} axis {axis} is not +z")
        origin = joint.find("origin")
        X_PJ[i, :3, :3] = _rpy_matrix(*[float(v) for v in origin.get("rpy").split()])
        X_PJ[i, :3, 3] = [float(v) for v in origin.get("xyz").split()]
    return _bimanual(X_PJ)


@lru_cache(maxsize=1)
def chain_from_kinematics() -> BimanualChain:
    """Joint placements from worker.robot.kinematics.JOINT_ORIGINS (the project's FK)."""
    from worker.robot.kinematics import JOINT_ORIGINS

    X_PJ = np.tile(np.eye(4), (N_ARM, 1, 1))
    for i, (xyz, rpy) in enumerate(JOINT_ORIGINS):
        X_PJ[i, :3, :3] = _rpy_matrix(*rpy)
        X_PJ[i, :3, 3] = xyz
    return _bimanual(X_PJ)
