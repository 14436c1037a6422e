"""Waypoint plans of the scripted expert: push strokes and the pick-and-place (teleop streams).

All poses are top-down tool targets (worker.demos.stream.top_down). Grasp: left gripper at the
box's -x end with G x along the box axis (toward the centre), right gripper at the +x end with
G x pointing back; grasp centres `GRASP_INSET` in from the ends, `GRASP_HEIGHT` above the
bottom. Timing and waypoints are drawn from `PlanConfig` ranges so demos are diverse but smooth.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from worker.demos.stream import StreamBuilder, top_down
from worker.episode.stream import TeleopStream
from worker.robot import model
from worker.robot.geometry import inverse
from worker.robot.ik import SewIK
from worker.robot.kinematics import fk_chain
from worker.sim import layout

HALF_SPAN = layout.BOX_SIZE[0] / 2 - layout.GRASP_INSET  # box centre to each grasp centre
PUSH_Z = 0.06  # tool height while pushing: finger tips 0.02 m above the table


@dataclass(frozen=True)
class PlanConfig:
    teleop_hz: float = 100.0
    psi_pick: tuple[float, float] = (0.5, math.pi - 0.5)  # elbows up and outward
    psi_shelf: tuple[float, float] = (0.65, math.pi - 0.65)
    psi_jitter: float = 0.08
    time_scale: tuple[float, float] = (0.9, 1.2)
    pregrasp_height: tuple[float, float] = (0.08, 0.12)
    lift_height: tuple[float, float] = (0.10, 0.14)
    carry_clearance: tuple[float, float] = (0.045, 0.055)  # box bottom above the target board
    front_y: tuple[float, float] = (0.52, 0.56)  # box centre before sliding in
    press: float = 0.01  # lower this far below resting height so the box sits on the board
    retreat_up: tuple[float, float] = (0.10, 0.14)
    push_speed: float = 0.06  # m/s along the push
    x_threshold: float = 0.15  # push to re-centre beyond this |x|
    theta_threshold: float = 0.33  # push to rotate beyond this |theta|
    drift_theta: float = 0.12  # before a recentre push, straighten boxes rotated beyond this
    rotate_gain: float = 0.35  # push distance per radian of rotation wanted (m/rad)
    rotate_toward_robots_y: float = 0.63  # rotate by pushing toward the robots beyond this y
    lift_min_y: float = 0.58  # the box moves at least this far out while lifting (shelf)


def grasp_points(x: float, y: float, theta: float, z_bottom: float = 0.0) -> np.ndarray:
    """(2, 3) grasp centres (left, right) of a box at (x, y, theta) with bottom at z_bottom."""
    u = np.array([math.cos(theta), math.sin(theta), 0.0])
    o = np.array([x, y, z_bottom + layout.GRASP_HEIGHT])
    return np.stack([o - HALF_SPAN * u, o + HALF_SPAN * u])


def grasp_yaws(theta: float) -> np.ndarray:
    return np.array([theta, theta + math.pi])


def _u(rng: np.random.Generator, r: tuple[float, float]) -> float:
    return float(rng.uniform(*r))


def plan_pick_place(
    b: StreamBuilder,
    box: tuple[float, float, float],
    rng: np.random.Generator,
    cfg: PlanConfig,
    offset: tuple[float, float] = (0.0, 0.0),
    clear_tower: bool = True,
) -> TeleopStream:
    """Approach, grasp, lock, lift, carry, slide in, place, release, unlock, retreat.

    clear_tower: choose each arm's pick psi to keep the arm off the shelf tower (clear_psi);
    False keeps the configured psi_pick (plus jitter).

    offset (stretch m, yaw rad): experiment knob. Once the box is lifted, the lock is released,
    the right gripper moves `stretch` outward along the box axis and turns `yaw` about its
    approach axis in 0.5 s, and the lock re-engages on that pose: the carry then holds a
    relative pose off the grasp by that much (the violation the study's lock prevents).
    (0, 0) for normal demos.
    """
    x, y, th = box
    ts = _u(rng, cfg.time_scale)
    jit = lambda: rng.uniform(-cfg.psi_jitter, cfg.psi_jitter, 2)  # noqa: E731
    psi_pick = np.asarray(cfg.psi_pick) + jit()
    psi_shelf = np.asarray(cfg.psi_shelf) + jit()
    # Grasp yaw: the box is symmetric, pick the representative nearest to zero.
    g = grasp_points(x, y, th)
    yaw = grasp_yaws(th)
    pre = g + [0.0, 0.0, _u(rng, cfg.pregrasp_height)]
    ik = SewIK()
    for a in (0, 1) if clear_tower else ():  # raise/turn the elbow to clear the tower
        poses = [top_down(pre[a], yaw[a]), top_down(g[a], yaw[a])]
        cands = psi_pick[a] + np.linspace(-0.5, 0.5, 11) * (1 if a == 0 else -1)
        psi_pick[a] = clear_psi(a, poses, cands, ik)
    b.move(pre, yaw, 1.9 * ts, "approach", psi1=psi_pick, grip1=np.zeros(2))
    b.move(g, yaw, 1.0 * ts, "descend")
    b.hold(0.6 * ts, "close", grip1=np.ones(2))
    b.hold(0.3, "settle")
    control = int(rng.integers(2))
    b.set_lock(True, control)
    z_grasp = g[0, 2]
    lift = np.array([x, max(y, cfg.lift_min_y), z_grasp + _u(rng, cfg.lift_height)])
    b.move_rigid(lift, th, 1.1 * ts, "lift")
    if offset != (0.0, 0.0):
        # Mid-air: unlock, move the right gripper off the grasp, re-lock on the new pose.
        b.set_lock(False)
        p = b.p.copy()
        yaw_off = b.yaw.copy()
        p[1] += offset[0] * np.array([math.cos(th), math.sin(th), 0.0])
        yaw_off[1] += offset[1]
        b.move(p, yaw_off, 0.5, "offset")
        b.set_lock(True, control)
    z_carry = layout.target_top() + _u(rng, cfg.carry_clearance) + layout.GRASP_HEIGHT
    front = np.array([0.0, _u(rng, cfg.front_y), z_carry])
    b.move_rigid(front, 0.0, 2.0 * ts, "carry", psi1=psi_shelf)
    inside = np.array([0.0, layout.SHELF_Y + rng.uniform(-0.005, 0.005), z_carry])
    b.move_rigid(inside, 0.0, 1.4 * ts, "insert")
    rest = inside.copy()
    rest[2] = layout.target_top() + layout.GRASP_HEIGHT - cfg.press
    b.move_rigid(rest, 0.0, 0.8 * ts, "lower")
    b.hold(0.6 * ts, "release", grip1=np.zeros(2))
    b.set_lock(False)
    up = b.p + [0.0, 0.0, _u(rng, cfg.retreat_up)]
    b.move(up, b.yaw, 0.9 * ts, "retreat_up")
    back = up + [0.0, _u(rng, (0.12, 0.18)), 0.0]
    b.move(back, b.yaw, 1.0 * ts, "retreat")
    b.hold(0.3, "done")
    return b.build()


@dataclass(frozen=True)
class PushStroke:
    """One push with one gripper: contact point c (3,), unit direction d (3,), distance (m)."""

    arm: int
    contact: np.ndarray
    direction: np.ndarray
    distance: float
    yaw: float
    kind: str


def needs_push(box: tuple[float, float, float], cfg: PlanConfig) -> bool:
    x, y, th = box
    return abs(x) > cfg.x_threshold or abs(th) > cfg.theta_threshold


def next_strokes(
    box: tuple[float, float, float], rng: np.random.Generator, cfg: PlanConfig
) -> list[PushStroke]:
    """Candidate strokes a teleoperator would make next, preferred first: fix the rotation
    first (either end can be pushed sideways), then re-centre along the box axis."""
    x, y, th = box
    u = np.array([math.cos(th), math.sin(th), 0.0])
    n = np.array([-math.sin(th), math.cos(th), 0.0])
    hw = layout.BOX_SIZE[1] / 2
    # A recentre push slides the box along its axis, which also moves it in y by x tan(theta)
    # (toward the shelf or out of reach): straighten it first.
    drift = abs(x) > cfg.x_threshold and abs(th) > cfg.drift_theta
    if abs(th) > cfg.theta_threshold or drift:
        # Turning toward zero: push the +s end along -n or the -s end along +n (s: the end
        # that sits further +y). Push toward the robots only when the box is far.
        s = 1.0 if th > 0 else -1.0
        target = rng.uniform(0.0, 0.06 if drift else 0.1) * math.copysign(1.0, th)
        dist = (abs(th) - abs(target)) * cfg.rotate_gain
        out = []
        for end, side in ((s, 1.0), (-s, -1.0)):
            c = np.array([x, y, PUSH_Z]) + end * (HALF_SPAN - 0.01) * u + side * (hw + 0.016) * n
            arm = 1 if end * u[0] > 0 else 0
            yaw = th if arm == 0 else th + math.pi
            out.append(PushStroke(arm, c, -side * n, float(dist), float(yaw), "rotate"))
        # rotation pushes also translate the box ~cm along the push: keep it in the pick area
        return out if y > cfg.rotate_toward_robots_y else out[::-1]
    if abs(x) > cfg.x_threshold:
        sx = 1.0 if x > 0 else -1.0  # push the outer end toward the centre
        e = sx * u  # outward along the box axis (cos theta > 0 for |theta| < pi/2)
        c = np.array([x, y, PUSH_Z]) + (layout.BOX_SIZE[0] / 2 + 0.011) * e
        goal = rng.uniform(0.0, 0.05)
        dist = (abs(x) - goal) / max(abs(e[0]), 0.5)
        arm = 1 if sx > 0 else 0
        yaw = th if arm == 0 else th + math.pi
        return [PushStroke(arm, c, -e, float(dist), float(yaw), "recentre")]
    return []


def _tower_distance(p_W: np.ndarray) -> np.ndarray:
    """Distance (m) of points (N, 3) from the shelf tower's bounding box."""
    bx, by, _ = layout.SHELF_BOARD
    lo = np.array([-bx / 2, layout.SHELF_Y - by / 2 - layout.SHELF_POST, 0.0])
    hi = np.array([bx / 2, layout.SHELF_Y + by / 2, layout.SHELF_TOPS[-1]])
    d = np.maximum(np.maximum(lo - p_W, p_W - hi), 0.0)
    return np.linalg.norm(d, axis=1)


def arm_clearance(arm: int, q7: np.ndarray) -> float:
    """Clearance (m) of the upper arm and forearm axes from the shelf tower, less ~link radius."""
    f = fk_chain(q7)
    X_WB = model.X_WB[arm]
    S = np.array([0.0, 0.0, model.D_BS])
    E, Wc = np.array(f[12:15]), np.array(f[15:18])
    s = np.linspace(0.0, 1.0, 9)[:, None]
    pts_B = np.vstack([S + s * (E - S), E + s * (Wc - E)])
    pts_W = pts_B @ X_WB[:3, :3].T + X_WB[:3, 3]
    return float(_tower_distance(pts_W).min()) - 0.07


def clear_psi(arm: int, poses: list[np.ndarray], psis: np.ndarray, ik: SewIK) -> float:
    """The elbow angle (from `psis`) that keeps the arm furthest from the shelf tower over
    `poses` (X_WG), among solutions with >= 0.15 rad joint margin: the teleoperator's elbow
    slider. Falls back to the first candidate."""
    best, best_psi = -np.inf, float(psis[0])
    for ps in psis:
        worst = np.inf
        for X in poses:
            sol = ik.ik_all(inverse(model.X_WB[arm]) @ X, float(ps))
            if not sol.ok or not sol.feasible.any():
                worst = -np.inf
                break
            Q = sol.Q[sol.feasible]
            m = np.minimum(Q - model.Q_LO, model.Q_HI - Q).min(axis=1)
            q = Q[int(np.argmax(m))]
            worst = min(worst, arm_clearance(arm, q) if m.max() >= 0.15 else -np.inf)
        if worst > best:
            best, best_psi = worst, float(ps)
    return best_psi


def joint_margin(arm: int, X_WG: np.ndarray, psi: float, ik: SewIK) -> float:
    """Smallest distance (rad) to a joint limit over the feasible IK branches; -1 if none."""
    sol = ik.ik_all(inverse(model.X_WB[arm]) @ X_WG, psi)
    if not sol.ok or not sol.feasible.any():
        return -1.0
    Q = sol.Q[sol.feasible]
    m = np.minimum(Q - model.Q_LO, model.Q_HI - Q).min(axis=1)
    return float(m.max())


def comfortable_pose(
    arm: int, points: list[np.ndarray], yaws: tuple[float, ...], psis: np.ndarray, ik: SewIK
) -> tuple[float, float]:
    """(yaw, psi) whose worst joint margin over `points` is largest: how a teleoperator
    picks a wrist orientation and elbow angle that keep the arm away from its limits."""
    best = (-2.0, yaws[0], float(psis[0]))
    for yaw in yaws:
        for ps in psis:
            m = min(joint_margin(arm, top_down(p, yaw), float(ps), ik) for p in points)
            if m > best[0]:
                best = (m, yaw, float(ps))
    return best[1], best[2]


def plan_stroke(
    b: StreamBuilder, stroke: PushStroke, rng: np.random.Generator, cfg: PlanConfig
) -> TeleopStream:
    """Closed fingers beside the face, slide along the direction, back off, lift."""
    ts = _u(rng, cfg.time_scale)
    a = stroke.arm
    p = b.p.copy()
    yaw = b.yaw.copy()
    start = stroke.contact - 0.04 * stroke.direction
    end = start + (stroke.distance + 0.04) * stroke.direction
    above = start + [0.0, 0.0, 0.14]
    psi = b.psi.copy()
    base = cfg.psi_pick[a]
    yaw_a, psi[a] = comfortable_pose(
        a, [above, start, end], (stroke.yaw, stroke.yaw + math.pi),
        base + np.linspace(-0.6, 0.6, 7), SewIK(),
    )  # fmt: skip
    p[a], yaw[a] = above, yaw_a
    b.move(p, yaw, 1.6 * ts, f"push_{stroke.kind}_approach", psi1=psi, grip1=np.ones(2))
    p[a] = start
    b.move(p, yaw, 0.8 * ts, f"push_{stroke.kind}_descend")
    travel = stroke.distance + 0.04
    p[a] = start + travel * stroke.direction
    b.move(p, yaw, max(0.6, travel / cfg.push_speed), f"push_{stroke.kind}")
    p[a] = p[a] - 0.02 * stroke.direction
    b.move(p, yaw, 0.4, f"push_{stroke.kind}_backoff")
    p[a] = p[a] + [0.0, 0.0, 0.14]
    b.move(p, yaw, 0.7 * ts, f"push_{stroke.kind}_lift", grip1=np.zeros(2))
    return b.build()
