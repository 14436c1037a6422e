"""Ornstein-Uhlenbeck perturbation of demonstrations (the study's dataset-quality axis).

Noise model: dZ = -alpha Z dt + eta dW, Z_0 = 0, sampled by Euler-Maruyama at the teleop rate
(dt = 1 / teleop_hz = 0.01 s, time in seconds), independently for position (3, metres) and
orientation (3, rotation vector in radians, applied in the world frame: R' = exp(Z_rot) R).
Z evolves only during transport (while the source episode's lock was engaged) and is frozen
after it, so the command does not jump when the grippers let go.

Smoothing (`smoothing_s` = tau > 0): the sampled path then goes through a critically damped
low-pass (two first-order stages of time constant tau / 2, `smooth_path`) before it reaches the
commands. The SDE's own sample paths are rough, and sampled at 100 Hz they jerk the commanded
pose by eta sqrt(dt) every tick; a 9 N grip on compliant wrists loses the box to that jitter
long before the drift matters (docs/WORLD.md, "What drops a perturbed grasp"). The filter keeps
the drift (time scales well above tau), which is the constraint violation the study varies, and
removes the jitter, which no teleoperator's hand produces. tau = 0 is the unfiltered process.
The filtered path settles onto the frozen value within a few tau after transport instead of
stopping at once.

Which arm: `arm="both"` (the default) gives each arm its own independent process; "left" or
"right" perturbs that arm only. The lock is off for a perturbed arm: its joints follow the
noisy pose through the analytic IK (nearest branch, same psi as the source), so the grippers'
relative pose drifts by the noise — the constraint violation the study measures.

Replay: the source episode's teleop-rate joint commands `q_cmd`, perturbed, are replayed as a
joint-command source through the episode loop (worker.episode) from the same reset; a tick
whose noise is exactly zero keeps its recorded command bit for bit, so eta = 0 reproduces the
source episode exactly. Only successful
regenerations (outcome I) are kept; a failed one is retried with a new noise draw, up to
`max_retries` times, then dropped and reported.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from control.vocab import ARM_NAMES, LEFT, RIGHT, TELEOP_PREFIX
from worker.episode.commander import ARM_SLICE, Commander
from worker.episode.loop import EpisodeLoop
from worker.episode.recorder import Recorder
from worker.episode.robot import SimRobot
from worker.episode.sources import JointCommandSource
from worker.robot.geometry import so3_exp
from worker.robot.kinematics import fk_world_batch
from worker.robot.sew import psi as sew_psi
from worker.sim.env import BimanualBoxEnv
from worker.sim.scene import BoxPose2D


def ou_path(n: int, dt: float, alpha: float, eta: float, active: np.ndarray, rng) -> np.ndarray:
    """(n, 6) Euler-Maruyama OU samples; Z advances only where `active` (n,) is True and is
    held elsewhere (Z_0 = 0). Z_{k+1} = Z_k - alpha Z_k dt + eta sqrt(dt) xi_k."""
    Z = np.zeros((n, 6))
    z = np.zeros(6)
    if eta == 0.0:
        return Z
    xi = rng.standard_normal((n, 6))
    sq = np.sqrt(dt)
    for k in range(n):
        if active[k]:
            z = z - alpha * z * dt + eta * sq * xi[k]
        Z[k] = z
    return Z


def smooth_path(Z: np.ndarray, dt: float, tau: float) -> np.ndarray:
    """(n, d) Z through two cascaded first-order low-passes of time constant tau / 2 each (a
    critically damped second-order filter with unit gain at DC; each stage is the exact
    discretization of its lag for an input held over a tick). It starts at rest, so a path
    that is zero up to k stays exactly zero up to k."""
    Z = np.asarray(Z, dtype=float)
    if tau <= 0.0:
        return Z.copy()
    a = -np.expm1(-dt / (tau / 2.0))
    out = np.empty_like(Z)
    y1 = np.zeros(Z.shape[1:])
    y2 = np.zeros(Z.shape[1:])
    for k in range(len(Z)):
        y1 = y1 + a * (Z[k] - y1)
        y2 = y2 + a * (y1 - y2)
        out[k] = y2
    return out


@dataclass
class PerturbedCommands:
    q_cmd: np.ndarray  # (N, 14) joint commands to replay
    Z: np.ndarray  # (N, 2, 6) the noise per arm (zero for an unperturbed arm)
    ik_failures: int


def perturb_commands(
    q_cmd: np.ndarray,
    transport: np.ndarray,
    arms: tuple[int, ...],
    eta: float,
    alpha: float,
    dt: float,
    rng: np.random.Generator,
    smoothing_s: float = 0.0,
) -> PerturbedCommands:
    """Noisy joint commands: FK of the recorded command, plus OU noise (low-passed with time
    constant `smoothing_s` when it is positive), back through IK."""
    q_cmd = np.asarray(q_cmd, dtype=float)
    n = len(q_cmd)
    Z = np.zeros((n, 2, 6))
    for a in arms:
        Z[:, a] = smooth_path(ou_path(n, dt, alpha, eta, transport, rng), dt, smoothing_s)
    out = q_cmd.copy()
    failures = 0
    if not np.any(Z):
        return PerturbedCommands(out, Z, 0)
    X_W = fk_world_batch(q_cmd)  # (left (n,4,4), right (n,4,4))
    cmd = Commander(q_cmd[0], dt)  # its per-arm IK, for the noisy targets
    for a in arms:
        sl = ARM_SLICE[a]
        q_prev = q_cmd[0, sl].copy()
        for k in range(n):
            z = Z[k, a]
            if not np.any(z):
                out[k, sl] = q_cmd[k, sl]
                q_prev = out[k, sl]
                continue
            X = X_W[a][k].copy()
            X[:3, :3] = so3_exp(z[3:]) @ X[:3, :3]
            X[:3, 3] = X[:3, 3] + z[:3]
            st, q = cmd.solve_arm(a, X, sew_psi(q_cmd[k, sl]), q_prev)
            if st:
                failures += 1
                out[k, sl] = q_prev
            else:
                out[k, sl] = q
            q_prev = out[k, sl]
    return PerturbedCommands(out, Z, failures)


def replay_commands(
    env: BimanualBoxEnv,
    box_start: BoxPose2D,
    q_cmd: np.ndarray,
    grip: np.ndarray,
    teleop_hz: float,
    policy_hz: float,
    images: bool,
) -> tuple[dict[str, np.ndarray], dict]:
    """Drive the env with joint + gripper commands from a fresh reset through the episode loop;
    (policy-rate data without the teleop_* channels, outcome)."""
    env.reset(box=box_start)
    robot = SimRobot(env)
    tick_s = 1.0 / teleop_hz
    loop = EpisodeLoop(robot, Commander(robot.command, tick_s), tick_s)
    loop.start_recording(Recorder(robot, policy_hz, teleop_hz, images))
    loop.run(JointCommandSource(q_cmd, grip))
    ep = loop.stop_recording().episode()
    return ep.data, ep.attrs["outcome"]


ARMS = {ARM_NAMES[LEFT]: (LEFT,), ARM_NAMES[RIGHT]: (RIGHT,), "both": (LEFT, RIGHT)}


def regenerate(
    env: BimanualBoxEnv,
    source_data: dict[str, np.ndarray],
    stream: dict[str, np.ndarray],
    attrs: dict[str, Any],
    eta: float,
    alpha: float,
    arm: str,
    rng: np.random.Generator,
    images: bool,
    smoothing_s: float = 0.0,
) -> tuple[dict[str, np.ndarray], dict[str, np.ndarray], dict[str, Any]]:
    """One perturbed regeneration of a source episode: (data, stream, attrs)."""
    teleop_hz = float(attrs.get("teleop_hz", 100.0))
    policy_hz = float(attrs.get("policy_hz", 10.0))
    transport = np.asarray(stream["lock"], dtype=bool)
    pert = perturb_commands(
        stream["q_cmd"], transport, ARMS[arm], eta, alpha, 1.0 / teleop_hz, rng, smoothing_s
    )
    box = BoxPose2D(**attrs["box_start"])
    data, outcome = replay_commands(
        env, box, pert.q_cmd, stream["grip"], teleop_hz, policy_hz, images
    )
    # The teleop_* channels keep the source's timing; transport stays marked by teleop_lock.
    for key, value in source_data.items():
        if key.startswith(TELEOP_PREFIX):
            data[key] = value
    new_stream = {**stream, "q_cmd": pert.q_cmd, "ou_Z": pert.Z.reshape(len(pert.Z), 12)}
    perturbation = {"eta": eta, "alpha": alpha, "arm": arm, "dt": 1.0 / teleop_hz,
                     "ik_failures": pert.ik_failures}  # fmt: skip
    if smoothing_s > 0.0:  # absent: the unfiltered process (episodes recorded before the option)
        perturbation["smoothing_s"] = smoothing_s
    new_attrs = {**attrs, "outcome": outcome, "perturbation": perturbation}
    return data, new_stream, new_attrs
