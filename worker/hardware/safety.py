"""The connector's safety checks, as plain functions and one status monitor per device.

Position mode never times a command out on the driver's side (kuka_driver.cc), so everything
that stops a runaway is here: the per-cycle step limit (iiwa 14 velocity limits), the joint
limits, the target-jump guard, and the freshness of every device's status (the watchdog).
"""

from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass

import numpy as np

from worker.hardware import protocol as proto


class HardwareError(RuntimeError):
    """Base of the connector's refusals."""


class ConnectError(HardwareError):
    """The drivers did not become ready (no valid status, or the start guard not over)."""


class StartPoseError(HardwareError):
    """The measured pose is too far from the episode's start to begin."""


class TargetJumpError(HardwareError):
    """A target differs from the previous one by more than the jump threshold."""


class EStopped(HardwareError):
    """The robot is in e-stop: it holds and refuses commands until reset."""


def limit_step(q_last: np.ndarray, q_target: np.ndarray, step_max: np.ndarray) -> np.ndarray:
    """Move from `q_last` toward `q_target` by at most `step_max` per joint, scaling the whole
    step uniformly so that the direction (and with it the arms' coordination) is kept."""
    delta = q_target - q_last
    over = np.max(np.abs(delta) / step_max)
    if over <= 1.0:
        return q_target.copy()
    return q_last + delta / over


def clamp_joints(q: np.ndarray) -> np.ndarray:
    """Inside the driver's clamp (limits minus 1 degree), so the driver never alters a command."""
    bound = np.tile(proto.Q_DRIVER_MAX, len(q) // proto.N_JOINTS)
    return np.clip(q, -bound, bound)


def check_jump(q_prev: np.ndarray, q_new: np.ndarray, max_jump: float) -> None:
    jump = np.abs(q_new - q_prev)
    j = int(np.argmax(jump))
    if not jump[j] <= max_jump:  # also refuses NaN
        raise TargetJumpError(
            f"target jump of {jump[j]:.3f} rad on joint {j} exceeds {max_jump:.3f} rad"
        )


def check_start(q_measured: np.ndarray, q_start: np.ndarray, tolerance: float) -> None:
    dev = np.abs(np.asarray(q_start, dtype=float) - q_measured)
    j = int(np.argmax(dev))
    if not dev[j] <= tolerance:
        arm = "left" if j < proto.N_JOINTS else "right"
        raise StartPoseError(
            f"measured pose is {dev[j]:.3f} rad from the episode start on the {arm} arm's "
            f"joint {j % proto.N_JOINTS + 1} (tolerance {tolerance:.3f} rad): move it there first"
        )


@dataclass(frozen=True)
class Sample:
    """The newest valid status of one device: arm joints, or the gripper's width in q[0]."""

    utime: int
    t_recv: float  # monotonic
    q: np.ndarray
    extra: tuple[float, ...] = ()


class StatusMonitor:
    """Freshness of one device's status stream.

    A status counts when its utime is valid (not the warm-up -1) and newer than the last one,
    so a frozen driver repeating itself goes stale like a silent one. Non-finite content is a
    fault at once. `max_latency` bounds arrival time minus utime (the drivers stamp host time),
    which catches a delayed stream; set it to None when the clocks are not synchronised.
    """

    def __init__(self, name: str, timeout: float, max_latency: float | None) -> None:
        self.name = name
        self.timeout = timeout
        self.max_latency = max_latency
        self.first_recv: float | None = None
        self.sample: Sample | None = None
        self.invalid: str | None = None
        self.received = 0
        self.warmup = 0
        self.repeated = 0
        self.latency = 0.0  # s, arrival minus utime of the newest valid status
        self._times: deque[float] = deque(maxlen=64)

    def receive(self, sample: Sample, finite: bool) -> str | None:
        """Record one status; returns a fault reason when its content is unusable."""
        if self.first_recv is None:
            self.first_recv = sample.t_recv
        self.received += 1
        if sample.utime == proto.NO_TIME:
            self.warmup += 1
            return None
        if not finite:
            self.invalid = f"{self.name}: non-finite values in its status"
            return self.invalid
        if self.sample is not None and sample.utime <= self.sample.utime:
            self.repeated += 1  # frozen or reordered: does not refresh the watchdog
            return None
        self.sample = sample
        self._times.append(sample.t_recv)
        self.latency = (proto.now_utime() - sample.utime) * 1e-6
        return None

    def ready(self, now: float, guard: float) -> bool:
        """Valid status seen, and at least `guard` s since the first status of any kind."""
        return (
            self.sample is not None
            and self.first_recv is not None
            and (now - self.first_recv >= guard)
        )

    def fault(self, now: float) -> str | None:
        if self.invalid is not None:
            return self.invalid
        if self.sample is None:
            return f"{self.name}: no valid status"
        age = now - self.sample.t_recv
        if age > self.timeout:
            return f"{self.name}: no new status for {age * 1e3:.0f} ms"
        if self.max_latency is not None and self.latency > self.max_latency:
            return f"{self.name}: status arrived {self.latency * 1e3:.0f} ms after its stamp"
        return None

    def rate_hz(self) -> float:
        t = self._times
        if len(t) < 2 or t[-1] <= t[0]:
            return math.nan
        return (len(t) - 1) / (t[-1] - t[0])

    def state(self, now: float) -> dict:
        s = self.sample
        return {
            "name": self.name,
            "received": self.received,
            "warmup": self.warmup,
            "repeated": self.repeated,
            "rate_hz": self.rate_hz(),
            "age_ms": None if s is None else (now - s.t_recv) * 1e3,
            "t_recv": None if s is None else s.t_recv,  # CLOCK_MONOTONIC, host-wide
            "utime": None if s is None else s.utime,
            "latency_ms": self.latency * 1e3,
            "invalid": self.invalid,
        }
