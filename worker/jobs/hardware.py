"""`hardware_session` job: connect to the cell (or the simulated one), then hold, teleoperate or
roll out a policy, reporting live status.

The connector runs in a child process of the worker (`IsolatedLcmRobot`, with the simulated
drivers beside it when asked); the job writes its state into the job's `live` column ten times
a second, which is what the Hardware page shows. Cancelling the job is the dashboard's e-stop:
the next beat (within about 0.1 s) e-stops the robot, waits for the hold, and closes; the job
ends cancelled. A watchdog e-stop leaves the job running in e-stop, for the page to show, until
it is stopped. The session's LCM log is `data_dir/hardware/session_<job id>.lcmlog`.

The Hardware page keeps its session alive as the teleop and replay pages do (heartbeats, a
close beacon; `PageWatch` of worker/jobs/teleop.py). Once a page has beaten and then gone, the
session ends as a cancel would (e-stop, arms held, connector closed), but succeeded, with
`stopped: "closed: page gone"`: nobody is left at the dashboard's e-stop.

Modes (`HardwareSessionParams.mode`):
- hold: the measured pose is held; nothing moves the arms.
- teleop: the browser teleop of `worker/teleop` on the real arms (a viser view, the lock and
  the elbow sliders) behind a dead-man enable; episodes recorded there go into a teleop dataset
  marked hardware, each with the session's LCM log and its utime window in its attrs.
- rollout: `n_trials` policy rollouts from the start pose, recorded like simulated trials into
  an evaluation run whose outcomes are labelled by hand on each trial page (no classifier sees
  the real box; `control/hand_labels.py` makes the run's hardware table from the labels).
"""

from __future__ import annotations

import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
from sqlalchemy import select

from control.db import session_scope
from control.hand_labels import relabel
from control.job_kinds import HardwareSessionParams, hardware_log_name
from control.models import EvalRun, EvalTrial
from control.vocab import OBS_BOX_POSE, OBS_JOINTS, OBS_PREV_GRIP
from control.world import WORLDS
from worker.hardware import session_log
from worker.hardware.fake_driver import FakeDriverConfig
from worker.hardware.isolated import IsolatedLcmRobot
from worker.hardware.lcm_robot import LcmRobotConfig, hand_labelled_verdict
from worker.hardware.safety import EStopped, TargetJumpError
from worker.hardware.session_series import write_series
from worker.jobs.context import JobCancelled, JobContext, JobInterrupted
from worker.jobs.teleop import PAGE_GONE, PageWatch
from worker.sim.scene import Q_HOME

BEAT_S = 0.1
Q_START = np.asarray(Q_HOME * 2)  # where every rollout trial starts
DASHBOARD_ESTOP = "e-stop from the dashboard (job cancelled)"
PAGE_GONE_ESTOP = "e-stop: the Hardware page was closed (session ended)"


@dataclass
class PageGuard:
    """The page watch of one session: once the page is gone the robot is e-stopped (its arms
    hold the measured pose), unless an e-stop already holds them, and stays reported gone."""

    watch: PageWatch
    robot: IsolatedLcmRobot

    def gone(self, clients: int = 0) -> bool:
        if not self.watch.gone(clients):
            return False
        if not self.robot.estopped:
            self.robot.estop(PAGE_GONE_ESTOP)
        return True


def _config(params: HardwareSessionParams) -> LcmRobotConfig:
    return LcmRobotConfig(
        lcm_url=params.lcm_url,
        suffixes=(params.suffix_left, params.suffix_right),
        status_timeout=params.status_timeout_ms * 1e-3,
        velocity_scale=params.velocity_scale,
        realtime_priority=params.realtime_priority,
    )


def live_state(robot: IsolatedLcmRobot, log: str, simulated: bool) -> dict[str, Any]:
    """The connector's state in JSON for the page (NaN rates become None)."""
    state = robot.state()
    for dev in state["watchdog"]["devices"]:
        if dev["rate_hz"] != dev["rate_hz"]:
            dev["rate_hz"] = None
    state["log"] = log
    state["simulated"] = simulated
    state["status"] = "e-stop: " + state["estop"]["reason"] if state["estop"] else "streaming"
    return state


