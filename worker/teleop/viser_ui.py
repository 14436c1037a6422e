"""The teleop GUI in a viser server, bound to a `TeleopSession` through its control API.

Per arm: a transform gizmo for the gripper target (a sphere at its centre turns red while that
arm is held), an elbow (SEW psi) slider and a gripper checkbox. Global: lock toggle with the
control arm, status line (ok / held: reason, from the latest solve), relative-transform error
readout, the commanded elbow angles, box reset (distribution or typed pose), record start /
stop & save (into a named teleop dataset) / discard, and the four camera images. While locked
the subordinate's gizmo follows its commanded pose and its drag handles are disabled; its
elbow slider still works (the elbow is the one free degree of freedom the lock leaves it). When
a new target drops an elbow request that held its arm (`TeleopSession.set_target`), the
slider moves back to the elbow the arm holds.

On the real arms (a session with a dead-man, `SessionConfig.deadman_s`) there is no box reset
(the box is placed by hand) and an "Enable" button that must be held: viser's client repeats a
hold message at `DEADMAN_HZ` while it is pressed, each refreshes the session's enable, and the
session holds once `deadman_s` passes without one (button released, tab closed, network lost).
An E-STOP button calls `estop` (the job's: e-stop the connector).

GUI callbacks run in viser's thread pool and only call the session's API; `refresh()` (called
from the job's UI thread a few times a second) pushes the session state back to the widgets.
"""

from __future__ import annotations

import math
from collections.abc import Callable

import numpy as np

from control.vocab import ARM_NAMES, LEFT
from worker.data.episode import Episode
from worker.robot.geometry import matrix_to_quat_xyzw, quat_xyzw_to_matrix
from worker.sim.scene import BoxPose2D
from worker.teleop.session import TeleopSession

OK_RGB, HELD_RGB, FOLLOW_RGB = (40, 200, 80), (230, 40, 40), (150, 150, 150)
DEADMAN_HZ = 10.0  # hold messages per second while the enable button is pressed
SaveFn = Callable[[Episode, str], str]  # (episode, dataset name) -> message


def wxyz_of(X: np.ndarray) -> tuple[float, float, float, float]:
    x, y, z, w = matrix_to_quat_xyzw(np.asarray(X)[:3, :3])
    return (float(w), float(x), float(y), float(z))


def pose_of(wxyz, position) -> np.ndarray:  # noqa: ANN001
    w, x, y, z = (float(v) for v in wxyz)
    X = np.eye(4)
    X[:3, :3] = quat_xyzw_to_matrix(
        np.array([x, y, z, w]) / math.sqrt(w * w + x * x + y * y + z * z)
    )
    X[:3, 3] = np.asarray(position, dtype=float)
    return X


def _deg(angle: float) -> float:
    """rad -> deg in [-180, 180] (the elbow sliders' range)."""
    return math.degrees(math.remainder(angle, 2 * math.pi))


def parse_box_pose(text: str) -> BoxPose2D:
    """'x, y, theta_deg' -> BoxPose2D (m, m, rad)."""
    parts = [float(v) for v in text.replace(",", " ").split()]
    if len(parts) != 3:
        raise ValueError("box pose: type 'x, y, theta_deg'")
    return BoxPose2D(parts[0], parts[1], math.radians(parts[2]))


