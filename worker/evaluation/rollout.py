"""One evaluation trial: a policy in closed loop with the simulated task, fully recorded.

Study semantics (Diffusion Policy): keep the last To = 2 observations; the policy predicts a
chunk of H = 16 actions; execute rows [To-1 : To-1+Ta] (Ta = 8) at the policy rate, each with
the env's first-order hold from the previous command to the knot (`BimanualBoxEnv.apply`
interpolates at every physics step); observe after every knot; repeat until the outcome is
decided or the time limit. The sim is paused while the policy thinks (inference costs no sim
time).

Trial seeds come from the run seed: seed_i = SeedSequence([run_seed, i]).generate_state(1)[0],
which draws the box start from the evaluation distribution (`env.reset(seed_i, "eval")`) and
re-seeds the policy (`policy.reset(seed_i)`), so trial i re-runs exactly, in any process.

Early stop ("decided", checked at every knot): the box has rested on the target board with no
gripper touching it for `settle_s` (placed and released: I or II can no longer change), or after
a lift it has lain on the table (centre within 1 cm of its resting height) untouched for
`settle_s` (III: a drop), or it fell off the table. The outcome itself is always
`env.verdict()` (worker.sim.outcome.classify) over the whole episode.
"""

from __future__ import annotations

import time
from collections import deque
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np

from worker.evaluation.constraint import HoldRule, chunk_errors_cm_deg, error_stats
from worker.evaluation.policies import Policy
from worker.sim import layout
from worker.sim.outcome import OutcomeConfig

FORMAT_VERSION = 1


class TrialCancelled(RuntimeError):
    """Raised inside a trial when the run's cancel hook fires."""


def trial_seed(run_seed: int, index: int) -> int:
    """Seed of trial `index` of a run: independent of process count and trial order."""
    return int(np.random.SeedSequence([int(run_seed), int(index)]).generate_state(1)[0])


@dataclass(frozen=True)
class RolloutConfig:
    distribution: str = "eval"
    time_limit: float = 30.0  # s of simulated time (demos take 12-14 s on the eval range)
    settle_s: float = 1.0
    control_hz: float = 10.0
    finger_force: float | None = None  # N; None: GripperSpec's default
    hold_rule: HoldRule = field(default_factory=HoldRule)
    outcome: OutcomeConfig = field(default_factory=OutcomeConfig)


@dataclass
class TrialRecord:
    """meta: JSON-able facts of the trial; arrays: see `record.py` for keys and shapes."""

    meta: dict
    arrays: dict[str, np.ndarray]

    @property
    def outcome(self) -> str:
        return self.meta["outcome"]


def _tilt(quat_xyzw: np.ndarray) -> float:
    """Angle between the box z axis and W z."""
    x, y = float(quat_xyzw[0]), float(quat_xyzw[1])
    return float(np.arccos(np.clip(1.0 - 2.0 * (x * x + y * y), -1.0, 1.0)))


class Decider:
    """Early-stop rule of the module docstring, fed one knot-time sample at a time."""

    def __init__(self, cfg: RolloutConfig) -> None:
        self.cfg = cfg
        self.lifted = False
        self._since: dict[str, float | None] = {"placed": None, "dropped": None}

    def _resting_on_target(self, box7: np.ndarray, on_target: bool) -> bool:
        bx, by, _ = layout.SHELF_BOARD
        z_rest = layout.target_top() + layout.BOX_HALF_Z
        return bool(
            on_target
            and _tilt(box7[3:]) < self.cfg.outcome.max_tilt
            and abs(box7[0]) < bx / 2
            and abs(box7[1] - layout.SHELF_Y) < by / 2 + self.cfg.outcome.board_margin
            and abs(box7[2] - z_rest) < 0.01
        )

    def update(self, t: float, holds: np.ndarray, box7: np.ndarray, on_target: bool) -> str | None:
        z = float(box7[2])
        held = bool(np.any(holds))
        if held and z > layout.BOX_HALF_Z + self.cfg.outcome.lift_height:
            self.lifted = True
        if z < -0.05:
            return "box fell off the table"
        state = {
            "placed": self._resting_on_target(box7, on_target) and not held,
            "dropped": self.lifted and not held and z < layout.BOX_HALF_Z + 0.01,
        }
        for name, now in state.items():
            if not now:
                self._since[name] = None
            elif self._since[name] is None:
                self._since[name] = t
            elif t - self._since[name] >= self.cfg.settle_s - 1e-9:
                return {"placed": "placed and released", "dropped": "box dropped"}[name]
        return None


def make_env(policy: Policy, cfg: RolloutConfig):  # -> BimanualBoxEnv
    """State-mode env rendering exactly the cameras the policy consumes (none for state mode)."""
    from worker.sim.cameras import CameraConfig
    from worker.sim.env import BimanualBoxEnv, EnvConfig
    from worker.sim.gripper import GripperSpec
    from worker.sim.scene import SceneConfig

    cams = None
    if policy.cameras:
        (h, w) = {hw for _, hw in policy.cameras}.pop()
        cams = CameraConfig(width=w, height=h, names=tuple(n for n, _ in policy.cameras))
    scene = SceneConfig()
    if cfg.finger_force is not None:
        scene = SceneConfig(gripper=GripperSpec(finger_force=cfg.finger_force))
    return BimanualBoxEnv(
        EnvConfig(scene=scene, cameras=cams, state=True, control_hz=cfg.control_hz)
    )


