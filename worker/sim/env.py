"""Gym-like environment over the scene: reset(seed | box pose) -> obs, apply(action) -> obs.

Action (16,): [q_left(7), q_right(7), grip_left, grip_right] (docs/INTERFACES.md): absolute
joint targets (rad) and gripper commands in [0, 1] (0 open, 1 closed). `apply` holds the new
command for `duration` seconds (default one control period) and interpolates joint and gripper
targets linearly from the previous command (first-order hold) at every physics step. Durations
need not be whole physics steps (100 Hz teleop on 240 Hz physics): a command clock keeps the
remainder, so the n-th command always ends at sum(durations) rounded to the physics grid.

Observation dict: `joints` (14,) measured, `prev_grip` (2,) the gripper command in force,
`box_pose` (7,) when `state=True`, and one (H, W, 3) uint8 image per configured camera.
Determinism: the world is rebuilt at every reset (~tens of ms), so an episode depends only on
its seed / box pose and the actions, not on earlier episodes in the same process.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Protocol

import numpy as np

from control.vocab import OBS_BOX_POSE, OBS_JOINTS, OBS_PREV_GRIP
from worker.sim import layout
from worker.sim.cameras import CameraConfig, Cameras
from worker.sim.outcome import OutcomeConfig, OutcomeMonitor, Verdict, classify
from worker.sim.scene import Q_HOME, BoxPose2D, Scene, SceneConfig


@dataclass(frozen=True)
class EnvConfig:
    scene: SceneConfig = field(default_factory=SceneConfig)
    cameras: CameraConfig | None = field(default_factory=CameraConfig)  # None: no images
    state: bool = True
    control_hz: float = 10.0
    monitor_every: int = 4  # physics steps between outcome-monitor samples (60 Hz)
    outcome: OutcomeConfig = field(default_factory=OutcomeConfig)


class StepHook(Protocol):
    """Per-physics-step access to a command's first-order hold (`BimanualBoxEnv.apply`)."""

    def target(self, q14: np.ndarray, alpha: float) -> np.ndarray:
        """The joint target to send at hold fraction alpha (return q14 to keep it)."""

    def stepped(self) -> None:
        """Called after each physics step (contact forces are those of that step)."""


def sample_box_pose(rng: np.random.Generator, distribution: str = "train") -> BoxPose2D:
    r = layout.DISTRIBUTIONS[distribution]
    return BoxPose2D(
        float(rng.uniform(*r["x"])), float(rng.uniform(*r["y"])), float(rng.uniform(*r["theta"]))
    )


class BimanualBoxEnv:
    def __init__(self, config: EnvConfig | None = None) -> None:
        self.config = config or EnvConfig()
        self.scene = Scene(self.config.scene)
        self.cameras = Cameras(self.scene, self.config.cameras) if self.config.cameras else None
        self._q_cmd = np.asarray(Q_HOME * 2, dtype=float)
        self._grip_cmd = np.zeros(2)
        self._t_cmd = 0.0
        self._steps = 0
        self.monitor = OutcomeMonitor(self.scene)
        self.box_start: BoxPose2D | None = None

    # -- episode ------------------------------------------------------------------------------
    def reset(
        self,
        seed: int | None = None,
        distribution: str = "train",
        box: BoxPose2D | None = None,
        q14: np.ndarray | None = None,
    ) -> dict[str, np.ndarray]:
        """Start an episode with the box at `box`, or sampled from `distribution` with `seed`."""
        if box is None:
            box = sample_box_pose(np.random.default_rng(seed), distribution)
        self.scene.build()
        q0 = np.asarray(Q_HOME * 2 if q14 is None else q14, dtype=float)
        self.scene.reset(box, q0)
        self.box_start = box
        self._q_cmd = q0.copy()
        self._grip_cmd = np.zeros(2)
        self._t_cmd = 0.0
        self._steps = 0
        self.monitor = OutcomeMonitor(self.scene)
        self.monitor.sample()
        return self.observe()

    def apply(
        self, action: np.ndarray, duration: float | None = None, hook: StepHook | None = None
    ) -> None:
        """Move to `action` (16,) over `duration` s with a first-order hold; no observation.

        `hook` (evaluation options) sees every physics step: it may replace the interpolated
        joint target and reads the contacts after the step; without one nothing changes."""
        a = np.asarray(action, dtype=float)
        if a.shape != (16,):
            raise ValueError(f"action must have shape (16,), got {a.shape}")
        dur = 1.0 / self.config.control_hz if duration is None else float(duration)
        q0, g0 = self._q_cmd, self._grip_cmd
        q1, g1 = a[:14], np.clip(a[14:], 0.0, 1.0)
        t0 = self._t_cmd
        self._t_cmd = t0 + dur
        dt = self.scene.dt
        n_end = round(self._t_cmd / dt)
        s = self.scene
        every = self.config.monitor_every
        while self._steps < n_end:
            t = (self._steps + 1) * dt
            alpha = min(1.0, max(0.0, (t - t0) / dur)) if dur > 0 else 1.0
            q = q0 + alpha * (q1 - q0)
            if hook is not None:
                q = hook.target(q, alpha)
            s.set_targets(q, g0 + alpha * (g1 - g0))
            s.step()
            self._steps += 1
            if hook is not None:
                hook.stepped()
            if self._steps % every == 0:
                self.monitor.sample()
        self._q_cmd, self._grip_cmd = q1.copy(), g1.copy()

    def step(self, action: np.ndarray, duration: float | None = None) -> dict[str, np.ndarray]:
        self.apply(action, duration)
        return self.observe()

    def observe(self, images: bool = True) -> dict[str, np.ndarray]:
        obs: dict[str, np.ndarray] = {
            OBS_JOINTS: self.scene.joints(),
            OBS_PREV_GRIP: self._grip_cmd.copy(),
        }
        if self.config.state:
            obs[OBS_BOX_POSE] = self.scene.box_pose()
        if images and self.cameras is not None:
            obs.update(self.cameras.render_all())
        return obs

    def verdict(self) -> Verdict:
        return classify(self.monitor.record(), self.config.outcome)

    @property
    def time(self) -> float:
        return self._steps * self.scene.dt

    @property
    def command_time(self) -> float:
        """End time of the last command (s); env.time is this rounded to the physics grid."""
        return self._t_cmd

    @property
    def command(self) -> np.ndarray:
        """The command in force (16,)."""
        return np.concatenate([self._q_cmd, self._grip_cmd])

    def close(self) -> None:
        self.scene.close()
