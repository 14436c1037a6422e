"""Run-time URDF for one iiwa 14 with a WSG-50-like parallel-jaw gripper fixed at the flange.

Why generated: the arm model must come from the installed ``pybullet_data`` package (never copied
into the repo), and a gripper attached by a constraint jitters, so we splice our primitive gripper
into the arm's URDF text (mesh paths made absolute) and cache the result in a temp directory.

Gripper geometry, in the link_7 frame (z along the flange normal, fingers close along y):

- flange F at z = 0.045 (`worker.robot.model.FLANGE_OFFSET`); palm box 0.05 (x) x 0.15 (y)
  x 0.075 (z) just below it (z 0.045..0.12);
- two prismatic fingers, 0.02 (x) x 0.015 (y) x 0.08 (z), hanging from the palm (z 0.12..0.20);
  joint value d in [0, FINGER_TRAVEL] is the gap of that finger's inner face from the centre
  plane (0 = closed onto the centre, 0.055 = open), so the opening is 2 d;
- tool frame G at z = 0.045 + 0.115 = 0.16 (mid-finger, `model.X_7G`), same rotation as link_7.
"""

from __future__ import annotations

import hashlib
import re
import tempfile
from dataclasses import dataclass
from pathlib import Path

from worker.robot.model import FLANGE_OFFSET, iiwa_urdf_path

PALM_SIZE = (0.05, 0.15, 0.075)
FINGER_SIZE = (0.02, 0.015, 0.08)
FINGER_TRAVEL = 0.055
PALM_MASS = 0.8
FINGER_MASS = 0.1

ARM_LINKS = 7
# Link indices in the generated body (pybullet link index = joint index).
PALM_LINK = 7
FINGER_LINKS = (8, 9)  # (-y finger, +y finger)


@dataclass(frozen=True)
class GripperSpec:
    """Physical parameters of the finger drive and pads.

    Default 9 N per finger (friction safety factor ~1.1 on the 2 kg box): an abrupt relative-pose
    offset drops the box, the study's premise, but so does slow drift; a firmer grip trades one
    for the other, so the force is a world setting (docs/specs/scene.md, "The grip force
    trade-off"; figures in docs/results.md, "Simulation and grippers").
    """

    finger_force: float = 9.0  # N, max force of each finger's drive
    finger_velocity: float = 0.1  # m/s, finger speed limit
    pad_friction: float = 1.0  # combined with the box's (product): 1.0 x 0.6
    # Grasp-model candidates (docs/WORLD.md). None: today's rigid mount / rigid pad contacts.
    mount_stiffness: float | None = None  # N/m, spring of a palm slide along G x (box axis)
    mount_damping: float = 30.0  # N s/m of that slide
    pad_stiffness: float | None = None  # N/m, PyBullet contactStiffness of the finger pads
    pad_damping: float = 100.0  # N s/m, contactDamping (used only with pad_stiffness)

    @property
    def compliant_mount(self) -> bool:
        return self.mount_stiffness is not None


MOUNT_TRAVEL = 0.04  # m each way: the compliant palm slide's limit along G x


def _box_inertia(m: float, sx: float, sy: float, sz: float) -> str:
    ixx = m * (sy**2 + sz**2) / 12
    iyy = m * (sx**2 + sz**2) / 12
    izz = m * (sx**2 + sy**2) / 12
    return f'<inertia ixx="{ixx:.6g}" ixy="0" ixz="0" iyy="{iyy:.6g}" iyz="0" izz="{izz:.6g}"/>'


def _link(name: str, size: tuple[float, float, float], xyz: tuple, mass: float, rgba: str) -> str:
    s = " ".join(f"{v:.6g}" for v in size)
    o = " ".join(f"{v:.6g}" for v in xyz)
    return f"""
  <link name="{name}">
    <inertial><origin xyz="{o}"/><mass value="{mass}"/>{_box_inertia(mass, *size)}</inertial>
    <visual><origin xyz="{o}"/><geometry><box size="{s}"/></geometry>
      <material name="{name}_mat"><color rgba="{rgba}"/></material></visual>
    <collision><origin xyz="{o}"/><geometry><box size="{s}"/></geometry></collision>
  </link>"""


def _mount_joint(compliant: bool) -> str:
    """The palm's joint on link_7: fixed (rigid), or a slide along G x (the box axis while
    grasped) whose spring-damper `Scene.step` applies; the joint index (7) is the same."""
    if not compliant:
        return '<joint name="gripper_mount" type="fixed">'
    lim = f'<limit lower="{-MOUNT_TRAVEL}" upper="{MOUNT_TRAVEL}" effort="1000" velocity="1"/>'
    return f'<joint name="gripper_mount" type="prismatic"><axis xyz="1 0 0"/>{lim}'


