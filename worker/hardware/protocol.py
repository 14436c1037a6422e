"""The wire protocol of drake-iiwa-driver and drake-schunk-driver (docs/specs/drake_lcm.md).

Constants and message builders shared by the connector (`LcmRobot`) and the simulated driver
(`fake_driver`), so that both sides read one statement of the protocol. Numbers are Drake's:
kuka_driver.cc (5 ms cycle, 200 warm-up statuses with utime -1, 0.25 s start guard, joint
limits minus 1 degree) and schunk_driver.cc (50 ms loop, unsigned force, mm of separation).
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field

import numpy as np

from worker.hardware.lcmtypes.drake import (
    lcmt_iiwa_command,
    lcmt_iiwa_status,
    lcmt_iiwa_status_telemetry,
    lcmt_schunk_wsg_command,
    lcmt_schunk_wsg_status,
)
from worker.robot import model

N_JOINTS = model.N_JOINTS  # Drake's HardwareStation reads 7-joint messages only
IIWA_PERIOD = 0.005  # s, drake-iiwa-driver's --time_step (FRI cycle)
WSG_PERIOD = 0.05  # s, drake-schunk-driver's usleep(50000) loop
START_GUARD = 0.25  # s, --start_command_guard: a command this soon after the first status aborts
WARMUP_STATUSES = 200  # TimeSyncFilter(200): statuses published with utime -1
NO_TIME = -1  # utime of a warm-up status, and of a command the driver must ignore

# kuka_driver.cc: +/- limits in degrees, and the 1 degree margin it clamps commands to.
JOINT_LIMITS_DEG = (170.0, 120.0, 170.0, 120.0, 170.0, 120.0, 175.0)
LIMIT_MARGIN_DEG = 1.0
Q_DRIVER_MAX = np.deg2rad(np.asarray(JOINT_LIMITS_DEG) - LIMIT_MARGIN_DEG)
# Drake's get_iiwa_max_joint_velocities for the iiwa 14: the datasheet values of model.V_MAX.
V_MAX = np.asarray(model.V_MAX, dtype=float)
# kuka_driver.cc stops the arm on external torque above 60 N m times these per-joint factors.
EXT_TORQUE_LIMIT = 60.0 * np.asarray([1.0, 1.0, 1.0, 0.5, 0.2, 0.2, 0.1])

# WSG 50: 110 mm stroke (the sim's fingers open 2 x 55 mm), grip force range, Drake's default.
WSG_STROKE_MM = 110.0
WSG_FORCE_MAX_N = 80.0
WSG_FORCE_DEFAULT_N = 40.0

for _a in (Q_DRIVER_MAX, V_MAX, EXT_TORQUE_LIMIT):
    _a.setflags(write=False)

SUFFIXES = ("_LEFT", "_RIGHT")  # one bus suffix per arm, Drake style, indexed by LEFT / RIGHT


# Drake's channel names (kuka_driver.cc, schunk_driver.cc), each suffixed per arm.
BASE_CHANNELS = {
    "iiwa_command": "IIWA_COMMAND",
    "iiwa_status": "IIWA_STATUS",
    "iiwa_telemetry": "IIWA_STATUS_TELEMETRY",
    "wsg_command": "SCHUNK_WSG_COMMAND",
    "wsg_status": "SCHUNK_WSG_STATUS",
}


@dataclass(frozen=True)
class Channels:
    """The channels of one arm and its gripper: Drake's names with the arm's suffix."""

    suffix: str
    iiwa_command: str = field(init=False)
    iiwa_status: str = field(init=False)
    iiwa_telemetry: str = field(init=False)
    wsg_command: str = field(init=False)
    wsg_status: str = field(init=False)

    def __post_init__(self) -> None:
        for name, base in BASE_CHANNELS.items():
            object.__setattr__(self, name, base + self.suffix)


def channels(suffixes: tuple[str, str] = SUFFIXES) -> tuple[Channels, Channels]:
    left, right = suffixes
    if left == right:
        raise ValueError(f"the two arms need different channel suffixes, got {left!r} twice")
    return Channels(left), Channels(right)


def now_utime() -> int:
    """Host microseconds since the epoch, the drivers' clock."""
    return time.time_ns() // 1000


def clamp_to_driver_limits(q: np.ndarray) -> np.ndarray:
    """kuka_driver.cc's ApplyJointLimits: +/-(limit - 1 degree), per joint."""
    return np.clip(q, -Q_DRIVER_MAX, Q_DRIVER_MAX)


def grip_to_mm(grip: float) -> float:
    """Gripper command in [0, 1] (0 open, 1 closed) -> WSG finger separation (mm)."""
    return WSG_STROKE_MM * (1.0 - min(1.0, max(0.0, float(grip))))


def mm_to_grip(width_mm: float) -> float:
    return min(1.0, max(0.0, 1.0 - float(width_mm) / WSG_STROKE_MM))


def iiwa_command(utime: int, q: np.ndarray) -> lcmt_iiwa_command:
    """A position-mode command (num_torques = 0), 80 bytes on the wire with 7 joints."""
    msg = lcmt_iiwa_command()
    msg.utime = int(utime)
    msg.num_joints = len(q)
    msg.joint_position = [float(v) for v in q]
    msg.num_torques = 0
    msg.joint_torque = []
    return msg


def iiwa_status(
    utime: int,
    q: np.ndarray,
    v: np.ndarray,
    q_commanded: np.ndarray,
    tau_measured: np.ndarray,
    tau_external: np.ndarray | None = None,
) -> lcmt_iiwa_status:
    n = len(q)
    msg = lcmt_iiwa_status()
    msg.utime = int(utime)
    msg.num_joints = n
    msg.joint_position_measured = [float(x) for x in q]
    msg.joint_velocity_estimated = [float(x) for x in v]
    msg.joint_position_commanded = [float(x) for x in q_commanded]
    msg.joint_position_ipo = [float(x) for x in q_commanded]
    msg.joint_torque_measured = [float(x) for x in tau_measured]
    msg.joint_torque_commanded = [float(x) for x in tau_measured]
    ext = np.zeros(n) if tau_external is None else tau_external
    msg.joint_torque_external = [float(x) for x in ext]
    return msg


def iiwa_telemetry(host_utime: int, iiwa_utime: int) -> lcmt_iiwa_status_telemetry:
    msg = lcmt_iiwa_status_telemetry()
    msg.host_utime = int(host_utime)
    msg.iiwa_utime = int(iiwa_utime)
    msg.estimated_diff = int(host_utime - iiwa_utime)
    return msg


def wsg_command(utime: int, width_mm: float, force_n: float) -> lcmt_schunk_wsg_command:
    msg = lcmt_schunk_wsg_command()
    msg.utime = int(utime)
    msg.target_position_mm = float(width_mm)
    msg.force = float(force_n)
    return msg


def wsg_status(utime: int, width_mm: float, force_n: float, speed: float) -> lcmt_schunk_wsg_status:
    msg = lcmt_schunk_wsg_status()
    msg.utime = int(utime)
    msg.actual_position_mm = float(width_mm)
    msg.actual_force = float(force_n)
    msg.actual_speed_mm_per_s = float(speed)
    return msg


def all_finite(values: object) -> bool:
    return all(math.isfinite(v) for v in values)  # type: ignore[attr-defined]