def _report(
    ctx: JobContext, robot: IsolatedLcmRobot, live: dict, fraction: float, line: str
) -> None:
    """Write `live` and progress now; a cancel (the dashboard's e-stop) e-stops the robot at
    once, then raises."""
    ctx.set_live(live)
    try:
        ctx.progress(min(fraction, 1.0), line, force=True)
    except (JobCancelled, JobInterrupted):
        robot.estop(DASHBOARD_ESTOP)
        raise


def _hold_and_report(
    ctx: JobContext,
    robot: IsolatedLcmRobot,
    params: HardwareSessionParams,
    rel: str,
    guard: PageGuard,
) -> str:
    """Report the connector's state at 10 Hz until the duration is up or the page is gone (the
    stop reason); a cancel e-stops."""
    t0 = time.monotonic()
    while (elapsed := time.monotonic() - t0) < params.max_duration_s:
        if guard.gone():
            robot.wait_hold(1.0)
            return PAGE_GONE
        live = live_state(robot, rel, params.simulated)
        try:
            _report(ctx, robot, live, elapsed / params.max_duration_s, live["status"])
        except (JobCancelled, JobInterrupted):
            robot.wait_hold(1.0)
            raise
        time.sleep(BEAT_S)
    return "max duration"


def run_hardware_session(ctx: JobContext, params: HardwareSessionParams) -> dict[str, Any]:
    rel = hardware_log_name(ctx.job_id)
    config = _config(params)
    simulate = None
    if params.simulated:
        simulate = FakeDriverConfig(world=params.world, suffixes=config.suffixes,
                                    realtime_priority=params.realtime_priority)  # fmt: skip
    robot = IsolatedLcmRobot(config, log_path=ctx.data_dir / rel, simulate=simulate)
    ctx.set_live({"status": "connecting", "log": rel, "simulated": params.simulated,
                  "mode": params.mode})  # fmt: skip
    ctx.progress(0.0, "connecting", force=True)
    try:
        with robot:
            guard = PageGuard(PageWatch(ctx, params.heartbeat_timeout_s), robot)
            if params.mode == "teleop":
                result = _teleop(ctx, robot, params, rel, guard)
            elif params.mode == "rollout":
                result = _rollout(ctx, robot, params, rel, guard)
            else:
                result = {"stopped": _hold_and_report(ctx, robot, params, rel, guard)}
            estop = robot.state()["estop"]
    finally:  # also after a cancel (the dashboard's e-stop) or a failure: the log is complete
        series = write_series(ctx.data_dir, ctx.job_id, config.suffixes, params.status_timeout_ms)
    report = session_log.check(session_log.read(ctx.data_dir / rel, config.suffixes),
                               config.suffixes)  # fmt: skip
    return {**result, "mode": params.mode, "log": rel, "estop": estop, "log_check": report,
            "series": series}  # fmt: skip


def _hardware_marks(ctx: JobContext, params: HardwareSessionParams, rel: str) -> dict[str, Any]:
    """Where an episode or trial was recorded: the cell's connection and the session's log."""
    return {
        "job_id": ctx.job_id, "lcm_url": params.lcm_url, "simulated": params.simulated,
        "suffixes": [params.suffix_left, params.suffix_right], "lcm_log": rel,
    }  # fmt: skip


# ---- teleop ----------------------------------------------------------------------------------


