"""The project's vocabulary, defined once: outcome labels, observation and action keys, camera
names, job states. Everything else (ORM, API schemas, the sim, the policy, the pages) imports
these names instead of spelling the strings."""

from __future__ import annotations

import enum
from typing import Literal

# -- outcomes (docs/specs/scene.md, the study's four classes) -----------------------------------


class Outcome(enum.IntEnum):
    """I full success, II single-gripper success, III box drop, IV full failure."""

    FULL_SUCCESS = 1
    SINGLE_GRIPPER = 2
    BOX_DROP = 3
    FULL_FAILURE = 4

    @property
    def roman(self) -> str:
        return OUTCOMES[self.value - 1]

    @property
    def success(self) -> bool:
        """Binary success: the box ended on the shelf (I or II)."""
        return self in (Outcome.FULL_SUCCESS, Outcome.SINGLE_GRIPPER)

    @classmethod
    def from_roman(cls, label: str) -> Outcome:
        return cls(OUTCOMES.index(label) + 1)


OUTCOMES: tuple[str, ...] = ("I", "II", "III", "IV")
OutcomeLabel = Literal["I", "II", "III", "IV"]
SUCCESS_OUTCOMES: tuple[str, ...] = ("I", "II")
CONSTRAINED_OUTCOMES: tuple[str, ...] = ("I", "II", "III")  # IV never lifts the box
OUTCOME_NAMES: dict[str, str] = {
    "I": "full success",
    "II": "single-gripper success",
    "III": "box drop",
    "IV": "full failure",
}

# -- observation / action keys ----------------------------------------------------------------

OBS_JOINTS = "joints"  # (14,) measured joint angles, rad
OBS_PREV_GRIP = "prev_grip"  # (2,) gripper command in force, [0, 1]
OBS_BOX_POSE = "box_pose"  # (7,) x y z qx qy qz qw, state mode only
ACTIONS = "actions"  # (16,) q_left(7) q_right(7) grip_left grip_right
TELEOP_PREFIX = "teleop_"  # policy-rate copies of the operator's intent (teleop_lock, ...)
TELEOP_LOCK = "teleop_lock"

# -- constraint errors (analysis keys: position and orientation of X_LR) -----------------------

ERROR_KEYS: tuple[str, ...] = ("pos_err", "rot_err")

# -- cameras ----------------------------------------------------------------------------------

SCENE_CAMERAS: tuple[str, ...] = ("cam_front", "cam_side")
WRIST_CAMERAS: tuple[str, ...] = ("cam_wrist_left", "cam_wrist_right")
CAMERA_NAMES: tuple[str, ...] = SCENE_CAMERAS + WRIST_CAMERAS

# -- arms -------------------------------------------------------------------------------------

LEFT, RIGHT = 0, 1
ARM_NAMES: tuple[str, str] = ("left", "right")
