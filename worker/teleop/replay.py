"""Replay a stored episode or evaluation trial in a viser view: time slider, play/pause, speed.

The robots and the box are placed kinematically in a PyBullet scene (no physics stepping) from
the recorded 10 Hz joints, gripper state and box pose, and mirrored into viser with the same
`SceneMirror` as the live session; camera images of the step are shown when recorded. Both
tool paths (FK of the recorded joints) are drawn; for episodes the transport segment (lock
engaged) is coloured by the commanded relative-transform error. For evaluation trials
(worker/evaluation/record.py) every predicted action chunk is drawn as the two grippers' paths
(FK of the predicted joints at the knot points) coloured by that knot's constraint error, and
the chunk in force at the current step is highlighted. A hardware session's LCM log replays
the arms as measured (`session_replay_data`: joints and finger separations decoded with the
generated Drake types); no box, since nothing on the bus observes it.
"""

from __future__ import annotations

import time
from collections.abc import Callable

import numpy as np

from control.vocab import ACTIONS, OBS_BOX_POSE, OBS_JOINTS, OBS_PREV_GRIP, TELEOP_LOCK
from worker.robot.geometry import pose_error
from worker.robot.kinematics import X_LR_batch, fk_world_batch
from worker.sim import gripper
from worker.sim.scene import ARM_JOINTS, FINGER_JOINTS, Scene
from worker.teleop.force_overlay import ForceOverlay
from worker.teleop.scene_mirror import SceneMirror

SPEEDS = ("0.25", "0.5", "1", "2", "4")
HIGHLIGHT_RGB = (255, 210, 0)


def trial_replay_data(arrays: dict[str, np.ndarray]) -> dict[str, np.ndarray]:
    """An evaluation trial's arrays (record.py) in the replay's terms."""
    cmd = np.asarray(arrays["command"], dtype=float)
    out = {
        OBS_JOINTS: np.asarray(arrays["joints"], dtype=float),
        OBS_PREV_GRIP: cmd[:, 14:16],
        ACTIONS: cmd,
    }
    if "box_pose" in arrays:  # a hardware trial has none
        out[OBS_BOX_POSE] = np.asarray(arrays["box_pose"], dtype=float)
    if "opening" in arrays:  # opening = 2 x the finger joint value
        out["fingers"] = np.repeat(np.asarray(arrays["opening"], dtype=float)[:, :, None] / 2, 2, 2)
    for k in ("chunks", "chunk_t", "chunk_pos_cm", "t", "internal_force"):
        if k in arrays:
            out[k] = np.asarray(arrays[k])
    return out


def session_replay_data(trajectory: dict[str, np.ndarray]) -> dict[str, np.ndarray]:
    """A session log's measured trajectory (`session_log.measured_trajectory`) in the replay's
    terms: joints, and each finger joint at half the measured separation."""
    sep_m = np.asarray(trajectory["separation_mm"], dtype=float) * 1e-3
    return {
        OBS_JOINTS: np.asarray(trajectory["joints"], dtype=float),
        "fingers": np.repeat(sep_m[:, :, None] / 2, 2, axis=2),
    }


def place_arms(scene: Scene, q14: np.ndarray, grip: np.ndarray,
               fingers: np.ndarray | None = None) -> None:  # fmt: skip
    """Set both arms' joints kinematically; fingers (2, 2) joint values, else from the grip
    commands (0 open .. 1 closed)."""
    c = scene.client
    for a, arm in enumerate(scene.arms):
        for j in ARM_JOINTS:
            c.resetJointState(arm, j, float(q14[7 * a + j]))
        opening = gripper.FINGER_TRAVEL * (1.0 - float(np.clip(grip[a], 0, 1)))
        for i, j in enumerate(FINGER_JOINTS):
            c.resetJointState(arm, j, float(fingers[a, i]) if fingers is not None else opening)


def error_colours(pos_err: np.ndarray, scale: float = 0.01) -> np.ndarray:
    """(N, 3) uint8: green at 0 error to red at `scale` metres and beyond."""
    s = np.clip(np.asarray(pos_err) / scale, 0.0, 1.0)[:, None]
    return (np.array([40, 200, 80]) * (1 - s) + np.array([230, 40, 40]) * s).astype(np.uint8)