def run_trial(
    env,  # BimanualBoxEnv
    policy: Policy,
    index: int,
    run_seed: int,
    cfg: RolloutConfig | None = None,
    should_stop: Callable[[], bool] | None = None,
) -> TrialRecord:
    """Roll out trial `index` of run `run_seed` and return its complete record."""
    cfg = cfg or RolloutConfig()
    wall0 = time.perf_counter()
    seed = trial_seed(run_seed, index)
    To, Ta, H = policy.n_obs_steps, policy.n_action_steps, policy.horizon
    window = slice(To - 1, To - 1 + Ta)
    images = bool(policy.cameras)
    scene = env.scene

    obs = env.reset(seed=seed, distribution=cfg.distribution)
    obs["t"] = np.float64(env.time)
    policy.reset(seed)
    box0 = env.box_start
    hist: deque = deque([obs] * To, maxlen=To)
    rows: dict[str, list] = {k: [] for k in ("t", "joints", "command", "holds", "opening", "box")}
    chunks: dict[str, list] = {k: [] for k in ("t", "actions", "held", "pos", "rot", "infer")}
    decider = Decider(cfg)

    def sample(o: dict) -> tuple[np.ndarray, np.ndarray, bool]:
        holds = scene.finger_box_contacts().all(axis=1)
        box7 = np.asarray(o["box_pose"], dtype=np.float64)
        rows["t"].append(float(o["t"]))
        rows["joints"].append(np.asarray(o["joints"], dtype=np.float64))
        rows["command"].append(env.command)
        rows["holds"].append(holds)
        rows["opening"].append(2.0 * scene.finger_openings().mean(axis=1))
        rows["box"].append(box7)
        return holds, box7, scene.box_on_target_board()

    holds, box7, _ = sample(obs)
    stop_reason = "time limit"
    infer_total = 0.0
    decided = None
    while env.time < cfg.time_limit - 1e-9 and decided is None:
        if should_stop is not None and should_stop():
            raise TrialCancelled(f"trial {index} cancelled")
        t_inf = time.perf_counter()
        chunk = policy.predict(list(hist))
        dt_inf = time.perf_counter() - t_inf
        infer_total += dt_inf
        a = np.asarray(chunk.actions, dtype=np.float64)
        if a.shape != (H, 16):
            raise ValueError(f"{policy.name}: chunk must be ({H}, 16), got {a.shape}")
        last = hist[-1]
        if abs(float(chunk.t_obs) - float(last["t"])) > 1e-9:
            raise ValueError(f"{policy.name}: chunk for t={chunk.t_obs}, observed t={last['t']}")
        held = cfg.hold_rule.both_hold(holds, last["prev_grip"], float(box7[2]))
        pos = rot = np.full(len(a), np.nan)
        if held:
            pos, rot = chunk_errors_cm_deg(last["joints"], a)
        for k, v in zip(chunks, (float(last["t"]), a, held, pos, rot, dt_inf), strict=True):
            chunks[k].append(v)
        if not np.all(np.isfinite(a)):
            stop_reason = "non-finite action"
            break
        for j, action in enumerate(a[window]):
            env.apply(action)
            obs = env.observe(images=images and j >= Ta - To)
            obs["t"] = np.float64(env.time)
            hist.append(obs)
            holds, box7, on_target = sample(obs)
            decided = decider.update(env.time, holds, box7, on_target)
            if decided is not None or env.time >= cfg.time_limit - 1e-9:
                break
    if decided is not None:
        stop_reason = decided

    verdict = env.verdict()
    held_mask = np.asarray(chunks["held"], dtype=bool)
    pos_all = np.asarray(chunks["pos"], dtype=np.float64).reshape(-1, H)
    rot_all = np.asarray(chunks["rot"], dtype=np.float64).reshape(-1, H)
    wall = time.perf_counter() - wall0
    meta = {
        "format_version": FORMAT_VERSION,
        "index": int(index),
        "seed": seed,
        "run_seed": int(run_seed),
        "distribution": cfg.distribution,
        "box_start": {"x": box0.x, "y": box0.y, "theta": box0.theta},
        "outcome": verdict.outcome.roman,
        "success": bool(verdict.success),
        "verdict": verdict.to_dict(),
        "t_end": float(env.time),
        "stop_reason": stop_reason,
        "n_steps": len(rows["t"]) - 1,
        "n_chunks": len(chunks["t"]),
        "n_held_chunks": int(held_mask.sum()),
        "policy": {"name": policy.name, **dict(getattr(policy, "trial_info", {}) or {})},
        "window": {"n_obs_steps": To, "n_action_steps": Ta, "horizon": H},
        "hold_rule": {
            "min_grip": cfg.hold_rule.min_grip,
            "require_lift": cfg.hold_rule.require_lift,
        },
        "errors": {
            "position_cm": error_stats(pos_all[held_mask]),
            "orientation_deg": error_stats(rot_all[held_mask]),
        },
        "timing": {"wall_s": wall, "infer_s": infer_total, "sim_s": float(env.time)},
    }
    arrays = {
        "t": np.asarray(rows["t"]),
        "joints": np.asarray(rows["joints"]),
        "command": np.asarray(rows["command"]),
        "holds": np.asarray(rows["holds"], dtype=bool).reshape(-1, 2),
        "opening": np.asarray(rows["opening"], dtype=np.float32).reshape(-1, 2),
        "box_pose": np.asarray(rows["box"], dtype=np.float32).reshape(-1, 7),
        "chunk_t": np.asarray(chunks["t"]),
        "chunks": np.asarray(chunks["actions"], dtype=np.float32).reshape(-1, H, 16),
        "chunk_held": held_mask,
        "chunk_pos_cm": pos_all,
        "chunk_rot_deg": rot_all,
        "chunk_infer_s": np.asarray(chunks["infer"], dtype=np.float32),
    }
    return TrialRecord(meta, arrays)
