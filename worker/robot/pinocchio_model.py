"""pinocchio model of both arms in one 14-joint tree: FK, frame Jacobians, kinematic Hessians.

The model is built at run time from pybullet_data's URDF: the arm's links and joints are copied
twice with `left_` / `right_` name prefixes under a common `world` link, mounted at
model.X_WL0 / X_WR0, with a frame `left_G` / `right_G` at each grasp centre. By default the
URDF's 11-digit pi constants are patched to full precision so pinocchio agrees with the analytic
FK to ~1e-15 (unpatched: ~1e-11, docs/specs/sew_ik.md §2.1).
"""

from __future__ import annotations

import math
import xml.etree.ElementTree as ET

import numpy as np
import pinocchio as pin

from worker.robot import model
from worker.robot.geometry import as_vector, inverse

_REF = {
    "WORLD": pin.ReferenceFrame.WORLD,
    "LOCAL": pin.ReferenceFrame.LOCAL,
    "LOCAL_WORLD_ALIGNED": pin.ReferenceFrame.LOCAL_WORLD_ALIGNED,
}


def _rpy_of(R: np.ndarray) -> tuple[float, float, float]:
    return tuple(float(a) for a in pin.rpy.matrixToRpy(R))  # type: ignore[return-value]


def bimanual_urdf(exact_pi: bool = True) -> str:
    """URDF text of the two-arm tree (names prefixed, bases fixed to `world`)."""
    text = model.iiwa_urdf_path().read_text()
    if exact_pi:
        text = text.replace("1.57079632679", repr(math.pi / 2)).replace(
            "3.14159265359", repr(math.pi)
        )
    arm = ET.fromstring(text)
    robot = ET.Element("robot", name="bimanual_iiwa14")
    ET.SubElement(robot, "link", name="world")
    for prefix, X_WB in (("left_", model.X_WL0), ("right_", model.X_WR0)):
        for el in arm:
            if el.tag not in ("link", "joint"):
                continue
            el2 = ET.fromstring(ET.tostring(el))
            el2.set("name", prefix + el2.get("name", ""))
            for child in el2:
                if child.tag in ("parent", "child"):
                    child.set("link", prefix + child.get("link", ""))
            for vis in list(el2):  # drop meshes: kinematics only
                if vis.tag in ("visual", "collision"):
                    el2.remove(vis)
            robot.append(el2)
        j = ET.SubElement(robot, "joint", name=prefix + "mount", type="fixed")
        ET.SubElement(j, "parent", link="world")
        ET.SubElement(j, "child", link=prefix + "lbr_iiwa_link_0")
        xyz = " ".join(repr(float(v)) for v in X_WB[:3, 3])
        rpy = " ".join(repr(v) for v in _rpy_of(X_WB[:3, :3]))
        ET.SubElement(j, "origin", xyz=xyz, rpy=rpy)
    return ET.tostring(robot, encoding="unicode")


