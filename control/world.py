"""The simulated world an episode runs in, as one frozen, versioned value.

A `WorldConfig` (scene physics, grippers, cameras, rates) is stored on every dataset, policy
and evaluation run, so that a policy is evaluated in the world its data was recorded in by
reading one column, never by walking parent datasets. Forms and the CLI pick a named world
(`WORLDS`) and may set fields on top of it (`resolve_world`). The worker turns it into an
environment with `worker.sim.world.make_env`; this module imports no simulator.
"""

from __future__ import annotations

from typing import Any, Literal

from pydantic import BaseModel, ConfigDict, Field, ValidationError

from control.vocab import CAMERA_NAMES

WORLD_VERSION = 1


class _Frozen(BaseModel):
    model_config = ConfigDict(frozen=True, extra="forbid")


class GripperWorld(_Frozen):
    """Finger drive and pads of both WSG-like grippers (worker/sim/gripper.py builds them)."""

    finger_force_n: float = Field(default=9.0, ge=5.0, le=50.0, description="per finger, N")
    finger_velocity: float = Field(default=0.1, gt=0.0, le=1.0, description="m/s")
    pad_friction: float = Field(default=1.0, gt=0.0, le=5.0, description="times the box's")
    # Grasp-model candidates (docs/WORLD.md); None keeps today's rigid model bit-identical.
    mount_stiffness: float | None = Field(
        default=None, ge=10.0, le=1e5, description="N/m, wrist spring along the box axis"
    )
    mount_damping: float = Field(default=30.0, ge=0.0, le=1e4, description="N s/m")
    pad_stiffness: float | None = Field(
        default=None, ge=100.0, le=1e8, description="N/m, soft finger-pad contacts"
    )
    pad_damping: float = Field(default=100.0, ge=0.0, le=1e6, description="N s/m (soft pads)")


class PhysicsWorld(_Frozen):
    """PyBullet settings of the scene."""

    physics_hz: int = Field(default=240, ge=60, le=2000)
    solver_iterations: int = Field(default=60, ge=1, le=1000)
    position_gain: float = Field(default=0.3, gt=0.0, le=1.0)
    velocity_gain: float = Field(default=1.0, gt=0.0, le=10.0)
    visual: Literal["primitive", "mesh"] = "primitive"


class CameraWorld(_Frozen):
    """RGB cameras rendered into observations (all at one resolution)."""

    names: tuple[str, ...] = CAMERA_NAMES
    width: int = Field(default=96, ge=16, le=512)
    height: int = Field(default=96, ge=16, le=512)

    def model_post_init(self, _context: Any) -> None:
        unknown = set(self.names) - set(CAMERA_NAMES)
        if unknown or not self.names:
            raise ValueError(f"cameras.names: choose from {list(CAMERA_NAMES)}")


class RatesWorld(_Frozen):
    """Clocks: policy knots (observations/actions), operator ticks, outcome-monitor samples."""

    policy_hz: float = Field(default=10.0, gt=0.0, le=100.0)
    teleop_hz: float = Field(default=100.0, gt=0.0, le=1000.0)
    monitor_every: int = Field(default=4, ge=1, le=100, description="physics steps per sample")


class WorldConfig(_Frozen):
    """Everything about the simulated world that an episode's numbers depend on."""

    version: Literal[1] = WORLD_VERSION
    name: str = Field(default="tight-9N", max_length=80)
    physics: PhysicsWorld = PhysicsWorld()
    gripper: GripperWorld = GripperWorld()
    cameras: CameraWorld | None = None  # None: no images in observations
    state: bool = True  # observations carry the box pose (privileged state)
    rates: RatesWorld = RatesWorld()

    @property
    def grip_force_n(self) -> float:
        return self.gripper.finger_force_n

    @property
    def obs_mode(self) -> Literal["state", "image"]:
        return "image" if self.cameras is not None else "state"

    def label(self) -> str:
        """One line for pages and logs: name, force, observation mode."""
        cams = "" if self.cameras is None else f", {len(self.cameras.names)} cams "
        cams += "" if self.cameras is None else f"{self.cameras.width}px"
        return f"{self.name} ({self.grip_force_n:g} N{cams})"

    def with_cameras(self, cameras: CameraWorld | None) -> WorldConfig:
        return self.model_copy(update={"cameras": cameras})


WORLDS: dict[str, WorldConfig] = {
    # 9 N per finger: a 2 cm / 5 deg offset drops the box, so do slow drifts above ~0.5 cm.
    "tight-9N": WorldConfig(name="tight-9N"),
    # 16 N per finger: the study's perturbed demonstrations survive; offsets rarely drop it.
    "firm-16N": WorldConfig(name="firm-16N", gripper=GripperWorld(finger_force_n=16.0)),
    # 9 N fingers on wrists that give along the box axis (300 N/m each, docs/WORLD.md): the
    # springs turn a stretch into tension k/2 d, so failures grow with the offset (issue 14).
    "compliant-9N": WorldConfig(name="compliant-9N", gripper=GripperWorld(mount_stiffness=300.0)),
}
DEFAULT_WORLD = "tight-9N"
WorldName = Literal["tight-9N", "firm-16N", "compliant-9N"]


def _same_physics(a: WorldConfig, b: WorldConfig) -> bool:
    """Equal but for name and cameras (cameras choose what is observed, not the physics)."""
    strip = {"name": "", "cameras": None}
    return a.model_copy(update=strip) == b.model_copy(update=strip)


def set_fields(world: WorldConfig, fields: dict[str, Any] | None = None) -> WorldConfig:
    """`world` with `fields` set on top (nested dicts, or dotted keys such as
    `{"gripper.finger_force_n": 12}`); the name gains a `*` when the physics changed.
    Raises ValueError naming the bad key."""
    data = world.model_dump()
    for key, value in (fields or {}).items():
        *path, leaf = key.split(".")
        node = data
        for part in path:
            if part == "cameras" and node.get(part) is None:
                node[part] = CameraWorld().model_dump()
            if not isinstance(node.get(part), dict):
                raise ValueError(f"world.{key}: no such field")
            node = node[part]
        node[leaf] = value
    try:
        out = WorldConfig.model_validate(data)
    except ValidationError as err:
        first = err.errors()[0]
        loc = ".".join(str(p) for p in first["loc"])
        raise ValueError(f"world.{loc}: {first['msg']}") from None
    name = world.name if _same_physics(out, world) else world.name.rstrip("*") + "*"
    return out.model_copy(update={"name": name})


def resolve_world(name: str = DEFAULT_WORLD, fields: dict[str, Any] | None = None) -> WorldConfig:
    """The named world with `fields` set on top (see `set_fields`)."""
    if name not in WORLDS:
        raise ValueError(f"world: unknown world {name!r}; choose from {sorted(WORLDS)}")
    return set_fields(WORLDS[name], fields)