class TeleopUI:
    def __init__(
        self,
        server,  # noqa: ANN001 - viser.ViserServer
        session: TeleopSession,
        save: SaveFn,
        dataset_name: str = "teleop",
        camera_names: tuple[str, ...] = (),
        estop: Callable[[], None] | None = None,
    ) -> None:
        self.server, self.session, self.save = server, session, save
        gui, scene = server.gui, server.scene
        self.deadman = self.estop = None
        if session.config.deadman_s is not None or estop is not None:
            with gui.add_folder("Enable"):
                if session.config.deadman_s is not None:
                    self.deadman = gui.add_button("Hold to move (dead-man)", color="green")
                    self.deadman.on_hold(lambda _: session.enable(), callback_hz=DEADMAN_HZ)
                    self.enable_md = gui.add_markdown("**released**: the arms hold")
                if estop is not None:
                    self.estop = gui.add_button("E-STOP", color="red")
                    self.estop.on_click(lambda _: estop())
        self.gizmos, self.markers, self.sliders, self.grips = [], [], [], []
        for a, name in enumerate(ARM_NAMES):
            X = session.intent_pose(a)
            g = scene.add_transform_controls(f"/target_{name}", scale=0.15, depth_test=False,
                                             wxyz=wxyz_of(X), position=tuple(X[:3, 3]))  # fmt: skip
            self.markers.append(scene.add_icosphere(f"/target_{name}/marker", radius=0.012,
                                                    color=OK_RGB))  # fmt: skip
            g.on_update(self._on_gizmo(a))
            self.gizmos.append(g)
        with gui.add_folder("Status"):
            self.status = gui.add_markdown("**status:** starting")
            self.error = gui.add_markdown("relative transform error: —")
            self.elbows = gui.add_markdown("elbow psi: —")
        with gui.add_folder("Lock"):
            self.control = gui.add_dropdown("Control arm", ARM_NAMES, initial_value=ARM_NAMES[LEFT])
            self.lock = gui.add_checkbox("Transform lock", False)
            self.lock.on_update(self._on_lock)
        for a, name in enumerate(ARM_NAMES):
            with gui.add_folder(f"{name.capitalize()} arm"):
                psi = session.elbow(a)
                sl = gui.add_slider(f"{name} elbow psi (deg)", -180.0, 180.0, 0.5,
                                    round(math.degrees(psi), 1))  # fmt: skip
                sl.on_update(self._on_psi(a))
                gr = gui.add_checkbox(f"{name} gripper closed", False)
                gr.on_update(self._on_grip(a))
                self.sliders.append(sl)
                self.grips.append(gr)
        if session.env is not None:  # the real box is placed by hand
            with gui.add_folder("Box"):
                self.dist = gui.add_dropdown("Distribution", ("train", "eval"),
                                             initial_value="train")  # fmt: skip
                self.box_text = gui.add_text("Typed pose (x, y, deg)", "")
                gui.add_button("Reset box").on_click(lambda _: self._reset_box())
        with gui.add_folder("Record"):
            self.dataset = gui.add_text("Dataset", dataset_name)
            gui.add_button("Start recording").on_click(lambda _: self._record("start"))
            gui.add_button("Stop & save").on_click(lambda _: self._record("save"))
            gui.add_button("Discard").on_click(lambda _: self._record("discard"))
            self.rec_msg = gui.add_markdown("not recording")
        self.images = {}
        if camera_names:
            with gui.add_folder("Cameras"):
                for n in camera_names:
                    self.images[n] = gui.add_image(np.zeros((8, 8, 3), np.uint8), label=n)
        self._image_version: dict[str, int] = {}
        self._elbow_resets = list(session.elbow_resets)
        self._subordinate: int | None = None

    # ------------------------------------------------------------------ callbacks
    def _on_gizmo(self, arm: int):  # noqa: ANN202
        def cb(event) -> None:  # noqa: ANN001
            h = event.target
            self.session.set_target(arm, pose_of(h.wxyz, h.position))

        return cb

    def _on_psi(self, arm: int):  # noqa: ANN202
        def cb(event) -> None:  # noqa: ANN001
            if event.client_id is None:  # set by `refresh` (the session's elbow), not the user
                return
            self.session.set_psi(arm, math.radians(float(event.target.value)))

        return cb

    def _on_grip(self, arm: int):  # noqa: ANN202
        def cb(event) -> None:  # noqa: ANN001
            self.session.set_grip(arm, 1.0 if event.target.value else 0.0)

        return cb

    def _on_lock(self, event) -> None:  # noqa: ANN001
        self.session.set_lock(bool(event.target.value), ARM_NAMES.index(self.control.value))

    def _reset_box(self) -> None:
        try:
            text = self.box_text.value.strip()
            box = parse_box_pose(text) if text else None
            b = self.session.reset_box(self.dist.value, box=box)
            self.rec_msg.content = (
                f"box at ({b.x:.3f}, {b.y:.3f}) m, {math.degrees(b.theta):.1f} deg"
            )
        except (ValueError, RuntimeError) as err:
            self.rec_msg.content = f"**box reset refused:** {err}"

    def _record(self, what: str) -> None:
        s = self.session
        try:
            if what == "start":
                s.record_start()
                self.rec_msg.content = "recording"
            elif what == "discard":
                s.record_discard()
                self.rec_msg.content = "discarded"
            else:
                ep = s.record_stop()
                self.rec_msg.content = self.save(ep, self.dataset.value.strip() or "teleop")
        except (ValueError, RuntimeError) as err:
            self.rec_msg.content = f"**{what} failed:** {err}"

    # ------------------------------------------------------------------ state -> widgets
    def follow(self) -> None:
        """While locked, move the subordinate's gizmo to its commanded pose (scene rate)."""
        sub = self._subordinate
        if sub is not None:
            X = self.session.commanded_pose(sub)
            self.gizmos[sub].position = tuple(X[:3, 3])
            self.gizmos[sub].wxyz = wxyz_of(X)

    def refresh(self, images: dict[str, tuple[int, np.ndarray]] | None = None) -> None:
        s = self.session
        st = s.status()
        self.status.content = f"**status:** {st.text} · {'locked' if st.locked else 'unlocked'}"
        if self.deadman is not None:
            self.enable_md.content = (
                "**enabled**" if st.enabled else "**released**: the arms hold"
            ) if not st.halted else f"**halted:** {st.halted}"  # fmt: skip
        self.error.content = (f"relative transform error: {st.lock_error[0] * 1e3:.6f} mm, "
                              f"{math.degrees(st.lock_error[1]):.6f} deg")  # fmt: skip
        if self.lock.value and not s.lock_requested:  # the session refused the lock
            self.lock.value = False
        sub = 1 - st.control_arm if st.locked else None
        if sub != self._subordinate:  # lock changed: enable / disable the subordinate's gizmo
            for a, g in enumerate(self.gizmos):
                frozen = a == sub
                g.disable_axes = g.disable_sliders = g.disable_rotations = frozen
            self.control.disabled = st.locked
            self._subordinate = sub
            if sub is None:  # after unlock the old subordinate keeps its pose
                for a, g in enumerate(self.gizmos):
                    X = s.intent_pose(a)
                    g.position, g.wxyz = tuple(X[:3, 3]), wxyz_of(X)
        psis = (s.commanded_psi(a) for a in range(len(ARM_NAMES)))
        self.elbows.content = "elbow psi (commanded): " + ", ".join(
            f"{name} {_deg(v):.1f} deg" if math.isfinite(v) else f"{name} undefined (straight)"
            for name, v in zip(ARM_NAMES, psis, strict=True)
        )
        for a, sl in enumerate(self.sliders):  # the session dropped an elbow request: show
            if s.elbow_resets[a] != self._elbow_resets[a]:  # the elbow the arm holds
                self._elbow_resets[a] = s.elbow_resets[a]
                sl.value = _deg(s.intent().psi[a])
        self.follow()
        for a, m in enumerate(self.markers):
            m.color = FOLLOW_RGB if a == sub else (OK_RGB if st.arms[a] == "ok" else HELD_RGB)
        if st.recording:
            self.rec_msg.content = f"recording: {st.samples} samples"
        for name, (version, rgb) in (images or {}).items():
            if name in self.images and self._image_version.get(name) != version:
                self.images[name].image = rgb
                self._image_version[name] = version