class BimanualPinocchio:
    """Both arms as one pinocchio model; q is the 14-vector [q_left(7), q_right(7)].

    Not thread-safe: one `pin.Data` per instance (create one per thread).
    """

    def __init__(self, exact_pi: bool = True) -> None:
        self.model = pin.buildModelFromXML(bimanual_urdf(exact_pi))
        if self.model.nq != 14:
            raise RuntimeError(f"expected 14 joints, got nq={self.model.nq}")
        self.frame_ids: list[int] = []
        self.joint7_ids: list[int] = []
        for prefix in ("left_", "right_"):
            jid = self.model.getJointId(prefix + "lbr_iiwa_joint_7")
            fid_link7 = self.model.getFrameId(prefix + "lbr_iiwa_link_7")
            placement = self.model.frames[fid_link7].placement * pin.SE3(model.X_7G)
            fid = self.model.addFrame(
                pin.Frame(prefix + "G", jid, fid_link7, placement, pin.FrameType.OP_FRAME)
            )
            self.frame_ids.append(fid)
            self.joint7_ids.append(jid)
        self.data = self.model.createData()
        # Joint ids of the key points per arm: joint 2 = S, joint 4 = E, joint 6 = Wc.
        self.key_joint_ids = [
            [self.model.getJointId(f"{p}lbr_iiwa_joint_{k}") for k in (2, 4, 6)]
            for p in ("left_", "right_")
        ]

    def _q(self, q14: object) -> np.ndarray:
        return as_vector(q14, 14, "q14")

    def fk(self, q14: object) -> tuple[np.ndarray, np.ndarray]:
        """(X_WGl, X_WGr) (4, 4) each."""
        q = self._q(q14)
        pin.framesForwardKinematics(self.model, self.data, q)
        return tuple(self.data.oMf[f].homogeneous.copy() for f in self.frame_ids)  # type: ignore[return-value]

    def frame_pose(self, q14: object, frame: str) -> np.ndarray:
        """X_W<frame> (4, 4) of any named frame, e.g. 'left_lbr_iiwa_link_3'."""
        q = self._q(q14)
        pin.framesForwardKinematics(self.model, self.data, q)
        return self.data.oMf[self.model.getFrameId(frame)].homogeneous.copy()

    def key_points(self, q14: object, arm: int) -> np.ndarray:
        """World positions (3, 3) of S, E, Wc of arm LEFT/RIGHT (joint 2, 4, 6 origins)."""
        q = self._q(q14)
        pin.forwardKinematics(self.model, self.data, q)
        return np.array([self.data.oMi[j].translation for j in self.key_joint_ids[arm]])

    def X_LR(self, q14: object) -> np.ndarray:
        """Right grasp frame in the left one."""
        X_WGl, X_WGr = self.fk(q14)
        return inverse(X_WGl) @ X_WGr

    def jacobians(self, q14: object, reference: str = "WORLD") -> tuple[np.ndarray, np.ndarray]:
        """(J_l, J_r), each (6, 14) rows (v, w), of the G frames in `reference`.

        WORLD: spatial twist at the world origin (the same for every frame on link_7);
        LOCAL_WORLD_ALIGNED: velocity of the G origin, world axes; LOCAL: G axes.
        """
        ref = _REF[reference]
        q = self._q(q14)
        pin.computeJointJacobians(self.model, self.data, q)
        pin.updateFramePlacements(self.model, self.data)
        return tuple(
            pin.getFrameJacobian(self.model, self.data, f, ref).copy() for f in self.frame_ids
        )  # type: ignore[return-value]

    def relative_jacobian(self, q14: object) -> np.ndarray:
        """J_w = J_R^W - J_L^W (6, 14): WORLD twist of X_LR's variation (curvature.md §6.3)."""
        J_l, J_r = self.jacobians(q14, "WORLD")
        return J_r - J_l

    def kinematic_hessians(
        self, q14: object, reference: str = "WORLD"
    ) -> tuple[np.ndarray, np.ndarray]:
        """(H_l, H_r), each (6, 14, 14) with H[k, j, i] = d J[k, j] / d q_i, of the G frames.

        pinocchio 4.1 returns column-major tensor memory with C-order strides; it is
        reinterpreted here (docs/pitfalls.md) and the layout is tested against finite differences.
        """
        ref = _REF[reference]
        q = self._q(q14)
        pin.computeJointJacobians(self.model, self.data, q)
        pin.updateFramePlacements(self.model, self.data)
        pin.computeJointKinematicHessians(self.model, self.data, q)
        nv = self.model.nv
        out = []
        for f in self.frame_ids:
            raw = pin.getFrameKinematicHessian(self.model, self.data, f, ref)
            out.append(np.asarray(raw).reshape(-1).reshape((6, nv, nv), order="F").copy())
        return tuple(out)  # type: ignore[return-value]


def single_arm_model(exact_pi: bool = True) -> tuple[pin.Model, int]:
    """One arm in its base frame with a grasp frame `G` on link_7: (model, G frame id)."""
    text = model.iiwa_urdf_path().read_text()
    if exact_pi:
        text = text.replace("1.57079632679", repr(math.pi / 2)).replace(
            "3.14159265359", repr(math.pi)
        )
    m = pin.buildModelFromXML(text)
    jid = m.getJointId("lbr_iiwa_joint_7")
    fid7 = m.getFrameId("lbr_iiwa_link_7")
    placement = m.frames[fid7].placement * pin.SE3(model.X_7G)
    fid = m.addFrame(pin.Frame("G", jid, fid7, placement, pin.FrameType.OP_FRAME))
    return m, fid
