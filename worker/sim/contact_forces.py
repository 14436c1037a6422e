"""Contact forces the grippers exert on the box, from PyBullet's contact points.

PyBullet reports each contact between body A (here an arm with its gripper) and body B (the
box) with the normal `contactNormalOnB` (on B, pointing toward A), the normal force and two
lateral friction forces along `lateralFrictionDir1/2`, all from the last `stepSimulation`.
The force the contact applies to B is  -f_n n + f_1 d_1 + f_2 d_2  at `positionOnB`: the
friction directions are reported with the opposite sense to the normal (checked by
tests/evaluation/test_internal_force.py: a box hanging still in both grippers is pushed up by its
weight). Every link of an arm counts (fingers, palm, a stray forearm), so the wrench is
everything that arm does to the box.

Read-only queries: sampling them never changes the simulation. The decomposition into a
carrying and an internal part is worker/evaluation/internal_force.py
(docs/specs/internal_force.md).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from worker.sim.gripper import FINGER_LINKS
from worker.sim.scene import Scene


@dataclass(frozen=True)
class GripperBoxContact:
    """What each arm (left, right) does to the box after the last physics step.

    wrench (2, 6): [f (3) N, tau (3) N m] in W, torque about the box centre (its COM);
    pad_normal (2, 2): summed normal force of finger (-y, +y) on the box (the grip squeeze);
    centroid (2, 3): mean contact point on the box in W (zeros without contact);
    n_points (2,): contact points per arm; p_WO (3,): the box centre; env_contact: the box
    also touches the table or the shelf (then the grippers do not carry it alone).
    """

    wrench: np.ndarray
    pad_normal: np.ndarray
    centroid: np.ndarray
    n_points: np.ndarray
    p_WO: np.ndarray
    env_contact: bool


def gripper_box_contact(scene: Scene) -> GripperBoxContact:
    """The two arms' contact wrenches on the box, now (float arithmetic: runs every step)."""
    c = scene.client
    ox, oy, oz = c.getBasePositionAndOrientation(scene.box)[0]
    wrench = np.zeros((2, 6))
    pad = np.zeros((2, 2))
    centroid = np.zeros((2, 3))
    n_points = np.zeros(2, dtype=np.int64)
    for a, arm in enumerate(scene.arms):
        fx = fy = fz = tx = ty = tz = cx = cy = cz = 0.0
        pts = c.getContactPoints(arm, scene.box)
        for cp in pts:
            (nx, ny, nz), fn = cp[7], cp[9]
            f1, (ax, ay, az), f2, (bx, by, bz) = cp[10], cp[11], cp[12], cp[13]
            gx = f1 * ax + f2 * bx - fn * nx
            gy = f1 * ay + f2 * by - fn * ny
            gz = f1 * az + f2 * bz - fn * nz
            px, py, pz = cp[6]
            rx, ry, rz = px - ox, py - oy, pz - oz
            fx, fy, fz = fx + gx, fy + gy, fz + gz
            tx, ty, tz = tx + ry * gz - rz * gy, ty + rz * gx - rx * gz, tz + rx * gy - ry * gx
            cx, cy, cz = cx + px, cy + py, cz + pz
            if cp[3] in FINGER_LINKS:
                pad[a, FINGER_LINKS.index(cp[3])] += fn
        wrench[a] = (fx, fy, fz, tx, ty, tz)
        n_points[a] = len(pts)
        if pts:
            centroid[a] = (cx / len(pts), cy / len(pts), cz / len(pts))
    env = bool(
        c.getContactPoints(scene.box, scene.table) or c.getContactPoints(scene.box, scene.shelf)
    )
    return GripperBoxContact(wrench, pad, centroid, n_points, np.array((ox, oy, oz)), env)