class EpisodeReplay:
    """Binds one episode (data dict at the policy rate) to a viser server."""

    def __init__(self, server, data: dict[str, np.ndarray], attrs: dict, title: str) -> None:  # noqa: ANN001
        self.server = server
        self.data = data
        self.hz = float(attrs.get("policy_hz", 10.0))
        self.T = len(data[OBS_JOINTS])
        self.scene = Scene()
        s = self.scene
        self.mirror = SceneMirror(s.client, server, [s.table, s.shelf, s.box, *s.arms])
        if OBS_BOX_POSE not in data:  # nothing observed the box (the real arms): not drawn
            for (body, _), frame in self.mirror.frames.items():
                if body == s.box:
                    frame.visible = False
        self._draw_paths(data)
        self.chunk_paths = self._draw_chunks(data) if "chunks" in data else None
        gui = server.gui
        outcome = (attrs.get("outcome") or {}).get("outcome") or "—"
        gui.add_markdown(f"**{title}** · {self.T} steps · outcome {outcome}")
        self.slider = gui.add_slider("Step", 0, max(self.T - 1, 1), 1, 0)
        self.play = gui.add_checkbox("Playing", False)
        self.speed = gui.add_dropdown("Speed", SPEEDS, initial_value="1")
        self.time_md = gui.add_markdown("t = 0.00 s")
        self.force = (  # a trial's internal force: the box tinted by it (force_overlay.py)
            ForceOverlay(server, f"{self.mirror.root}/b{s.box}/l0", data["internal_force"])
            if "internal_force" in data else None
        )  # fmt: skip
        self.cams = [k for k in sorted(data) if k.startswith("cam_") and data[k].ndim == 4]
        self.images = {k: gui.add_image(data[k][0], label=k) for k in self.cams}
        self._shown = -1
        self._t = 0.0
        self.show(0)

    def _draw_paths(self, data: dict[str, np.ndarray]) -> None:
        q = np.asarray(data[OBS_JOINTS], dtype=float)
        if len(q) < 2:
            return
        Xl, Xr = fk_world_batch(q)
        lock = np.asarray(data.get(TELEOP_LOCK, np.zeros(len(q), bool)), dtype=bool)
        err = np.zeros(len(q))
        if lock.any():
            i0 = int(np.argmax(lock))
            X = X_LR_batch(np.asarray(data[ACTIONS])[:, :14])
            err[lock] = pose_error(np.broadcast_to(X[i0], X[lock].shape), X[lock])[0]
        seg_c = error_colours(np.maximum(err[:-1], err[1:]))
        for name, X in (("left", Xl), ("right", Xr)):
            p = X[:, :3, 3]
            pts = np.stack([p[:-1], p[1:]], axis=1)
            self.server.scene.add_line_segments(
                f"/paths/{name}", pts.astype(np.float32), np.repeat(seg_c[:, None], 2, axis=1),
                thickness=3.0, thickness_units="screen",
            )  # fmt: skip

    def _draw_chunks(self, data: dict[str, np.ndarray]) -> list[np.ndarray]:
        """All predicted chunks as knot paths of both grippers, coloured by constraint error;
        returns each chunk's (2 arms x (H-1) segments, 2, 3) points for highlighting."""
        chunks = np.asarray(data["chunks"], dtype=float)  # (C, H, 16)
        if chunks.size == 0:
            return []
        C, H = chunks.shape[:2]
        Xl, Xr = fk_world_batch(chunks[:, :, :14].reshape(-1, 14))
        p = np.stack([Xl[:, :3, 3], Xr[:, :3, 3]]).reshape(2, C, H, 3)
        seg = np.stack([p[:, :, :-1], p[:, :, 1:]], axis=3)  # (2, C, H-1, 2, 3)
        err = np.nan_to_num(np.asarray(data.get("chunk_pos_cm", np.zeros((C, H))), float)) / 100
        col = error_colours(np.maximum(err[:, :-1], err[:, 1:]).reshape(-1))
        col = np.broadcast_to(col.reshape(1, C, H - 1, 1, 3), (2, C, H - 1, 2, 3))
        self.server.scene.add_line_segments(
            "/chunks/all", seg.reshape(-1, 2, 3).astype(np.float32), col.reshape(-1, 2, 3),
            thickness=1.5, thickness_units="screen",
        )  # fmt: skip
        self.current_chunk = self.server.scene.add_line_segments(
            "/chunks/current", seg[:, 0].reshape(-1, 2, 3).astype(np.float32), HIGHLIGHT_RGB,
            thickness=5.0, thickness_units="screen",
        )  # fmt: skip
        self.chunk_t = np.asarray(data.get("chunk_t", np.arange(C) / self.hz), dtype=float)
        return [seg[:, c].reshape(-1, 2, 3).astype(np.float32) for c in range(C)]

    def chunk_at(self, k: int) -> int:
        """Index of the latest chunk predicted at or before step k (-1 before the first)."""
        return int(np.searchsorted(self.chunk_t, k / self.hz + 1e-9, side="right")) - 1

    def show(self, k: int) -> None:
        """Place robots, fingers and box at step k and send it."""
        k = int(min(max(k, 0), self.T - 1))
        c, s, d = self.scene.client, self.scene, self.data
        grip = d[OBS_PREV_GRIP][k] if OBS_PREV_GRIP in d else np.zeros(2)
        place_arms(s, d[OBS_JOINTS][k], grip, d["fingers"][k] if "fingers" in d else None)
        if OBS_BOX_POSE in d:
            b = d[OBS_BOX_POSE][k]
            c.resetBasePositionAndOrientation(s.box, tuple(b[:3]), tuple(b[3:]))
        self.mirror.update()
        if self.chunk_paths:
            i = self.chunk_at(k)
            self.current_chunk.visible = i >= 0
            if i >= 0:
                self.current_chunk.points = self.chunk_paths[i]
        for name, h in self.images.items():
            h.image = d[name][k]
        self.time_md.content = f"t = {k / self.hz:.2f} s · step {k}/{self.T - 1}"
        if self.force is not None:
            self.force.show(k)
        self._shown = k

    @property
    def shown(self) -> int:
        """The step on screen (-1 before the first show)."""
        return self._shown

    def live(self) -> dict[str, int | float]:
        """The step on screen and its time (s), on the episode summary's clock (step / policy
        rate): what the job publishes so the replay page's plots put their cursor there."""
        return {"step": self._shown, "t": round(max(self._shown, 0) / self.hz, 4)}

    def tick(self, dt: float) -> None:
        """Advance the clock while playing; follow the slider otherwise."""
        if self.play.value:
            self._t += dt * float(self.speed.value)
            k = int(self._t * self.hz)
            if k >= self.T - 1:
                k, self._t = self.T - 1, (self.T - 1) / self.hz
                self.play.value = False
            if k != self.slider.value:
                self.slider.value = k
        else:
            self._t = self.slider.value / self.hz
        if self.slider.value != self._shown:
            self.show(self.slider.value)

    def run(self, should_stop: Callable[[], bool], fps: float = 30.0) -> None:
        period = 1.0 / fps
        while not should_stop():
            self.tick(period)
            time.sleep(period)

    def close(self) -> None:
        self.scene.close()
