"""One evaluation trial: a policy in closed loop with the simulated task, fully recorded.

The policy drives the same episode loop as demonstrations and teleop (`worker.episode`): it is
the intent source (`PolicySource`: chunks of H = 16 actions from the last To = 2 observations,
rows [To-1 : To-1+Ta] executed one per knot, Ta = 8), the commander passes its joint commands
through, and the `SimRobot` runs each for one knot period with a first-order hold from the
previous command. The harness observes after every knot and records the trial (`record.py`)
until the outcome is decided or the time limit. The sim is paused while the policy thinks
(inference costs no sim time).

Trial seeds come from the run seed: seed_i = SeedSequence([run_seed, i]).generate_state(1)[0],
which draws the box start from the evaluation distribution (`env.reset(seed_i, "eval")`) and
re-seeds the policy (`policy.reset(seed_i)`), so trial i re-runs exactly, in any process.

The trial runs in a `WorldConfig` (`policy_env`: the world, rendering exactly the cameras the
policy consumes). It stops early once the outcome is decided (`worker.sim.outcome.EarlyStop`,
checked at every knot); the outcome itself is always `env.verdict()` over the whole episode.

How chunks become commands is the `execution` option (execution.py: plain, projected onto the
constraint, or guided sampling); every trial also records the executed commands' constraint
error and the internal force on the box at physics rate (internal_force.py). The harness
decides once per knot whether both grippers hold the box and marks the observation
(`OBS_HELD`), so the chunk log, the projection and the guidance agree on it.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np

from control.vocab import OBS_JOINTS, OBS_PREV_GRIP
from control.world import CameraWorld, WorldConfig
from worker.episode.commander import Commander
from worker.episode.loop import EpisodeLoop
from worker.episode.robot import SimRobot
from worker.evaluation.constraint import HoldRule, chunk_errors_cm_deg, error_stats
from worker.evaluation.execution import OBS_HELD, Execution, ExecutionConfig
from worker.evaluation.interface import Policy
from worker.evaluation.internal_force import force_summary
from worker.evaluation.policy_source import NonFiniteChunk, PolicySource
from worker.sim.env import BimanualBoxEnv
from worker.sim.outcome import EarlyStop
from worker.sim.world import make_env

FORMAT_VERSION = 2  # 2: executed-command errors, internal force, execution options


class TrialCancelled(RuntimeError):
    """Raised inside a trial when the run's cancel hook fires."""


def trial_seed(run_seed: int, index: int) -> int:
    """Seed of trial `index` of a run: independent of process count and trial order."""
    return int(np.random.SeedSequence([int(run_seed), int(index)]).generate_state(1)[0])


@dataclass(frozen=True)
class RolloutConfig:
    """How trials run; the world they run in is a `WorldConfig` (`policy_env`)."""

    distribution: str = "eval"
    time_limit: float = 30.0  # s of simulated time (demos take 12-14 s on the eval range)
    settle_s: float = 1.0  # the early stop's quiet time
    hold_rule: HoldRule = field(default_factory=HoldRule)
    execution: ExecutionConfig = field(default_factory=ExecutionConfig)


@dataclass
class TrialRecord:
    """meta: JSON-able facts of the trial; arrays: see `record.py` for keys and shapes."""

    meta: dict
    arrays: dict[str, np.ndarray]

    @property
    def outcome(self) -> str:
        return self.meta["outcome"]


def policy_world(policy: Policy, world: WorldConfig) -> WorldConfig:
    """`world` rendering exactly the cameras `policy` consumes (none for a state policy)."""
    if not policy.cameras:
        return world.with_cameras(None)
    sizes = {hw for _, hw in policy.cameras}
    if len(sizes) != 1:
        raise ValueError(f"{policy.name}: cameras at several resolutions {sorted(sizes)}")
    (h, w) = sizes.pop()
    names = tuple(n for n, _ in policy.cameras)
    return world.with_cameras(CameraWorld(names=names, width=w, height=h))


def policy_env(policy: Policy, world: WorldConfig) -> BimanualBoxEnv:
    """The env a trial of `policy` runs in (one per process, reused across its trials)."""
    return make_env(policy_world(policy, world))


