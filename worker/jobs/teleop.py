"""`teleop_session` and `teleop_replay` jobs: a viser server bound to a live session or a replay.

The server listens on 127.0.0.1 at the first free port of `settings.teleop_port_range`; the URL
is the first word after "viser" in the job's progress message (and in its result), which is how
the dashboard finds and embeds it. Stop = cancel the job; a session with no operator input for
`idle_timeout_s` (a replay with no client connected for that long) ends by itself and frees
its port. Its page sends heartbeats (app/routes/teleop.py): once a page has sent one, the job
also ends, as succeeded with `stopped: "closed: page gone"`, when for `heartbeat_timeout_s` no
beat arrived and no viser client was connected, or a few seconds after the page said it
closes (`PageWatch`). The control loop owns PyBullet; heartbeats and GUI refreshes run on a
second thread so a slow DB write never stalls a control tick.
"""

from __future__ import annotations

import logging
import socket
import threading
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
from sqlalchemy import select

from control.db import session_scope
from control.job_kinds import TeleopReplayParams, TeleopSessionParams
from control.models import Dataset, Episode
from control.vocab import ACTIONS
from control.world import WorldConfig
from worker.jobs.context import JobCancelled, JobContext, JobInterrupted

log = logging.getLogger("worker.teleop")
SCENE_HZ = 25.0  # scene mirror updates per second (the control loop runs at 100 Hz)
PAGE_GONE = "closed: page gone"  # the `stopped` of a session whose page went away
CLOSE_GRACE_S = 3.0  # after a page's close: time for a reload of it to beat again


def free_port(lo: int, hi: int, host: str = "127.0.0.1") -> int:
    """First port in [lo, hi] that can be bound now."""
    for port in range(lo, hi + 1):
        with socket.socket() as s:
            s.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
            try:
                s.bind((host, port))
            except OSError:
                continue
            return port
    raise RuntimeError(f"no free teleop port in {lo}..{hi} (CLAB_TELEOP_PORT_RANGE)")


def start_viser(port_range: tuple[int, int]):  # noqa: ANN201
    import viser

    port = free_port(*port_range)
    server = viser.ViserServer(host="127.0.0.1", port=port, verbose=False)
    # W is z-up; look at the pick area from behind and above the arm bases
    server.scene.set_up_direction("+z")
    server.initial_camera.position = (0.0, -1.1, 1.2)
    server.initial_camera.look_at = (0.0, 0.45, 0.15)
    return server, f"http://127.0.0.1:{server.get_port()}/"


def save_teleop_episode(
    ctx: JobContext,
    name: str,
    episode,  # noqa: ANN001
    thumbnail,  # noqa: ANN001
    world: WorldConfig,
    hardware: dict | None = None,
) -> tuple[int, int]:
    """Append `episode`, recorded in `world`, to the teleop dataset `name` (created if
    missing; an existing one must hold the same world); (dataset id, index). hardware: the
    cell it was recorded on (connection settings, session job): the dataset is then marked
    hardware (its params and its store's attrs), and sim and hardware episodes never mix."""
    from worker.jobs.datasets import _open_store, commit_episode, finalize_stats

    marks = {"hardware": hardware} if hardware else {}
    with session_scope(ctx.sessions) as s:
        ds = s.scalar(select(Dataset).where(Dataset.name == name))
        if ds is None:
            ds = Dataset(
                name=name, kind="teleop", job_id=ctx.job_id or None, params=marks,
                world=world.model_dump(mode="json"),
            )  # fmt: skip
            s.add(ds)
            s.flush()
            ds.store_path = str(Path("datasets") / f"teleop_{ds.id:06d}" / "store.zarr")
        elif ds.kind != "teleop":
            raise ValueError(f"dataset {name!r} is a {ds.kind} dataset, not teleop")
        elif bool((ds.params or {}).get("hardware")) != bool(hardware):
            where = "the real arms" if hardware else "the simulation"
            raise ValueError(f"dataset {name!r} was not recorded on {where}; pick another name")
        elif ds.world and WorldConfig.model_validate(ds.world) != world:
            raise ValueError(f"dataset {name!r} was recorded in another world: {ds.world}")
        ds_id, path = ds.id, ctx.data_dir / ds.store_path
    store = _open_store(path, {"kind": "teleop", **({"hardware": True} if hardware else {})})
    idx = commit_episode(ctx, ds_id, store, episode.data, episode.stream, episode.attrs, thumbnail)
    finalize_stats(ctx, ds_id, store, {})
    return ds_id, idx