def _teleop(
    ctx: JobContext,
    robot: IsolatedLcmRobot,
    params: HardwareSessionParams,
    rel: str,
    guard: PageGuard,
) -> dict[str, Any]:
    """Browser teleop of the real arms until the duration is up, the job is cancelled or its
    page is gone (a connected viser view counts as the page, as for simulated teleop)."""
    from control.vocab import ACTIONS
    from worker.jobs.teleop import _housekeeping, _Stopper, save_teleop_episode, start_viser
    from worker.sim.scene import Scene
    from worker.teleop.replay import place_arms
    from worker.teleop.scene_mirror import SceneMirror
    from worker.teleop.session import SessionConfig, TeleopSession
    from worker.teleop.viser_ui import TeleopUI

    world = WORLDS[params.world]
    cfg = SessionConfig(teleop_hz=params.teleop_hz, deadman_s=params.deadman_ms * 1e-3)
    session = TeleopSession(robot, cfg, halt_on=(EStopped,),
                            mark=lambda: {"utime": robot.utime, "t_wall": time.time()})  # fmt: skip
    hardware = _hardware_marks(ctx, params, rel)
    server, url = start_viser(ctx.settings.teleop_port_range)
    twin = Scene()  # the arms as measured, drawn in the view (nothing observes the box)
    stopper = _Stopper()
    try:
        mirror = SceneMirror(twin.client, server, [twin.table, twin.shelf, *twin.arms])

        def save(ep, name: str) -> str:  # noqa: ANN001
            marks = ep.attrs.get("marks") or {}
            window = [marks.get("start", {}).get("utime"), marks.get("stop", {}).get("utime")]
            ep.attrs["hardware"] = {**hardware, "lcm_window_utime": window}
            ds_id, idx = save_teleop_episode(ctx, name, ep, None, world, hardware=hardware)
            n = len(ep.data[ACTIONS])
            return f"saved episode {idx} ({n} steps) to hardware dataset {name!r} (#{ds_id})"

        def estop() -> None:
            robot.estop("e-stop from the teleop view")

        ui = TeleopUI(server, session, save, params.dataset_name, estop=estop)
        t0 = time.monotonic()

        def beat() -> None:
            ui.refresh()
            st = session.status()
            live = live_state(robot, rel, params.simulated)
            line = st.line()
            clients = len(server.get_clients())
            live.update(url=url, mode="teleop", teleop=line, enabled=st.enabled,
                        clients=clients, holds=session.holds)  # fmt: skip
            elapsed = time.monotonic() - t0
            _report(ctx, robot, live, elapsed / params.max_duration_s,
                    f"viser {url} | {live['status']} | {line}")  # fmt: skip
            if elapsed > params.max_duration_s:
                stopper.stop("max duration")
            elif guard.gone(clients):
                stopper.stop(PAGE_GONE)

        def publish() -> None:
            place_arms(twin, robot.measured_joints(), robot.command[14:])
            mirror.update()
            ui.follow()

        house = _housekeeping(ctx, stopper, beat, BEAT_S)
        publisher = _housekeeping(ctx, stopper, publish, 1.0 / 25.0)
        session.run(stopper.event.is_set)
        stopper.stop("loop ended")
        house.join(timeout=10)
        publisher.join(timeout=10)
        if isinstance(stopper.error, JobCancelled | JobInterrupted) or stopper.reason == PAGE_GONE:
            robot.wait_hold(1.0)
        if stopper.error is not None:
            raise stopper.error
        return {"url": url, "stopped": stopper.reason, "ticks": session.stats.ticks,
                "late_ticks": session.stats.late, "deadman_holds": session.holds,
                "halted": session.halted}  # fmt: skip
    finally:
        stopper.stop("closing")
        server.stop()
        twin.close()


# ---- rollout ---------------------------------------------------------------------------------


def _run_trial(
    ctx: JobContext,
    robot: IsolatedLcmRobot,
    policy,
    hz: float,
    time_limit: float,  # noqa: ANN001
    guard: PageGuard,
) -> tuple[dict[str, np.ndarray], str]:
    """One rollout from where the arms are (`begin_episode` done): the policy's chunks through
    the episode loop at `hz`, knots and chunks recorded; (arrays, stop reason). A chunk counts
    as held when both gripper commands were closed at its observation (no contact sensing on
    the real grippers: the simulation's HoldRule without its contact half)."""
    from worker.episode.commander import Commander
    from worker.episode.loop import EpisodeLoop
    from worker.evaluation.constraint import HoldRule, chunk_errors_cm_deg
    from worker.evaluation.policy_source import NonFiniteChunk, PolicySource

    min_grip = HoldRule().min_grip
    knots: dict[str, list] = {"t": [], "joints": [], "command": [], "box_pose": []}
    chunks: dict[str, list] = {k: [] for k in ("t", "actions", "held", "pos", "rot", "infer")}

    def on_chunk(last, a: np.ndarray, infer_s: float) -> None:  # noqa: ANN001
        held = bool(np.all(np.asarray(last[OBS_PREV_GRIP]) >= min_grip))
        pos = rot = np.full(len(a), np.nan)
        if held:
            pos, rot = chunk_errors_cm_deg(last[OBS_JOINTS], a)
        for k, v in zip(chunks, (float(last["t"]), a, held, pos, rot, infer_s), strict=True):
            chunks[k].append(v)

    source = PolicySource(policy, on_chunk)

    def observe() -> None:
        obs = robot.observe()
        obs["t"] = np.float64(robot.time)
        source.observe(obs)
        knots["t"].append(robot.time)
        knots["joints"].append(obs[OBS_JOINTS])
        knots["command"].append(robot.command)
        if OBS_BOX_POSE in obs:
            knots["box_pose"].append(obs[OBS_BOX_POSE])

    observe()
    tick = 1.0 / hz
    loop = EpisodeLoop(robot, Commander(robot.command, tick), tick)
    stop = "time limit"
    while robot.time < time_limit - 1e-9:
        if ctx.cancelled.is_set() or ctx.stop_event.is_set():
            stop = "cancelled"
            break
        if guard.gone():
            stop = PAGE_GONE
            break
        try:
            loop.tick(source)
        except NonFiniteChunk:
            stop = "non-finite action"
            break
        except EStopped as err:
            stop = f"e-stop: {err}"
            break
        except TargetJumpError as err:  # refused, nothing of it sent: the arms hold
            stop = f"refused: {err}"
            break
        observe()
    if not stop.startswith("e-stop"):
        robot.drain()
    H = policy.horizon
    arrays = {
        "t": np.asarray(knots["t"], dtype=float),
        "joints": np.asarray(knots["joints"], dtype=float),
        "command": np.asarray(knots["command"], dtype=float),
        "chunk_t": np.asarray(chunks["t"], dtype=float),
        "chunks": np.asarray(chunks["actions"], dtype=np.float32).reshape(-1, H, 16),
        "chunk_held": np.asarray(chunks["held"], dtype=bool),
        "chunk_pos_cm": np.asarray(chunks["pos"], dtype=float).reshape(-1, H),
        "chunk_rot_deg": np.asarray(chunks["rot"], dtype=float).reshape(-1, H),
        "chunk_infer_s": np.asarray(chunks["infer"], dtype=np.float32),
    }
    if len(knots["box_pose"]) == len(knots["t"]):  # an external estimate (the simulated cell)
        arrays["box_pose"] = np.asarray(knots["box_pose"], dtype=np.float32)
    return arrays, stop


