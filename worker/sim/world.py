"""`make_env(world)`: the one place a `WorldConfig` becomes a PyBullet environment."""

from __future__ import annotations

from control.world import WorldConfig
from worker.sim.cameras import CameraConfig
from worker.sim.env import BimanualBoxEnv, EnvConfig
from worker.sim.gripper import GripperSpec
from worker.sim.scene import SceneConfig


def env_config(world: WorldConfig, images: bool = True) -> EnvConfig:
    """The env settings of `world`; `images=False` drops the cameras (state-only rollouts)."""
    ph, g = world.physics, world.gripper
    scene = SceneConfig(
        physics_hz=ph.physics_hz,
        solver_iterations=ph.solver_iterations,
        position_gain=ph.position_gain,
        velocity_gain=ph.velocity_gain,
        gripper=GripperSpec(
            finger_force=g.finger_force_n,
            finger_velocity=g.finger_velocity,
            pad_friction=g.pad_friction,
            mount_stiffness=g.mount_stiffness,
            mount_damping=g.mount_damping,
            pad_stiffness=g.pad_stiffness,
            pad_damping=g.pad_damping,
        ),
        visual=ph.visual,
    )
    cams = world.cameras if images else None
    cameras = (
        None
        if cams is None
        else CameraConfig(width=cams.width, height=cams.height, names=tuple(cams.names))
    )
    return EnvConfig(
        scene=scene,
        cameras=cameras,
        state=world.state,
        control_hz=world.rates.policy_hz,
        monitor_every=world.rates.monitor_every,
    )


def make_env(world: WorldConfig, images: bool = True) -> BimanualBoxEnv:
    return BimanualBoxEnv(env_config(world, images))