class _Stopper:
    """Stop flag shared by the loop and the housekeeping thread, with the reason."""

    def __init__(self) -> None:
        self.event = threading.Event()
        self.reason = ""
        self.error: BaseException | None = None

    def stop(self, reason: str, error: BaseException | None = None) -> None:
        if not self.event.is_set():
            self.reason, self.error = reason, error
            self.event.set()


@dataclass
class PageWatch:
    """Whether the page of a session is still there, from the beat counter the app keeps in
    the job's `live["page"]` (read at most every `read_every_s`) and the viser clients. The
    counter is compared, never a timestamp, so the app's and the worker's clocks never meet.
    A session no page ever beat for (opened through the API) is never reported gone."""

    ctx: JobContext
    timeout_s: float
    read_every_s: float = 1.0
    beats: int | None = None
    seen: float = field(default_factory=time.monotonic)
    closed_seen: float | None = None
    read_at: float = float("-inf")
    is_gone: bool = False

    def gone(self, clients: int, now: float | None = None) -> bool:
        now = time.monotonic() if now is None else now
        if self.is_gone or now - self.read_at < self.read_every_s:
            return self.is_gone
        self.read_at = now
        page = self.ctx.queue.page_state(self.ctx.job_id)
        if page is None:
            return False
        beats = int(page.get("beats", 0))
        if beats != self.beats or clients > 0:
            self.beats, self.seen = beats, now
        if page.get("closed") == beats and clients == 0:
            self.closed_seen = now if self.closed_seen is None else self.closed_seen
        else:
            self.closed_seen = None
        closed = self.closed_seen is not None and now - self.closed_seen >= CLOSE_GRACE_S
        self.is_gone = closed or now - self.seen > self.timeout_s
        return self.is_gone


def _housekeeping(
    ctx: JobContext, stopper: _Stopper, beat, period: float = 0.25
) -> threading.Thread:  # noqa: ANN001
    """Call beat() every `period` s (it reports progress and may ask to stop) until stopped."""

    def loop() -> None:
        while not stopper.event.wait(period):
            try:
                beat()
            except (JobCancelled, JobInterrupted) as err:
                stopper.stop("cancelled", err)
            except Exception as err:  # noqa: BLE001 - end the job with the error
                log.exception("teleop housekeeping failed")
                stopper.stop("error", err)

    t = threading.Thread(target=loop, name=f"teleop-{ctx.job_id}", daemon=True)
    t.start()
    return t


