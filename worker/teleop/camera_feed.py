"""Camera images for the teleop panel, rendered in a helper process a few times a second.

Why a process: one TinyRenderer camera costs several ms (tens of ms on a loaded machine) and
PyBullet holds the GIL while rendering, so rendering on the control thread (or another thread)
stalls 100 Hz ticks. The helper owns a copy of the world; at `rate_hz` the control thread sends
it the state (arm and finger joints, box pose: a few hundred bytes, non-blocking), the helper
places its copy, renders all cameras into shared memory and says "done"; the next tick copies
the images out (a pipe would block the reader while a slow helper writes 100+ kB).
"""

from __future__ import annotations

import contextlib
import multiprocessing as mp
import time
from typing import Any

import numpy as np

from worker.sim.cameras import CameraConfig
from worker.sim.scene import ARM_JOINTS, FINGER_JOINTS, Scene, SceneConfig


def scene_state(scene: Scene) -> dict[str, Any]:
    """What the renderer needs to place its copy: joints (14,), fingers (2, 2), box pose (7,)."""
    return {"q": scene.joints(), "fingers": scene.finger_openings(), "box": scene.box_pose()}


def place(scene: Scene, state: dict[str, Any]) -> None:
    c = scene.client
    for a, arm in enumerate(scene.arms):
        for j in ARM_JOINTS:
            c.resetJointState(arm, j, float(state["q"][7 * a + j]))
        for k, j in enumerate(FINGER_JOINTS):
            c.resetJointState(arm, j, float(state["fingers"][a][k]))
    b = state["box"]
    c.resetBasePositionAndOrientation(scene.box, tuple(b[:3]), tuple(b[3:]))


def _frames(buf, cameras: CameraConfig) -> np.ndarray:  # noqa: ANN001
    shape = (len(cameras.names), cameras.height, cameras.width, 3)
    return np.ndarray(shape, dtype=np.uint8, buffer=buf)


def _serve(conn, shm_name: str, scene_config: SceneConfig, cameras: CameraConfig) -> None:  # noqa: ANN001
    from multiprocessing import shared_memory

    from worker.sim.cameras import Cameras

    shm = shared_memory.SharedMemory(name=shm_name)
    frames = _frames(shm.buf, cameras)
    scene = Scene(scene_config)
    cams = Cameras(scene, cameras)
    conn.send("ready")
    while True:
        state = conn.recv()
        if state is None:
            break
        place(scene, state)
        for k, name in enumerate(cameras.names):
            frames[k] = cams.render(name)[0]
        conn.send("done")  # the images are in shared memory: the pipe carries 4 bytes
    del frames
    shm.close()
    scene.close()


class CameraFeed:
    """`tick()` after every control tick; `images` maps name -> (version, rgb)."""

    def __init__(self, scene: Scene, cameras: CameraConfig, rate_hz: float = 5.0) -> None:
        self.scene = scene
        self.names = tuple(cameras.names)
        self.period = 1.0 / rate_hz if rate_hz > 0 else float("inf")
        self.images: dict[str, tuple[int, np.ndarray]] = {}
        self.renders = 0
        from multiprocessing import shared_memory

        n = len(self.names) * cameras.height * cameras.width * 3
        self._shm = shared_memory.SharedMemory(create=True, size=n)
        self._frames = _frames(self._shm.buf, cameras)
        ctx = mp.get_context("spawn")
        self._conn, child = ctx.Pipe()
        self._proc = ctx.Process(target=_serve, args=(child, self._shm.name, scene.config, cameras),
                                 daemon=True, name="teleop-cameras")  # fmt: skip
        self._proc.start()
        child.close()
        self._ready = False
        self._busy = False
        self.dead = False
        self._next = time.perf_counter()

    def tick(self) -> None:
        if self.dead:
            return
        try:
            self._tick()
        except (EOFError, OSError):  # the helper died: no more images, the session goes on
            self.dead = True

    def _tick(self) -> None:
        conn = self._conn
        if self._busy or not self._ready:
            if not conn.poll():
                return
            msg = conn.recv()
            if msg == "ready":
                self._ready = True
            else:  # "done": copy out, the helper may write the next set after our next send
                v = self.renders + 1
                self.images = {n: (v, self._frames[k].copy()) for k, n in enumerate(self.names)}
                self.renders = v
            self._busy = False
        now = time.perf_counter()
        if self._ready and now >= self._next:
            self._next = max(self._next + self.period, now - self.period)
            conn.send(scene_state(self.scene))
            self._busy = True

    def close(self) -> None:
        with contextlib.suppress(BrokenPipeError, OSError):
            self._conn.send(None)
        self._proc.join(timeout=5)
        if self._proc.is_alive():
            self._proc.kill()
            self._proc.join(timeout=5)
        self._conn.close()
        del self._frames
        self._shm.close()
        self._shm.unlink()
