"""Ornstein-Uhlenbeck perturbation of demonstrations (the study's dataset-quality axis).

Noise model: dZ = -alpha Z dt + eta dW, Z_0 = 0, sampled by Euler-Maruyama at the teleop rate
(dt = 1 / teleop_hz = 0.01 s, time in seconds), independently for position (3, metres) and
orientation (3, rotation vector in radians, applied in the world frame: R' = exp(Z_rot) R).
Z evolves only during transport (while the source episode's lock was engaged) and is frozen
after it, so the command does not jump when the grippers let go.

Which arm: `arm="both"` (the default) gives each arm its own independent process; "left" or
"right" perturbs that arm only. The lock is off for a perturbed arm: its joints follow the
noisy pose through the analytic IK (nearest branch, same psi as the source), so the grippers'
relative pose drifts by the noise — the constraint violation the study measures.

Replay: the source episode's teleop-rate joint commands `q_cmd` are replayed through the
simulation from the same reset; a tick whose noise is exactly zero keeps its recorded
command bit for bit, so eta = 0 reproduces the source episode exactly. Only successful
regenerations (outcome I) are kept; a failed one is retried with a new noise draw, up to
`max_retries` times, then dropped and reported.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from worker.robot import model
from worker.robot.geometry import inverse, so3_exp
from worker.robot.ik import SewIK
from worker.robot.kinematics import fk_world_batch
from worker.robot.sew import psi as sew_psi

MAX_STEP = 0.3  # rad per teleop tick, as in the demonstrator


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
) -> PerturbedCommands:
    """Noisy joint commands: FK of the recorded command, plus OU noise, back through IK."""
    q_cmd = np.asarray(q_cmd, dtype=float)
    n = len(q_cmd)
    Z = np.zeros((n, 2, 6))
    for a in arms:
        Z[:, a] = ou_path(n, dt, alpha, eta, transport, rng)
    out = q_cmd.copy()
    failures = 0
    if not np.any(Z):
        return PerturbedCommands(out, Z, 0)
    X_W = fk_world_batch(q_cmd)  # (left (n,4,4), right (n,4,4))
    ik = (SewIK(), SewIK())
    for a in arms:
        sl = slice(7 * a, 7 * a + 7)
        X_BW = inverse(model.X_WB[a])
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
            r = ik[a].ik_nearest(X_BW @ X, sew_psi(q_cmd[k, sl]), q_prev, MAX_STEP)
            if r.ok:
                out[k, sl] = r.q
            else:
                failures += 1
                out[k, sl] = q_prev
            q_prev = out[k, sl]
    return PerturbedCommands(out, Z, failures)


def replay_commands(env, box_start, q_cmd, grip, teleop_dt, policy_hz, images):  # noqa: ANN001
    """Drive the env with recorded joint + gripper commands from a fresh reset; record at the
    policy rate with the demonstrator's convention (obs o_k at t_k; action a_k = command in
    force at t_{k+1})."""
    env.reset(box=box_start)
    obs: dict[str, list] = {}
    actions: list[np.ndarray] = []
    next_t = env.time
    dt = 1.0 / policy_hz
    for k in range(len(q_cmd)):
        if env.time >= next_t - 1e-9:
            if obs:
                actions.append(env.command)
            for key, v in env.observe(images=images).items():
                obs.setdefault(key, []).append(v)
            next_t += dt
        env.apply(np.concatenate([q_cmd[k], grip[k]]), teleop_dt)
    if len(actions) < len(obs["joints"]):
        actions.append(env.command)
    data = {k: np.asarray(v) for k, v in obs.items()}
    data["actions"] = np.asarray(actions)
    return data, env.verdict()


ARMS = {"left": (model.LEFT,), "right": (model.RIGHT,), "both": (model.LEFT, model.RIGHT)}


def regenerate(
    env,  # noqa: ANN001 - BimanualBoxEnv
    source_data: dict[str, np.ndarray],
    stream: dict[str, np.ndarray],
    attrs: dict[str, Any],
    eta: float,
    alpha: float,
    arm: str,
    rng: np.random.Generator,
    images: bool,
) -> tuple[dict[str, np.ndarray], dict[str, np.ndarray], dict[str, Any]]:
    """One perturbed regeneration of a source episode: (data, stream, attrs)."""
    from worker.sim.scene import BoxPose2D

    teleop_hz = float(attrs.get("teleop_hz", 100.0))
    policy_hz = float(attrs.get("policy_hz", 10.0))
    transport = np.asarray(stream["lock"], dtype=bool)
    pert = perturb_commands(stream["q_cmd"], transport, ARMS[arm], eta, alpha, 1.0 / teleop_hz, rng)
    box = BoxPose2D(**attrs["box_start"])
    data, verdict = replay_commands(
        env, box, pert.q_cmd, stream["grip"], 1.0 / teleop_hz, policy_hz, images
    )
    # The teleop_* channels keep the source's timing; transport stays marked by teleop_lock.
    for key, value in source_data.items():
        if key.startswith("teleop_"):
            data[key] = value
    new_stream = {**stream, "q_cmd": pert.q_cmd, "ou_Z": pert.Z.reshape(len(pert.Z), 12)}
    new_attrs = {
        **attrs,
        "outcome": verdict.to_dict(),
        "perturbation": {"eta": eta, "alpha": alpha, "arm": arm, "dt": 1.0 / teleop_hz,
                         "ik_failures": pert.ik_failures},
    }  # fmt: skip
    return data, new_stream, new_attrs