def run_teleop_session(ctx: JobContext, params: TeleopSessionParams) -> dict[str, Any]:
    from worker.sim.cameras import CameraConfig
    from worker.sim.world import make_env
    from worker.teleop.camera_feed import CameraFeed
    from worker.teleop.scene_mirror import SceneMirror
    from worker.teleop.session import TeleopSession
    from worker.teleop.viser_ui import TeleopUI

    cams = CameraConfig(width=params.image_size, height=params.image_size)
    world = params.resolved_world()
    env = make_env(world, images=False)  # the panel's images come from a helper process
    env.reset(seed=params.seed, distribution=params.distribution)
    session = TeleopSession(env)
    server, url = start_viser(ctx.settings.teleop_port_range)
    ctx.set_live({"url": url, "status": "starting"})
    ctx.progress(0.0, f"viser {url} | starting", force=True)
    feed = None
    try:
        s = env.scene
        mirror = SceneMirror(s.client, server, [s.table, s.shelf, s.box, *s.arms])
        if params.cameras and params.camera_hz > 0:
            feed = CameraFeed(s, cams, params.camera_hz)

        def save(ep, name: str) -> str:  # noqa: ANN001
            thumb = feed.images.get("cam_front", (0, None))[1] if feed else None
            ds_id, idx = save_teleop_episode(ctx, name, ep, thumb, world)
            n = len(ep.data[ACTIONS])
            return f"saved episode {idx} ({n} steps) to dataset {name!r} (#{ds_id})"

        ui = TeleopUI(server, session, save, params.dataset_name, feed.names if feed else ())
        stopper = _Stopper()
        watch = PageWatch(ctx, params.heartbeat_timeout_s)

        def beat() -> None:
            ui.refresh(feed.images if feed else None)
            n = len(server.get_clients())
            line = session.status().line()
            ctx.set_live({"url": url, "status": line, "clients": n})
            ctx.progress(0.0, f"viser {url} | {line} | clients {n}")
            if time.monotonic() - session.last_input > params.idle_timeout_s:
                stopper.stop("idle timeout")
            elif watch.gone(n):
                stopper.stop(PAGE_GONE)

        every = max(1, round(session.config.teleop_hz / SCENE_HZ))

        def mirror_hook() -> None:
            if session.stats.ticks % every == 0:
                mirror.capture()

        hooks = [mirror_hook] + ([feed.tick] if feed else [])
        house = _housekeeping(ctx, stopper, beat)

        def publish() -> None:
            mirror.publish()
            ui.follow()

        publisher = _housekeeping(ctx, stopper, publish, 1.0 / SCENE_HZ)
        session.run(stopper.event.is_set, hooks)
        stopper.stop("loop ended")
        house.join(timeout=10)
        publisher.join(timeout=10)
        if stopper.error is not None:
            raise stopper.error
        d = np.asarray(session.stats.durations)
        return {
            "url": url, "stopped": stopper.reason, "ticks": session.stats.ticks,
            "late_ticks": session.stats.late, "resyncs": session.stats.resyncs,
            "iteration_ms_p50": float(np.percentile(d, 50) * 1e3) if d.size else None,
            "iteration_ms_p99": float(np.percentile(d, 99) * 1e3) if d.size else None,
        }  # fmt: skip
    finally:
        if feed is not None:
            feed.close()
        server.stop()
        env.close()


def load_episode(ctx: JobContext, episode_id: int) -> tuple[dict, dict, str]:
    """(data, attrs, title) of one stored episode, from its dataset's store."""
    from control.datasets import store_index
    from worker.data.catalog import store_path
    from worker.data.store import EpisodeStore

    with session_scope(ctx.sessions) as s:
        ep = s.get(Episode, episode_id)
        if ep is None:
            raise LookupError(f"episode {episode_id} not found")
        path, i = store_path(ctx.data_dir, ep.dataset), store_index(ep)
        title = f"{ep.dataset.name} · episode {ep.index}"
    store = EpisodeStore.open(path, mode="r")
    return store.episode(i), store.episode_attrs(i), title


def load_trial(ctx: JobContext, trial_id: int) -> tuple[dict, dict, str]:
    """(replay data, attrs, title) of one evaluation trial from its artifact (record.py)."""
    import json

    from control.models import EvalTrial
    from worker.teleop.replay import trial_replay_data

    with session_scope(ctx.sessions) as s:
        trial = s.get(EvalTrial, trial_id)
        if trial is None or not trial.artifact_path:
            raise LookupError(f"trial {trial_id} not found or has no artifact")
        rel, title = trial.artifact_path, f"evaluation #{trial.run_id} · trial {trial.index}"
    root = ctx.data_dir.resolve()
    npz = (root / rel).resolve()
    if root not in npz.parents:
        raise LookupError(f"trial {trial_id}: artifact path escapes the data dir")
    with np.load(npz, allow_pickle=False) as z:
        arrays = {k: z[k] for k in z.files}
    meta_path = npz.with_suffix(".json")
    meta = json.loads(meta_path.read_text()) if meta_path.exists() else {}
    return trial_replay_data(arrays), {"outcome": {"outcome": meta.get("outcome")}}, title