class _TrialLog:
    """The trial's rows: one per knot (what the robot did, the executed commands' error and
    the forces on the box) and one per chunk (what the policy predicted, and its constraint
    errors when both grippers held the box)."""

    KNOT_KEYS = ("t", "joints", "command", "holds", "opening", "box", "held", "cmd_err",
                 "internal", "wrench", "pad")  # fmt: skip
    CHUNK_KEYS = ("t", "actions", "held", "pos", "rot", "infer")

    def __init__(self, env: BimanualBoxEnv, hold_rule: HoldRule, execution: Execution) -> None:
        self.env, self.hold_rule, self.execution = env, hold_rule, execution
        self.knots: dict[str, list] = {k: [] for k in self.KNOT_KEYS}
        self.chunks: dict[str, list] = {k: [] for k in self.CHUNK_KEYS}

    def knot(self, obs: dict) -> tuple[np.ndarray, np.ndarray, bool]:
        """Record the knot of `obs` and mark it `OBS_HELD`; (holds (2,), box pose (7,), on the
        target board)."""
        scene = self.env.scene
        holds = scene.finger_box_contacts().all(axis=1)
        box7 = scene.box_pose()  # recorded whether or not the policy observes it
        held = self.hold_rule.both_hold(holds, obs[OBS_PREV_GRIP], float(box7[2]))
        obs[OBS_HELD] = np.bool_(held)
        cmd_err, internal = self.execution.knot()
        wrench, pad, _ = self.execution.meter.knot()
        row = (float(obs["t"]), np.asarray(obs[OBS_JOINTS], dtype=np.float64), self.env.command,
               holds, 2.0 * scene.finger_openings().mean(axis=1), box7, held, cmd_err, internal,
               wrench, pad)  # fmt: skip
        for k, v in zip(self.KNOT_KEYS, row, strict=True):
            self.knots[k].append(v)
        return holds, box7, scene.box_on_target_board()

    def chunk(self, last: dict, a: np.ndarray, infer_s: float) -> None:
        """Record a prediction made from observation `last` (the latest knot's)."""
        held = bool(last[OBS_HELD])
        pos = rot = np.full(len(a), np.nan)
        if held:
            pos, rot = chunk_errors_cm_deg(last[OBS_JOINTS], a)
        row = (float(last["t"]), a, held, pos, rot, infer_s)
        for k, v in zip(self.CHUNK_KEYS, row, strict=True):
            self.chunks[k].append(v)

    def arrays(self, H: int) -> dict[str, np.ndarray]:
        """The record's arrays (record.py lists keys, shapes and dtypes)."""
        r, c = self.knots, self.chunks
        return {
            "t": np.asarray(r["t"]),
            "joints": np.asarray(r["joints"]),
            "command": np.asarray(r["command"]),
            "holds": np.asarray(r["holds"], dtype=bool).reshape(-1, 2),
            "opening": np.asarray(r["opening"], dtype=np.float32).reshape(-1, 2),
            "box_pose": np.asarray(r["box"], dtype=np.float32).reshape(-1, 7),
            "knot_held": np.asarray(r["held"], dtype=bool),
            "cmd_pos_cm": 100.0 * np.asarray(r["cmd_err"], dtype=np.float64)[:, 0],
            "cmd_rot_deg": np.degrees(np.asarray(r["cmd_err"], dtype=np.float64)[:, 1]),
            "internal_force": np.asarray(r["internal"], dtype=np.float32).reshape(-1, 6),
            "grip_wrench": np.asarray(r["wrench"], dtype=np.float32).reshape(-1, 2, 6),
            "pad_normal": np.asarray(r["pad"], dtype=np.float32).reshape(-1, 2, 2),
            "chunk_t": np.asarray(c["t"]),
            "chunks": np.asarray(c["actions"], dtype=np.float32).reshape(-1, H, 16),
            "chunk_held": np.asarray(c["held"], dtype=bool),
            "chunk_pos_cm": np.asarray(c["pos"], dtype=np.float64).reshape(-1, H),
            "chunk_rot_deg": np.asarray(c["rot"], dtype=np.float64).reshape(-1, H),
            "chunk_infer_s": np.asarray(c["infer"], dtype=np.float32),
        }


class ExecutingRobot(SimRobot):
    """The sim arms with the execution's per-physics-step hook on every command."""

    def __init__(self, env: BimanualBoxEnv, execution: Execution) -> None:
        super().__init__(env)
        self.execution = execution

    def apply(self, command: np.ndarray, duration: float) -> None:
        self.env.apply(command, duration, hook=self.execution)


