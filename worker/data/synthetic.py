"""Synthetic-but-realistic episodes for tests and benches before the simulator exists.

Each episode reaches from a home posture to a grasp posture that depends linearly on the box's
start pose, closes both grippers, and carries to a shelf posture, with minimum-jerk joint
profiles at 10 Hz. Keys and units follow docs/INTERFACES.md: actions (T, 16) = next joint
targets + gripper commands, joints (T, 14), prev_grip (T, 2), box_pose (T, 7) (x y z qx qy qz
qw, held at its start pose), optional cam_* (T, H, W, 3) uint8 showing the box as a square.
The future of every window is a function of its observation, so a policy can reproduce it.
"""

from __future__ import annotations

import numpy as np

from control.vocab import ACTIONS, OBS_BOX_POSE, OBS_JOINTS, OBS_PREV_GRIP

Q_HOME = np.array([0.0, 0.6, 0.0, -1.4, 0.0, 1.1, 0.0] * 2)
Q_SHELF = Q_HOME + np.array(
    [0.5, -0.2, 0.1, 0.4, 0.0, -0.3, 0.2, -0.5, -0.2, -0.1, 0.4, 0.0, -0.3, -0.2]
)
_A = np.random.default_rng(1234).normal(size=(14, 3)) * np.array([1.5, 4.0, 1.0])


def min_jerk(s: np.ndarray) -> np.ndarray:
    """10 s^3 - 15 s^4 + 6 s^5: zero velocity and acceleration at both ends."""
    s = np.clip(s, 0.0, 1.0)
    return s**3 * (10 - 15 * s + 6 * s**2)


def box_start(rng: np.random.Generator) -> np.ndarray:
    """(x, y, yaw) from the study's training distribution."""
    return np.array(
        [rng.uniform(-0.2, 0.2), rng.uniform(0.55, 0.65), rng.uniform(-np.pi / 8, np.pi / 8)]
    )


def episode(
    rng: np.random.Generator,
    n_reach: int = 30,
    n_carry: int = 30,
    cameras: tuple[str, ...] = (),
    image_hw: tuple[int, int] = (96, 96),
) -> tuple[dict[str, np.ndarray], dict]:
    """One episode's arrays and attributes."""
    x, y, yaw = box_start(rng)
    q_grasp = Q_HOME + _A @ np.array([x, y - 0.6, yaw])
    s_reach = min_jerk(np.arange(n_reach + 1) / n_reach)
    s_carry = min_jerk(np.arange(1, n_carry + 1) / n_carry)
    q = np.concatenate(
        [
            Q_HOME + s_reach[:, None] * (q_grasp - Q_HOME),
            q_grasp + s_carry[:, None] * (Q_SHELF - q_grasp),
        ]
    )  # (T + 1, 14)
    T = n_reach + n_carry
    grip = np.zeros((T + 1, 2))
    grip[n_reach:] = 1.0
    actions = np.concatenate([q[1:], grip[1:]], axis=1)
    prev_grip = np.concatenate([np.zeros((1, 2)), grip[: T - 1]], axis=0)
    quat = np.array([0.0, 0.0, np.sin(yaw / 2), np.cos(yaw / 2)])
    box_pose = np.tile(np.concatenate([[x, y, 0.05], quat]), (T, 1))
    data = {
        ACTIONS: actions.astype(np.float32),
        OBS_JOINTS: q[:T].astype(np.float32),
        OBS_PREV_GRIP: prev_grip.astype(np.float32),
        OBS_BOX_POSE: box_pose.astype(np.float32),
    }
    for i, cam in enumerate(cameras):
        data[cam] = _render(x, y, q[:T, i], image_hw)
    attrs = {
        "box_start": [float(x), float(y), float(yaw)],
        "outcome": "I",
        "lock_intervals": [[n_reach, T]],
        "synthetic": True,
    }
    return data, attrs


def _render(x: float, y: float, q_t: np.ndarray, hw: tuple[int, int]) -> np.ndarray:
    """A smooth background and a box square whose place depends on the box and one joint."""
    H, W = hw
    T = len(q_t)
    img = np.empty((T, H, W, 3), dtype=np.uint8)
    yy, xx = np.mgrid[0:H, 0:W]
    base = np.stack([xx * 255 // W, yy * 255 // H, np.full_like(xx, 90)], axis=-1)
    for t in range(T):
        frame = base.copy()
        cx = int((x + 0.3) / 0.6 * W + 5 * np.sin(q_t[t]))
        cy = int((y - 0.5) / 0.2 * H)
        frame[max(cy - 6, 0) : cy + 6, max(cx - 6, 0) : cx + 6] = (220, 40, 40)
        img[t] = frame
    return img


def fill_store(store, n_episodes: int, seed: int, **kw) -> None:  # noqa: ANN001
    """Append `n_episodes` synthetic episodes (seeded, one child seed per episode)."""
    ss = np.random.SeedSequence(seed)
    for i, child in enumerate(ss.spawn(n_episodes)):
        data, attrs = episode(np.random.default_rng(child), **kw)
        store.append_episode(data, {**attrs, "seed": [seed, i]})
