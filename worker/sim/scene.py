"""The PyBullet world: table, shelf tower, box, two iiwa 14 arms with grippers.

One `Scene` owns one physics client (no global state; several scenes can live in a process).
Physics runs at 240 Hz with cone friction on, so the grasp holds by Coulomb friction only and a
relative-pose error between the grippers matters (docs/specs/scene.md). Arms are driven by joint
position control with torque limits; fingers by force-limited position control, coupled by a
gear constraint. The robot and the box are only placed at reset, never teleported later.
Layout numbers: worker.sim.layout.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
import pybullet as p
import pybullet_utils.bullet_client as bc

from worker.robot import model
from worker.robot.geometry import quat_xyzw_yaw
from worker.sim import gripper, layout

# iiwa 14 R820 max joint torques (N m), datasheet.
TAU_MAX = (320.0, 320.0, 176.0, 176.0, 110.0, 40.0, 40.0)
ARM_JOINTS = tuple(range(7))
FINGER_JOINTS = gripper.FINGER_LINKS
# A comfortable start: gripper down, above the table in front of each arm (found by IK once).
Q_HOME = (0.0, 0.35, 0.0, -1.7, 0.0, 1.09, 0.0)


@dataclass(frozen=True)
class SceneConfig:
    physics_hz: int = 240
    solver_iterations: int = 60
    position_gain: float = 0.3
    velocity_gain: float = 1.0
    gripper: gripper.GripperSpec = field(default_factory=gripper.GripperSpec)
    gui: bool = False
    visual: str = "primitive"  # arm visuals: "primitive" (fast TinyRenderer) or "mesh"


@dataclass(frozen=True)
class BoxPose2D:
    """A box start pose on the table: centre (x, y) and yaw theta in W."""

    x: float
    y: float
    theta: float

    @classmethod
    def from_pose7(cls, pose7: np.ndarray) -> BoxPose2D:
        """(x, y, yaw) of a 7-vector pose; the box is symmetric under a half turn, so the yaw
        is folded into (-pi/2, pi/2] (what the demonstrator plans with)."""
        theta = math.remainder(quat_xyzw_yaw(pose7[3:]), math.pi)
        return cls(float(pose7[0]), float(pose7[1]), theta)

    @property
    def xyth(self) -> tuple[float, float, float]:
        return self.x, self.y, self.theta


def _quat_yaw(theta: float) -> tuple[float, float, float, float]:
    return (0.0, 0.0, math.sin(theta / 2), math.cos(theta / 2))


class Scene:
    """Builds the world once; `reset` re-places box and arms without rebuilding."""

    def __init__(self, config: SceneConfig | None = None) -> None:
        self.config = config or SceneConfig()
        mode = p.GUI if self.config.gui else p.DIRECT
        self.client = bc.BulletClient(connection_mode=mode)
        self._urdf = str(
            gripper.arm_with_gripper_urdf(
                visual=self.config.visual, compliant_mount=self.config.gripper.compliant_mount
            )
        )
        self.build()

    def build(self) -> None:
        """(Re)create the world from scratch. Rebuilding is how episodes stay independent:
        restoreState() leaves solver warm-start state behind (measured: 1e-4 rad drift)."""
        c = self.client
        c.resetSimulation()
        c.setPhysicsEngineParameter(
            fixedTimeStep=1.0 / self.config.physics_hz,
            numSolverIterations=self.config.solver_iterations,
            enableConeFriction=1,
            deterministicOverlappingPairs=1,
        )
        c.setGravity(0, 0, -9.81)
        self.dt = 1.0 / self.config.physics_hz
        self.table = self._make_table()
        self.shelf = self._make_shelf()
        self.box = self._make_box()
        self.arms = tuple(
            self._load_arm(self._urdf, model.X_WB[a]) for a in (model.LEFT, model.RIGHT)
        )
        self._finger_target: list[float | None] = [None, None]
        self.sim_time = 0.0

    # -- construction -------------------------------------------------------------------------
    def _static_box(self, half: tuple, pos: tuple, rgba: tuple, friction: float) -> int:
        c = self.client
        col = c.createCollisionShape(p.GEOM_BOX, halfExtents=half)
        vis = c.createVisualShape(p.GEOM_BOX, halfExtents=half, rgbaColor=rgba)
        body = c.createMultiBody(0, col, vis, pos)
        c.changeDynamics(body, -1, lateralFriction=friction)
        return body

    def _make_table(self) -> int:
        sx, sy, sz = layout.TABLE_SIZE
        cx, cy = layout.TABLE_CENTRE_XY
        return self._static_box(
            (sx / 2, sy / 2, sz / 2),
            (cx, cy, -sz / 2),
            (0.55, 0.45, 0.35, 1),
            layout.TABLE_FRICTION,
        )

    def _make_shelf(self) -> int:
        """The tower as one static multibody (base = top board, links = other boards, posts)."""
        c = self.client
        bx, by, bt = layout.SHELF_BOARD
        tops = layout.SHELF_TOPS
        parts: list[tuple[tuple, tuple]] = []  # (half extents, centre)
        for top in tops:
            parts.append(((bx / 2, by / 2, bt / 2), (0.0, layout.SHELF_Y, top - bt / 2)))
        post_h = tops[-1]
        ps = layout.SHELF_POST
        y_post = layout.SHELF_Y - by / 2 - ps / 2
        for x in (-(bx / 2 - ps / 2), bx / 2 - ps / 2):
            parts.append(((ps / 2, ps / 2, post_h / 2), (x, y_post, post_h / 2)))
        rgba = (0.35, 0.5, 0.7, 1)
        cols = [c.createCollisionShape(p.GEOM_BOX, halfExtents=h) for h, _ in parts]
        viss = [c.createVisualShape(p.GEOM_BOX, halfExtents=h, rgbaColor=rgba) for h, _ in parts]
        base_pos = parts[0][1]
        n = len(parts) - 1
        body = c.createMultiBody(
            baseMass=0,
            baseCollisionShapeIndex=cols[0],
            baseVisualShapeIndex=viss[0],
            basePosition=base_pos,
            linkMasses=[0] * n,
            linkCollisionShapeIndices=cols[1:],
            linkVisualShapeIndices=viss[1:],
            linkPositions=[tuple(np.subtract(ctr, base_pos)) for _, ctr in parts[1:]],
            linkOrientations=[(0, 0, 0, 1)] * n,
            linkInertialFramePositions=[(0, 0, 0)] * n,
            linkInertialFrameOrientations=[(0, 0, 0, 1)] * n,
            linkParentIndices=[0] * n,
            linkJointTypes=[p.JOINT_FIXED] * n,
            linkJointAxis=[(0, 0, 1)] * n,
        )
        for link in range(-1, n):
            c.changeDynamics(body, link, lateralFriction=layout.SHELF_FRICTION)
        return body

    def _make_box(self) -> int:
        c = self.client
        half = tuple(s / 2 for s in layout.BOX_SIZE)
        col = c.createCollisionShape(p.GEOM_BOX, halfExtents=half)
        vis = c.createVisualShape(p.GEOM_BOX, halfExtents=half, rgbaColor=(0.85, 0.2, 0.15, 1))
        body = c.createMultiBody(layout.BOX_MASS, col, vis, (0, 0.6, layout.BOX_HALF_Z))
        c.changeDynamics(
            body, -1, lateralFriction=layout.BOX_FRICTION, rollingFriction=0.0,
            spinningFriction=0.0, restitution=0.0,
        )  # fmt: skip
        return body

    def _load_arm(self, urdf: str, X_WB: np.ndarray) -> int:
        c = self.client
        from worker.robot.geometry import matrix_to_quat_xyzw

        quat = tuple(matrix_to_quat_xyzw(X_WB[:3, :3]))
        arm = c.loadURDF(
            urdf, tuple(X_WB[:3, 3]), quat, useFixedBase=True,
            flags=p.URDF_USE_INERTIA_FROM_FILE,
        )  # fmt: skip
        spec = self.config.gripper
        for link in FINGER_JOINTS:
            c.changeDynamics(arm, link, lateralFriction=spec.pad_friction)
            if spec.pad_stiffness is not None:  # soft pads: penalty contact k, c
                c.changeDynamics(
                    arm, link, contactStiffness=spec.pad_stiffness, contactDamping=spec.pad_damping
                )
        if spec.compliant_mount:  # free the slide; `step` applies its spring-damper
            c.setJointMotorControl2(arm, gripper.PALM_LINK, p.VELOCITY_CONTROL, force=0.0)
        # Gear: finger_b follows finger_a (both joint values are the opening per side).
        gear = c.createConstraint(
            arm, FINGER_JOINTS[0], arm, FINGER_JOINTS[1], p.JOINT_GEAR, (0, 1, 0), (0, 0, 0),
            (0, 0, 0),
        )  # fmt: skip
        c.changeConstraint(gear, gearRatio=-1, maxForce=200, erp=0.2)
        return arm

    # -- reset / control ----------------------------------------------------------------------
    def reset(self, box: BoxPose2D, q14: np.ndarray | None = None, grip_open: bool = True) -> None:
        """Place box and arms (the only place where states are written directly)."""
        c = self.client
        q14 = np.asarray(Q_HOME * 2 if q14 is None else q14, dtype=float)
        c.resetBasePositionAndOrientation(
            self.box, (box.x, box.y, layout.BOX_HALF_Z), _quat_yaw(box.theta)
        )
        c.resetBaseVelocity(self.box, (0, 0, 0), (0, 0, 0))
        d0 = gripper.FINGER_TRAVEL if grip_open else 0.0
        for a, arm in enumerate(self.arms):
            for j in ARM_JOINTS:
                c.resetJointState(arm, j, q14[7 * a + j], 0.0)
            for j in FINGER_JOINTS:
                c.resetJointState(arm, j, d0, 0.0)
            if self.config.gripper.compliant_mount:
                c.resetJointState(arm, gripper.PALM_LINK, 0.0, 0.0)
        self._finger_target = [None, None]
        self.set_targets(q14, np.zeros(2) if grip_open else np.ones(2))
        self.sim_time = 0.0

    def set_targets(self, q14: np.ndarray, grip: np.ndarray) -> None:
        """Joint position targets (14,) and gripper commands (2,) in [0, 1] (0 open, 1 closed)."""
        c = self.client
        cfg = self.config
        spec = cfg.gripper
        for a, arm in enumerate(self.arms):
            c.setJointMotorControlArray(
                arm, ARM_JOINTS, p.POSITION_CONTROL,
                targetPositions=[float(v) for v in q14[7 * a : 7 * a + 7]],
                forces=TAU_MAX, positionGains=[cfg.position_gain] * 7,
                velocityGains=[cfg.velocity_gain] * 7,
            )  # fmt: skip
            d = gripper.FINGER_TRAVEL * (1.0 - float(np.clip(grip[a], 0.0, 1.0)))
            if d == self._finger_target[a]:
                continue  # unchanged: skip two motor calls per arm and physics step
            self._finger_target[a] = d
            for j in FINGER_JOINTS:
                c.setJointMotorControl2(
                    arm, j, p.POSITION_CONTROL, targetPosition=d, force=spec.finger_force,
                    maxVelocity=spec.finger_velocity, positionGain=0.05, velocityGain=1.0,
                )  # fmt: skip

    def step(self) -> None:
        spec = self.config.gripper
        if spec.mount_stiffness is not None:
            self._mount_spring(spec.mount_stiffness, spec.mount_damping)
        self.client.stepSimulation()
        self.sim_time += self.dt

    def _mount_spring(self, k: float, damping: float) -> None:
        """Explicit spring-damper on each palm slide: f = -k x - c v (stable for k / m_palm
        well below (2 / dt)^2, i.e. k << 2e5 N/m at 240 Hz)."""
        c = self.client
        for arm in self.arms:
            x, v = c.getJointState(arm, gripper.PALM_LINK)[:2]
            c.setJointMotorControl2(
                arm, gripper.PALM_LINK, p.TORQUE_CONTROL, force=-k * x - damping * v
            )

    def mount_deflection(self) -> np.ndarray:
        """(2,) palm slide of each arm along G x (m; zeros with a rigid mount)."""
        if not self.config.gripper.compliant_mount:
            return np.zeros(2)
        c = self.client
        return np.asarray([c.getJointState(arm, gripper.PALM_LINK)[0] for arm in self.arms])

    # -- measurements -------------------------------------------------------------------------
    def joints(self) -> np.ndarray:
        """Measured arm joint angles (14,)."""
        c = self.client
        out = [s[0] for arm in self.arms for s in c.getJointStates(arm, ARM_JOINTS)]
        return np.asarray(out)

    def finger_openings(self) -> np.ndarray:
        """(2, 2) finger joint values per arm (m from the centre plane)."""
        c = self.client
        return np.asarray(
            [[s[0] for s in c.getJointStates(arm, FINGER_JOINTS)] for arm in self.arms]
        )

    def box_pose(self) -> np.ndarray:
        """Box pose (7,): x y z qx qy qz qw in W (the box's COM is its centre)."""
        pos, quat = self.client.getBasePositionAndOrientation(self.box)
        return np.asarray((*pos, *quat))

    def finger_box_contacts(self) -> np.ndarray:
        """(2, 2) bool: does finger (a, b) of arm (left, right) touch the box."""
        c = self.client
        out = np.zeros((2, 2), dtype=bool)
        for a, arm in enumerate(self.arms):
            for k, link in enumerate(FINGER_JOINTS):
                out[a, k] = bool(c.getContactPoints(arm, self.box, link, -1))
        return out

    def finger_box_forces(self) -> np.ndarray:
        """(2, 2) summed normal force (N) of each finger on the box."""
        c = self.client
        out = np.zeros((2, 2))
        for a, arm in enumerate(self.arms):
            for k, link in enumerate(FINGER_JOINTS):
                out[a, k] = sum(cp[9] for cp in c.getContactPoints(arm, self.box, link, -1))
        return out

    def tool_poses_measured(self) -> tuple[np.ndarray, np.ndarray]:
        """X_WG of both tool frames from the simulated link_7 state (~1e-8 accurate)."""
        c = self.client
        out = []
        for arm in self.arms:
            s = c.getLinkState(arm, 6, computeForwardKinematics=True)
            X = np.eye(4)
            X[:3, :3] = np.asarray(c.getMatrixFromQuaternion(s[5])).reshape(3, 3)
            X[:3, 3] = s[4]
            out.append(X @ model.X_7G)
        return out[0], out[1]

    def arm_shelf_distance(self, max_distance: float = 0.05) -> float:
        """Closest distance between any arm/gripper link and the shelf (<= max_distance)."""
        c = self.client
        d = max_distance
        for arm in self.arms:
            for cp in c.getClosestPoints(arm, self.shelf, max_distance):
                d = min(d, cp[8])
        return d

    def close(self) -> None:
        self.client.disconnect()

    def box_on_target_board(self) -> bool:
        """Does the box touch the target board (a link of the shelf multibody)?"""
        link = layout.TARGET_SHELF - 1  # the lowest board is the shelf's base (-1)
        return bool(self.client.getContactPoints(self.box, self.shelf, -1, link))