def _trial_metrics(meta: dict) -> dict[str, Any]:
    """What the run page and the hardware table read of a trial."""
    pos, rot = meta["errors"]["position_cm"], meta["errors"]["orientation_deg"]
    return {
        "pos_cm_mean": pos["mean"], "pos_cm_std": pos["std"],
        "rot_deg_mean": rot["mean"], "rot_deg_std": rot["std"], "n_knots": pos["n"],
        "reason": meta["verdict"]["reason"], "t_end": meta["t_end"],
        "stop_reason": meta["stop_reason"], "n_chunks": meta["n_chunks"], "hardware": True,
        "lcm_log": meta["hardware"]["lcm_log"], "lcm_window_utime": meta["lcm_window_utime"],
    }  # fmt: skip


def _store_trial(ctx: JobContext, run_id: int, meta: dict, rel_dir: Path) -> None:
    """Add the trial (outcome None: labelled by hand later) and refresh the run's table."""
    b = meta["box_start"]
    with session_scope(ctx.sessions) as s:
        s.add(EvalTrial(
            run_id=run_id, index=meta["index"], seed=meta["seed"], outcome=None,
            box_pose=[] if b is None else [b["x"], b["y"], b["theta"]],
            metrics=_trial_metrics(meta), artifact_path=str(rel_dir / "trials" / meta["artifact"]),
        ))  # fmt: skip
        s.flush()
        run = s.get(EvalRun, run_id)
        run.summary = relabel(run.summary, [(t.outcome, t.metrics) for t in run.trials])


def _wait_for_box(robot: IsolatedLcmRobot, box: dict, timeout: float = 5.0) -> None:
    """The simulated cell: until its box is where the trial put it (the request is taken at a
    driver cycle; the policy's first observation must see the new pose)."""
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        pose = robot.observe()[OBS_BOX_POSE]
        if abs(pose[0] - box["x"]) < 1e-3 and abs(pose[1] - box["y"]) < 1e-3:
            return
        time.sleep(0.01)
    raise RuntimeError(f"the simulated cell's box did not move to {box} within {timeout} s")