def gripper_urdf_fragment(compliant_mount: bool = False) -> str:
    """Links and joints of the gripper, to be inserted before ``</robot>``."""
    px, py, pz = PALM_SIZE
    fx, fy, fz = FINGER_SIZE
    palm = _link("gripper_palm", PALM_SIZE, (0, 0, pz / 2), PALM_MASS, "0.25 0.25 0.3 1")
    # Finger link frames sit on the centre plane at the palm's bottom; the joint moves the frame
    # along -y (finger a) or +y (finger b), so the inner face is at |y| = d.
    fa = _link("gripper_finger_a", FINGER_SIZE, (0, -fy / 2, fz / 2), FINGER_MASS, "0.8 0.8 0.8 1")
    fb = _link("gripper_finger_b", FINGER_SIZE, (0, fy / 2, fz / 2), FINGER_MASS, "0.8 0.8 0.8 1")
    lim = f'<limit lower="0" upper="{FINGER_TRAVEL}" effort="40" velocity="0.2"/>'
    joints = f"""
  {_mount_joint(compliant_mount)}
    <parent link="lbr_iiwa_link_7"/><child link="gripper_palm"/>
    <origin xyz="0 0 {FLANGE_OFFSET}"/>
  </joint>
  <joint name="gripper_finger_a_joint" type="prismatic">
    <parent link="gripper_palm"/><child link="gripper_finger_a"/>
    <origin xyz="0 0 {pz}"/><axis xyz="0 -1 0"/>{lim}<dynamics damping="1.0"/>
  </joint>
  <joint name="gripper_finger_b_joint" type="prismatic">
    <parent link="gripper_palm"/><child link="gripper_finger_b"/>
    <origin xyz="0 0 {pz}"/><axis xyz="0 1 0"/>{lim}<dynamics damping="1.0"/>
  </joint>
"""
    return palm + fa + fb + joints


# Primitive stand-ins for the link meshes (visual only; collisions keep the meshes): a
# cylinder from each link origin to the next joint, (length along z or y, radius). TinyRenderer
# cost grows with triangles, and the iiwa meshes have thousands per link.
_LINK_CYLINDERS = {
    0: ("z", 0.1575, 0.09), 1: ("z", 0.2025, 0.075), 2: ("y", 0.2045, 0.07),
    3: ("z", 0.2155, 0.07), 4: ("y", 0.1845, 0.065), 5: ("z", 0.2155, 0.065),
    6: ("y", 0.081, 0.06), 7: ("z", 0.045, 0.045),
}  # fmt: skip
_LINK_COLOURS = ("0.2 0.2 0.2 1", "0.5 0.7 1.0 1", "1.0 0.42 0.04 1")


def _primitive_visual(link: int) -> str:
    axis, length, radius = _LINK_CYLINDERS[link]
    if axis == "z":
        origin = f'<origin xyz="0 0 {length / 2:.6g}"/>'
    else:
        origin = f'<origin rpy="-1.5707963267948966 0 0" xyz="0 {length / 2:.6g} 0"/>'
    rgba = _LINK_COLOURS[0 if link == 0 else 1 + link % 2]
    return (
        f'<visual>{origin}<geometry><cylinder length="{length:.6g}" radius="{radius}"/>'
        f'</geometry><material name="prim_{link}"><color rgba="{rgba}"/></material></visual>'
    )


def _with_primitive_visuals(text: str) -> str:
    def repl(m: re.Match) -> str:
        link = int(m.group(1))
        body = re.sub(r"<visual>.*?</visual>", _primitive_visual(link), m.group(2), flags=re.S)
        return f'<link name="lbr_iiwa_link_{link}">{body}</link>'

    return re.sub(r'<link name="lbr_iiwa_link_(\d)">(.*?)</link>', repl, text, flags=re.S)


def arm_with_gripper_urdf_text(visual: str = "mesh", compliant_mount: bool = False) -> str:
    """visual: "mesh" (the iiwa's meshes) or "primitive" (cylinders, fast to render);
    compliant_mount: the palm on a slide (`_mount_joint`) instead of fixed."""
    src = iiwa_urdf_path()
    text = src.read_text()
    mesh_dir = src.parent
    text = re.sub(
        r'filename="(meshes/[^"]+)"', lambda m: f'filename="{mesh_dir / m.group(1)}"', text
    )
    if visual == "primitive":
        text = _with_primitive_visuals(text)
    elif visual != "mesh":
        raise ValueError(f"visual must be 'mesh' or 'primitive', got {visual!r}")
    # The placeholder base has zero mass; it is loaded with a fixed base anyway.
    idx = text.rindex("</robot>")
    return text[:idx] + gripper_urdf_fragment(compliant_mount) + "\n</robot>\n"


def arm_with_gripper_urdf(
    cache_dir: Path | None = None, visual: str = "mesh", compliant_mount: bool = False
) -> Path:
    """Write (once per content) and return the path of the combined URDF."""
    text = arm_with_gripper_urdf_text(visual, compliant_mount)
    digest = hashlib.sha1(text.encode()).hexdigest()[:12]
    root = cache_dir or Path(tempfile.gettempdir()) / "constraint_lab_urdf"
    root.mkdir(parents=True, exist_ok=True)
    path = root / f"iiwa14_wsg_{digest}.urdf"
    if not path.exists():
        tmp = path.with_suffix(f".{id(text)}.tmp")
        tmp.write_text(text)
        tmp.replace(path)
    return path