def load_session_log(ctx: JobContext, job_id: int, hz: float = 50.0) -> tuple[dict, dict, str]:
    """(replay data, attrs, title) of a hardware session's LCM log: the measured joints and
    finger separations, decoded with the generated Drake types, at `hz`."""
    from control.job_kinds import HardwareSessionParams, hardware_log_name, hardware_series_name
    from control.models import Job
    from worker.hardware import session_log
    from worker.hardware.session_series import write_series
    from worker.teleop.replay import session_replay_data

    with session_scope(ctx.sessions) as s:
        job = s.get(Job, job_id)
        if job is None or job.kind != HardwareSessionParams.kind:
            raise LookupError(f"job {job_id} is not a hardware session")
        fields = HardwareSessionParams.model_fields
        defaults = {k: fields[k].default for k in ("suffix_left", "suffix_right",
                                                    "status_timeout_ms")}  # fmt: skip
        given = {**defaults, **(job.params or {})}  # as stored, however old
    suffixes = (given["suffix_left"], given["suffix_right"])
    path = ctx.data_dir / hardware_log_name(job_id)
    if not path.exists():
        raise LookupError(f"hardware session {job_id} has no LCM log ({path.name})")
    if not (ctx.data_dir / hardware_series_name(job_id)).exists():  # a session that never ended
        write_series(ctx.data_dir, job_id, suffixes, float(given["status_timeout_ms"]))
    traj = session_log.measured_trajectory(session_log.read(path, suffixes), suffixes, hz)
    title = f"hardware session #{job_id} · LCM log, measured joints"
    return session_replay_data(traj), {"policy_hz": hz}, title


def run_teleop_replay(ctx: JobContext, params: TeleopReplayParams) -> dict[str, Any]:
    from worker.teleop.replay import EpisodeReplay

    if params.trial_id is not None:
        data, attrs, title = load_trial(ctx, params.trial_id)
    elif params.session_job_id is not None:
        data, attrs, title = load_session_log(ctx, params.session_job_id)
    else:
        data, attrs, title = load_episode(ctx, params.episode_id)
    server, url = start_viser(ctx.settings.teleop_port_range)
    ctx.set_live({"url": url, "status": f"replay {title}"})
    ctx.progress(0.0, f"viser {url} | replay {title}", force=True)
    replay = None
    try:
        replay = EpisodeReplay(server, data, attrs, title)
        stopper = _Stopper()
        last_client = [time.monotonic()]
        watch = PageWatch(ctx, params.heartbeat_timeout_s)

        def beat() -> None:
            clients = len(server.get_clients())
            if clients:
                last_client[0] = time.monotonic()
            elif time.monotonic() - last_client[0] > params.idle_timeout_s:
                stopper.stop("idle timeout")
            if watch.gone(clients):
                stopper.stop(PAGE_GONE)
            status = f"replay {title} | step {replay.shown}"
            ctx.set_live({"url": url, "status": status, **replay.live()})  # step, t: the cursor
            ctx.progress(0.0, f"viser {url} | {status}")

        house = _housekeeping(ctx, stopper, beat)
        replay.run(stopper.event.is_set)
        house.join(timeout=10)
        if stopper.error is not None:
            raise stopper.error
        return {"url": url, "stopped": stopper.reason, "episode_id": params.episode_id,
                "trial_id": params.trial_id, "session_job_id": params.session_job_id}  # fmt: skip
    finally:
        server.stop()
        if replay is not None:
            replay.close()