def run_trial(
    env: BimanualBoxEnv,
    policy: Policy,
    index: int,
    run_seed: int,
    cfg: RolloutConfig | None = None,
    should_stop: Callable[[], bool] | None = None,
) -> TrialRecord:
    """Roll out trial `index` of run `run_seed` in `env` (`policy_env`) and record it."""
    cfg = cfg or RolloutConfig()
    wall0 = time.perf_counter()
    seed = trial_seed(run_seed, index)
    To, Ta, H = policy.n_obs_steps, policy.n_action_steps, policy.horizon
    images = bool(policy.cameras)

    obs = env.reset(seed=seed, distribution=cfg.distribution)
    obs["t"] = np.float64(env.time)
    policy.reset(seed)
    box0 = env.box_start
    execution = Execution(cfg.execution, env.scene)
    log = _TrialLog(env, cfg.hold_rule, execution)
    early_stop = EarlyStop(cfg.settle_s, env.config.outcome)

    def before_predict() -> None:
        if should_stop is not None and should_stop():
            raise TrialCancelled(f"trial {index} cancelled")

    source = PolicySource(policy, log.chunk, before_predict, execution)
    source.observe(obs)
    log.knot(obs)
    tick_s = 1.0 / env.config.control_hz
    robot = ExecutingRobot(env, execution)
    loop = EpisodeLoop(robot, Commander(robot.command, tick_s), tick_s)
    stop_reason = "time limit"
    observe_s = tick_wall_s = 0.0  # tick_wall_s includes the inference made inside ticks
    infer_before = source.infer_s
    while env.time < cfg.time_limit - 1e-9:
        t0 = time.perf_counter()
        try:
            loop.tick(source)
        except NonFiniteChunk:
            stop_reason = "non-finite action"
            break
        finally:
            tick_wall_s += time.perf_counter() - t0
        t0 = time.perf_counter()
        obs = env.observe(images=images and source.wants_images)
        observe_s += time.perf_counter() - t0
        obs["t"] = np.float64(env.time)
        source.observe(obs)
        decided = early_stop.update(env.time, *log.knot(obs))
        if decided is not None:
            stop_reason = decided
            break

    verdict = env.verdict()
    arrays = log.arrays(H)
    held = arrays["chunk_held"]
    knot_held = arrays["knot_held"]
    meta = {
        "format_version": FORMAT_VERSION,
        "index": int(index),
        "seed": seed,
        "run_seed": int(run_seed),
        "distribution": cfg.distribution,
        "box_start": {"x": box0.x, "y": box0.y, "theta": box0.theta},
        "outcome": verdict.outcome.roman,
        "success": verdict.outcome.success,
        "verdict": verdict.to_dict(),
        "t_end": float(env.time),
        "stop_reason": stop_reason,
        "n_steps": len(arrays["t"]) - 1,
        "n_chunks": len(arrays["chunk_t"]),
        "n_held_chunks": int(held.sum()),
        "policy": {"name": policy.name, **dict(getattr(policy, "trial_info", {}) or {})},
        "window": {"n_obs_steps": To, "n_action_steps": Ta, "horizon": H},
        "hold_rule": {
            "min_grip": cfg.hold_rule.min_grip,
            "require_lift": cfg.hold_rule.require_lift,
        },
        "errors": {
            "position_cm": error_stats(arrays["chunk_pos_cm"][held]),
            "orientation_deg": error_stats(arrays["chunk_rot_deg"][held]),
        },
        "execution": cfg.execution.describe(),
        "command_errors": {
            "position_cm": error_stats(arrays["cmd_pos_cm"]),
            "orientation_deg": error_stats(arrays["cmd_rot_deg"]),
        },
        "projection": execution.projection_stats(),
        "force": force_summary(
            arrays["internal_force"], knot_held, arrays["pad_normal"], arrays["grip_wrench"]
        ),  # fmt: skip
        "timing": {
            "wall_s": time.perf_counter() - wall0,
            "infer_s": source.infer_s,
            # env.observe after each knot (renders the cameras of an image policy)
            "observe_s": observe_s,
            # loop ticks less their inference: physics, IK and commanding
            "step_s": max(tick_wall_s - (source.infer_s - infer_before), 0.0),
            "sim_s": float(env.time),
        },
    }
    return TrialRecord(meta, arrays)