def _rollout(
    ctx: JobContext,
    robot: IsolatedLcmRobot,
    params: HardwareSessionParams,
    rel: str,
    guard: PageGuard,
) -> dict[str, Any]:
    """`n_trials` rollouts, each from the start pose, into a hand-labelled evaluation run."""
    from control.job_kinds import EvaluateParams
    from worker.evaluation.constraint import error_stats
    from worker.evaluation.record import save_trial
    from worker.evaluation.rollout import FORMAT_VERSION, TrialRecord, trial_seed
    from worker.hardware.motion import move_to
    from worker.jobs.evaluation import _policy_factory
    from worker.sim.env import sample_box_pose

    factory, label = _policy_factory(
        ctx, EvaluateParams(policy_id=params.policy_id, baseline=params.baseline)
    )
    policy = factory()
    world = WORLDS[params.world]
    hz = float(getattr(policy, "hz", world.rates.policy_hz))
    hardware = _hardware_marks(ctx, params, rel)
    rel_dir = Path("evals") / f"job_{ctx.job_id:06d}"
    with session_scope(ctx.sessions) as s:
        run = s.scalar(select(EvalRun).where(EvalRun.job_id == ctx.job_id))
        if run is None:
            run = EvalRun(job_id=ctx.job_id, n_trials=params.n_trials, seed=params.seed)
            s.add(run)
        run.policy_id, run.baseline = params.policy_id, params.baseline
        run.world = world.model_dump(mode="json")
        run.params = {**params.model_dump(), "hardware": hardware, "out_dir": str(rel_dir),
                      "policy": label, "labelled_by_hand": True}  # fmt: skip
        run.summary = relabel({}, [])
        s.flush()
        run_id = run.id
    done, stopped = 0, "completed"

    def report(line: str) -> None:
        live = live_state(robot, rel, params.simulated)
        live.update(mode="rollout", run_id=run_id, trials_done=done, trial=line)
        _report(ctx, robot, live, done / params.n_trials, f"{live['status']} | {line}")

    for i in range(params.n_trials):
        if guard.gone():
            stopped = PAGE_GONE
            break
        seed = trial_seed(params.seed, i)
        box = None
        if params.simulated:  # the simulated cell places its box like an operator would
            robot.place_box(seed, "eval")
            b = sample_box_pose(np.random.default_rng(seed), "eval")
            box = {"x": b.x, "y": b.y, "theta": b.theta}
        report(f"trial {i}: moving to the start pose")
        move_to(robot, Q_START)
        robot.apply(robot.command, 0.3)  # settle at the start before its check
        if box is not None:
            _wait_for_box(robot, box)
        else:
            t_end = time.monotonic() + params.trial_pause_s
            while (left := t_end - time.monotonic()) > 0 and not guard.gone():
                report(f"trial {i}: place the box ({left:.0f} s)")
                time.sleep(min(BEAT_S, left))
        if guard.gone():
            stopped = PAGE_GONE
            break
        report(f"trial {i}: running")
        robot.begin_episode(Q_START)
        policy.reset(seed)
        u0 = robot.utime
        arrays, stop = _run_trial(ctx, robot, policy, hz, params.trial_time_s, guard)
        held = arrays["chunk_held"]
        meta = {
            "format_version": FORMAT_VERSION, "index": i, "seed": seed,
            "run_seed": params.seed, "distribution": "eval", "box_start": box,
            "outcome": None, "success": None, "verdict": hand_labelled_verdict(),
            "t_end": float(robot.time), "stop_reason": stop,
            "n_steps": len(arrays["t"]) - 1, "n_chunks": len(arrays["chunk_t"]),
            "n_held_chunks": int(held.sum()),
            "policy": {"name": policy.name, **dict(getattr(policy, "trial_info", {}) or {})},
            "window": {"n_obs_steps": policy.n_obs_steps,
                       "n_action_steps": policy.n_action_steps, "horizon": policy.horizon},
            "errors": {"position_cm": error_stats(arrays["chunk_pos_cm"][held]),
                       "orientation_deg": error_stats(arrays["chunk_rot_deg"][held])},
            "hardware": hardware, "lcm_window_utime": [u0, robot.utime],
        }  # fmt: skip
        meta = save_trial(ctx.data_dir / rel_dir, TrialRecord(meta, arrays))
        _store_trial(ctx, run_id, meta, rel_dir)
        done += 1
        if stop == "cancelled":
            robot.estop(DASHBOARD_ESTOP)
            robot.wait_hold(1.0)
            raise JobCancelled("rollout cancelled; committed trials are kept")
        if stop.startswith("e-stop") or stop == PAGE_GONE:
            stopped = stop
            break
    if stopped == PAGE_GONE:
        robot.wait_hold(1.0)
    report(f"{done} trials done: label them on the trial pages")
    return {"run_id": run_id, "trials": done, "stopped": stopped}
