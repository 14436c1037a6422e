"""Bimanual iiwa 14 model constants: URDF location, limits, base poses and tool frames.

Task frame W: origin midway between the two arm bases at table height, +y toward the table,
+z up. Both arms stand side by side, 0.50 m apart, yawed +90 deg so that each base's +x axis
points along W's +y (toward the table). These are the layout of docs/specs/scene.md,
checked there for pick, carry and reach.

Tool frame G sits at the gripper's grasp centre: the mechanical flange F is 0.045 m beyond the
URDF's link_7 origin along link_7's z (the URDF has no flange frame), and G is a further
0.115 m along the flange z axis, with the same orientation as link_7.
"""

from __future__ import annotations

import math
import pathlib

import numpy as np

LEFT = 0
RIGHT = 1
ARM_NAMES = ("left", "right")
N_JOINTS = 7

# Joint limits from the URDF (rad). All are below pi, so every wrapped angle has exactly one
# representative inside the limits.
Q_HI = np.array(
    [2.96705972839, 2.09439510239, 2.96705972839, 2.09439510239, 2.96705972839, 2.09439510239,
     3.05432619099]
)  # fmt: skip
Q_LO = -Q_HI
# Datasheet velocity limits of the iiwa 14 R820 (the URDF's 10 rad/s is a placeholder).
V_MAX = np.deg2rad([85.0, 85.0, 100.0, 75.0, 130.0, 135.0, 135.0])

# Ideal product-of-exponentials geometry (docs/specs/sew_ik.md §2.2), metres.
D_BS = 0.36  # base to shoulder S (joint 2 origin)
D_SE = 0.42  # shoulder to elbow E (joint 4 origin)
D_EW = 0.40  # elbow to wrist centre Wc (joint 6 origin)
D_W7 = 0.081  # wrist centre to the link_7 origin
FLANGE_OFFSET = 0.045  # link_7 origin to flange F, along link_7 z
TOOL_OFFSET = 0.115  # flange F to grasp centre G, along the flange z
D_7G = FLANGE_OFFSET + TOOL_OFFSET  # link_7 origin to G
D_WG = D_W7 + D_7G  # wrist centre to G (0.241 m)
REACH_MAX = D_SE + D_EW  # shoulder-to-wrist distance with a straight elbow


def _translation_z(d: float) -> np.ndarray:
    X = np.eye(4)
    X[2, 3] = d
    return X


X_7F = _translation_z(FLANGE_OFFSET)  # flange in link_7
X_FG = _translation_z(TOOL_OFFSET)  # grasp centre in flange
X_7G = _translation_z(D_7G)  # grasp centre in link_7


def _base_pose(x: float, yaw: float) -> np.ndarray:
    c, s = math.cos(yaw), math.sin(yaw)
    X = np.eye(4)
    X[:3, :3] = [[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]]
    X[0, 3] = x
    return X


BASE_YAW = math.pi / 2
X_WL0 = _base_pose(-0.25, BASE_YAW)  # left arm base (URDF link_0) in W
X_WR0 = _base_pose(+0.25, BASE_YAW)  # right arm base in W
X_WB = (X_WL0, X_WR0)  # indexed by LEFT / RIGHT

for _a in (Q_HI, Q_LO, V_MAX, X_7F, X_FG, X_7G, X_WL0, X_WR0):
    _a.setflags(write=False)  # module constants are shared: make accidental writes fail

URDF_RELATIVE = "kuka_iiwa/model.urdf"


def iiwa_urdf_path() -> pathlib.Path:
    """pybullet_data's iiwa 14 URDF, resolved at run time (never copied into the repo)."""
    import pybullet_data

    path = pathlib.Path(pybullet_data.getDataPath()) / URDF_RELATIVE
    if not path.is_file():
        raise FileNotFoundError(f"iiwa URDF not found at {path}")
    return path


def base_pose(arm: int) -> np.ndarray:
    """X_WB of arm LEFT (0) or RIGHT (1), a fresh copy."""
    if arm not in (LEFT, RIGHT):
        raise ValueError(f"arm must be LEFT (0) or RIGHT (1), got {arm!r}")
    return X_WB[arm].copy()
