"""Joint-space moves of the arms between episodes (to a trial's start pose), through the episode
loop like any other command stream, so the connector's step and jump limits apply as usual."""

from __future__ import annotations

import math

import numpy as np

from worker.episode.commander import Commander
from worker.episode.loop import EpisodeLoop
from worker.episode.robot import Robot
from worker.episode.sources import JointCommandSource


def move_to(robot: Robot, q14: np.ndarray, seconds: float = 2.0, hz: float = 10.0) -> None:
    """A cosine ramp from the command in force to `q14` in `seconds`, knots at `hz`, the
    grippers kept; long enough that each knot stays well inside `max_target_jump`."""
    q0, grip = robot.command[:14], robot.command[14:]
    n = max(1, round(seconds * hz))
    s = 0.5 - 0.5 * np.cos(math.pi * np.arange(1, n + 1) / n)
    rows = q0 + (np.asarray(q14, dtype=float) - q0) * s[:, None]
    loop = EpisodeLoop(robot, Commander(robot.command, 1.0 / hz), 1.0 / hz)
    loop.run(JointCommandSource(rows, np.tile(grip, (n, 1))))
