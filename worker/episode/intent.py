"""Operator intent: what a source asks of the robot for one tick.

Two kinds of intent reach the commander:
- `Intent` (Cartesian, the teleop interface): a target X_WG and an elbow angle psi per arm,
  grippers, the transform-lock flag and its control arm. The scripted demonstrator's streams,
  the live browser teleop and (next) a hardware teleop device speak this.
- `JointIntent`: a joint command (14,) plus grippers, passed through without IK. Replayed or
  perturbed command streams and policies speak this.

A target may be a (4, 4) matrix (planned streams) or a 12-tuple (`worker.robot.fastse3`, the
live references); the commander keeps each in its own arithmetic, so a target is never
re-rounded through the other form.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from control.vocab import LEFT
from worker.robot.fastse3 import T12

Target = np.ndarray | T12  # X_WG of one arm: (4, 4) matrix or fastse3 12-tuple


@dataclass(frozen=True)
class Intent:
    """One teleop tick. t: the tick's end on the source's clock (None: the recorder stamps it
    on the ideal teleop grid); phase: a label for failure accounting."""

    X_WG: np.ndarray | tuple[T12, T12]  # (2, 4, 4), or two 12-tuples
    psi: Sequence[float]  # (2,) rad
    grip: Sequence[float]  # (2,) 0 open .. 1 closed
    lock: bool = False
    control_arm: int = LEFT
    phase: str = "teleop"
    t: float | None = None


@dataclass(frozen=True)
class JointIntent:
    """A joint command for one tick: q (14,) absolute joint targets (rad), grip (2,)."""

    q: np.ndarray
    grip: Sequence[float]
    phase: str = "joint"
    t: float | None = None


AnyIntent = Intent | JointIntent
