"""Mirror a PyBullet world into a viser scene: one frame per link, the link's visuals under it.

Why from PyBullet rather than a URDF loader: the world already holds everything (arms with the
generated gripper, table, shelf, box) with its geometry; viser's URDF helper needs yourdfpy,
which is not installed. Visual frames from `getVisualShapeData` are relative to the link
(URDF) frame; link frames come from `getLinkStates(...)[4:6]`, and a base's link frame is its
centre-of-mass pose times the inverse local inertial frame (PyBullet reports base COMs).
Meshes (or the primitives the scene was built with) are sent to the client once; each update
then sends one pose per link that moved. `capture` (PyBullet) and `publish` (viser) are split so
the control thread only pays for reading the poses.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import lru_cache

import numpy as np
import pybullet as p

ARM_RGB = (235, 120, 40)


@dataclass(frozen=True)
class LinkRef:
    body: int
    link: int  # -1: base
    name: str


def xyzw_to_wxyz(q) -> tuple[float, float, float, float]:  # noqa: ANN001
    return (float(q[3]), float(q[0]), float(q[1]), float(q[2]))


@lru_cache(maxsize=64)
def _load_mesh(path: str) -> tuple[np.ndarray, np.ndarray]:
    import trimesh

    mesh = trimesh.load(path, force="mesh", process=False)
    return np.asarray(mesh.vertices, dtype=np.float32), np.asarray(mesh.faces, dtype=np.uint32)


@lru_cache(maxsize=64)
def _primitive(geom: int, length: float, radius: float) -> tuple[np.ndarray, np.ndarray]:
    """Triangle mesh of a PyBullet cylinder/capsule (centred, axis z, as PyBullet has it)."""
    import trimesh

    if geom == p.GEOM_CAPSULE:
        mesh = trimesh.creation.capsule(height=length, radius=radius, count=[16, 16])
    else:
        mesh = trimesh.creation.cylinder(radius=radius, height=length, sections=24)
    return np.asarray(mesh.vertices, dtype=np.float32), np.asarray(mesh.faces, dtype=np.uint32)


class SceneMirror:
    """Creates the viser nodes for every visual of `bodies` and updates their link poses."""

    def __init__(self, client, server, bodies: list[int], root: str = "/world") -> None:  # noqa: ANN001
        self.client = client
        self.server = server
        self.root = root
        self.links: list[LinkRef] = []
        self.frames: dict[tuple[int, int], object] = {}
        self._base_inertia: dict[int, tuple] = {}
        self._body_links: dict[int, list[int]] = {}
        self._sent: dict[tuple[int, int], tuple] = {}
        self._snapshot: dict | None = None
        for body in bodies:
            self._add_body(body)
        self.update()

    def _add_body(self, body: int) -> None:
        c = self.client
        info = c.getDynamicsInfo(body, -1)
        self._base_inertia[body] = c.invertTransform(info[3], info[4])
        shapes = c.getVisualShapeData(body)
        links = sorted({int(v[1]) for v in shapes})
        self._body_links[body] = [i for i in links if i >= 0]
        for link in links:
            name = f"{self.root}/b{body}/l{link + 1}"
            self.frames[(body, link)] = self.server.scene.add_frame(name, show_axes=False)
            self.links.append(LinkRef(body, link, name))
        for k, v in enumerate(shapes):
            self._add_visual(f"{self.root}/b{body}/l{int(v[1]) + 1}/v{k}", v)

    def _add_visual(self, name: str, v) -> None:  # noqa: ANN001
        geom, dims, path, pos, orn, rgba = v[2], v[3], v[4], v[5], v[6], v[7]
        scene = self.server.scene
        wxyz, position = xyzw_to_wxyz(orn), tuple(float(x) for x in pos)
        rgb = tuple(int(255 * x) for x in rgba[:3])
        if path:  # a mesh file (the arm links); PyBullet's geometry code varies with the loader
            verts, faces = _load_mesh(path.decode() if isinstance(path, bytes) else path)
            color = ARM_RGB if rgb == (255, 255, 255) else rgb
            scene.add_mesh_simple(name, verts * np.asarray(dims, dtype=np.float32), faces,
                                  color=color, wxyz=wxyz, position=position)  # fmt: skip
        elif geom == p.GEOM_BOX:
            scene.add_box(name, color=rgb, dimensions=tuple(dims), wxyz=wxyz, position=position)
        elif geom in (p.GEOM_CYLINDER, p.GEOM_CAPSULE):  # dims = (length, radius), axis z
            verts, faces = _primitive(int(geom), float(dims[0]), float(dims[1]))
            scene.add_mesh_simple(name, verts, faces, color=rgb, wxyz=wxyz, position=position)
        elif geom == p.GEOM_SPHERE:
            scene.add_icosphere(name, radius=float(dims[0]), color=rgb, position=position)

    def poses(self) -> dict[tuple[int, int], tuple[tuple, tuple]]:
        """(body, link) -> (position, xyzw) of each link frame in the world."""
        c = self.client
        out = {}
        for body, links in self._body_links.items():
            pos, orn = c.getBasePositionAndOrientation(body)
            inv_pos, inv_orn = self._base_inertia[body]
            out[(body, -1)] = c.multiplyTransforms(pos, orn, inv_pos, inv_orn)
            if links:
                states = c.getLinkStates(body, links, computeForwardKinematics=True)
                for link, s in zip(links, states, strict=True):
                    out[(body, link)] = (s[4], s[5])
        return out

    def capture(self) -> None:
        """Snapshot the link poses (PyBullet: call on the thread that owns the world)."""
        self._snapshot = self.poses()

    def publish(self, tol: float = 1e-5) -> int:
        """Send the captured link poses that moved by more than `tol` since last sent (any
        thread; viser's message encoding stays off the control thread); returns how many."""
        poses, self._snapshot = self._snapshot, None
        if poses is None:
            return 0
        sent = 0
        with self.server.atomic():
            for key, frame in self.frames.items():
                pose = poses[key]
                flat = (*pose[0], *pose[1])
                last = self._sent.get(key)
                if (
                    last is not None
                    and max(abs(a - b) for a, b in zip(flat, last, strict=True)) < tol
                ):
                    continue
                self._sent[key] = flat
                frame.position = pose[0]
                frame.wxyz = xyzw_to_wxyz(pose[1])
                sent += 1
        return sent

    def update(self) -> int:
        """capture() then publish(), on one thread (replay)."""
        self.capture()
        return self.publish()
