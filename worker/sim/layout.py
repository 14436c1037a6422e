"""The task layout in the task frame W, in one place (metres, radians, kg).

Task frame W: origin midway between the two arm bases at table height, +x to the right arm,
+y toward the table, +z up. Arm bases at (-0.25, 0, 0) and (+0.25, 0, 0), yaw +90 deg
(worker.robot.model). The table top is the plane z = 0.

Box: 0.40 (x) x 0.08 (y) x 0.08 (z), 2.0 kg, friction 0.6. Its frame O is the box centre;
theta is its yaw. Graspable only with one gripper at each end (the gripper opens to 0.11 m,
the box is 0.40 long): grasp centres G sit 0.025 m in from each end and 0.05 m above the
box bottom, fingers closing across the box's 0.08 m width.

Box start poses use the study's ranges at zero depth offset (the study's y is our y):
train x~U[-0.2,0.2), y~U[0.55,0.65), theta~U[-pi/8,pi/8); eval x~U[-0.1,0.1),
y~U[0.575,0.625), theta~U[-pi/16,pi/16). Box bottom on the table (z_O = 0.04).

Shelf: no shelf behind the pick area is reachable (shoulder-to-wrist past the 0.82 m limit), so
the shelf unit is a narrow tower between the arms and the pick area, centred at
(0, SHELF_Y). Its boards are only 0.16 m wide (x) and 0.10 m deep (y): the 0.40 m box rests on
the target board with its ends overhanging, so both grippers stay outside the tower's
footprint while the box slides in under the top board. Board tops at 0.24, 0.45 (target,
second-highest) and 0.66 m; two back posts on the robot side. Nothing of the tower is lower
than 0.22 m, so grippers can grasp a box that lies close in front of it. The arms reach the
target with ~20 deg joint margin (box centre on the target at (0, 0.36, 0.49)). Because the
tower stands between the arms and the pick area, an arm reaching for a box far off-centre would
sweep through it: the demonstrator re-centres such boxes by pushing first (as the study's
teleoperator did) and picks each arm's elbow angle psi to clear the tower.
"""

from __future__ import annotations

import math

BOX_SIZE = (0.40, 0.08, 0.08)
BOX_MASS = 2.0
BOX_FRICTION = 0.6
GRASP_INSET = 0.025  # grasp centre from each box end, along the box x
GRASP_HEIGHT = 0.05  # grasp centre above the box bottom
BOX_HALF_Z = BOX_SIZE[2] / 2

TABLE_SIZE = (1.4, 1.3, 0.05)  # x, y, thickness; top at z = 0
TABLE_CENTRE_XY = (0.0, 0.35)
TABLE_FRICTION = 0.5  # box-table: 0.5 x 0.6 = 0.3

SHELF_Y = 0.36  # tower centre depth
SHELF_BOARD = (0.16, 0.10, 0.02)  # x, y, thickness
SHELF_TOPS = (0.24, 0.45, 0.66)  # board top heights, low to high
TARGET_SHELF = 1  # index into SHELF_TOPS: the second-highest
SHELF_POST = 0.02  # square back posts
SHELF_FRICTION = 0.8

TRAIN_RANGE = {"x": (-0.2, 0.2), "y": (0.55, 0.65), "theta": (-math.pi / 8, math.pi / 8)}
EVAL_RANGE = {"x": (-0.1, 0.1), "y": (0.575, 0.625), "theta": (-math.pi / 16, math.pi / 16)}
DISTRIBUTIONS = {"train": TRAIN_RANGE, "eval": EVAL_RANGE}


def target_top() -> float:
    """Height of the target board's top surface."""
    return SHELF_TOPS[TARGET_SHELF]


def box_on_target_xyz() -> tuple[float, float, float]:
    """Box centre when it rests on the target shelf, centred in the tower."""
    return (0.0, SHELF_Y, target_top() + BOX_HALF_Z)
