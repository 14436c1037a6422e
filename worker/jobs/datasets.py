"""`generate_demos` and `perturb_dataset`: produce episodes into a zarr store, one DB row each.

Crash consistency: an episode's side files are written first, then it is appended to the
store (atomic: its `episode_ends` entry is the commit point), then its DB row is inserted. A
retried job (its worker died) opens the store in append mode, which drops any torn append,
inserts rows for committed episodes the DB has not seen, and continues where it stopped.
"""

from __future__ import annotations

from collections.abc import Iterator
from pathlib import Path
from typing import Any

import numpy as np
from sqlalchemy import select

from control.datasets import dataset_stats
from control.db import session_scope
from control.job_kinds import GenerateDemosParams, PerturbDatasetParams
from control.models import Dataset, Episode
from control.vocab import ACTIONS
from control.world import CameraWorld, WorldConfig
from worker.data import artifacts
from worker.data.stats import episode_summary, episode_transport_error
from worker.data.store import EpisodeStore
from worker.jobs.context import JobContext


def episode_seed(base_seed: int, k: int) -> int:
    """Per-episode seed: distinct, reproducible, independent of how many processes ran."""
    return int(np.random.SeedSequence([base_seed, k]).generate_state(1)[0] & 0x7FFFFFFF)


def stored_world(ds: Dataset) -> WorldConfig:
    """The world a dataset's episodes were recorded in (every row holds one since 0002)."""
    if not ds.world:
        raise ValueError(f"dataset {ds.id} has no world recorded")
    return WorldConfig.model_validate(ds.world)


def _dataset_for_job(
    ctx: JobContext, name: str, kind: str, params: dict, *, world: WorldConfig, parent_id=None
):  # noqa: ANN001, ANN202
    """The job's dataset row (created on first run, reused on a retry) and its store path."""
    rel = Path("datasets") / f"job_{ctx.job_id:06d}" / "store.zarr"
    with session_scope(ctx.sessions) as s:
        ds = s.scalar(select(Dataset).where(Dataset.job_id == ctx.job_id))
        if ds is None:
            ds = Dataset(
                name=name,
                kind=kind,
                job_id=ctx.job_id,
                parent_id=parent_id,
                store_path=str(rel),
                params=params,
                world=world.model_dump(mode="json"),
            )
            s.add(ds)
            s.flush()
        return ds.id, ctx.data_dir / rel


def _open_store(path: Path, attrs: dict[str, Any]) -> EpisodeStore:
    if (path / "zarr.json").exists():
        return EpisodeStore.open(path, mode="a")
    path.parent.mkdir(parents=True, exist_ok=True)
    return EpisodeStore.create(path, attrs)


def _reconcile(ctx: JobContext, dataset_id: int, store: EpisodeStore) -> None:
    """Insert DB rows for committed store episodes that have none (a crash between the
    store commit and the DB insert); drop rows that point past the store (cannot normally
    happen, but the store is what holds the data)."""
    with session_scope(ctx.sessions) as s:
        rows = {
            e.index: e for e in s.scalars(select(Episode).where(Episode.dataset_id == dataset_id))
        }
        for idx, ep in rows.items():
            if idx >= store.n_episodes:
                s.delete(ep)
        for i in range(store.n_episodes):
            if i not in rows:
                s.add(_episode_row(dataset_id, i, _length(store, i), store.episode_attrs(i)))


def _length(store: EpisodeStore, i: int) -> int:
    a, b = store.episode_range(i)
    return b - a


def _episode_row(dataset_id: int, index: int, length: int, attrs: dict[str, Any]) -> Episode:
    """The DB row of a stored episode. A demonstration that failed (outcome other than I) is
    kept for inspection but excluded from training views, as the study trains on successful
    demonstrations only; relabelling it on the dataset page re-includes it. An imported
    episode's `labels` (what a user set before the export) are restored."""
    outcome = (attrs.get("outcome") or {}).get("outcome")
    tags = ["push"] if attrs.get("pushed") else []
    if attrs.get("perturbation"):
        tags.append(f"eta={attrs['perturbation']['eta']}")
    keep = {
        k: attrs[k]
        for k in ("distribution", "box_start", "pushed", "lock_intervals", "perturbation",
                  "source_episode", "transport_error", "duration")
        if k in attrs
    }  # fmt: skip
    labels = attrs.get("labels") or {}
    return Episode(
        dataset_id=dataset_id,
        index=index,
        length=length,
        seed=attrs.get("seed"),
        outcome_auto=outcome,
        outcome_manual=labels.get("outcome_manual"),
        include=labels.get("include", outcome in (None, "I")),
        tags=labels.get("tags", tags),
        note=labels.get("note", ""),
        attrs={**keep, "store_index": index},
    )


def commit_episode(
    ctx: JobContext,
    dataset_id: int,
    store: EpisodeStore,
    data: dict[str, np.ndarray],
    stream: dict[str, np.ndarray],
    attrs: dict[str, Any],
    thumbnail: np.ndarray | None,
) -> int:
    """Side files, then the store append (commit point), then the DB row."""
    i = store.n_episodes
    hz = float(attrs.get("policy_hz", 10.0))
    attrs = {**attrs, "transport_error": episode_transport_error(data)}
    artifacts.save_stream(store.path, i, stream)
    artifacts.save_summary(store.path, i, episode_summary(data, attrs, hz))
    if thumbnail is not None:
        artifacts.save_thumbnail(store.path, i, thumbnail)
    idx = store.append_episode(data, attrs)
    with session_scope(ctx.sessions) as s:
        s.add(_episode_row(dataset_id, idx, len(data[ACTIONS]), attrs))
    return idx


def finalize_stats(ctx: JobContext, dataset_id: int, store: EpisodeStore, extra: dict) -> dict:
    attrs = [store.episode_attrs(i) for i in range(store.n_episodes)]
    stats = dataset_stats(
        [_length(store, i) for i in range(store.n_episodes)],
        [(a.get("outcome") or {}).get("outcome") for a in attrs],
        [a.get("transport_error", {}) for a in attrs],
    ).model_dump(mode="json")
    stats.update(extra)
    with session_scope(ctx.sessions) as s:
        s.get(Dataset, dataset_id).stats = stats
    return stats


# ---- generate_demos --------------------------------------------------------------------------


def _demo_worker_init(world_json: dict) -> None:
    import torch  # noqa: F401 - keep BLAS threads from fighting the sim

    global _DEMO  # the pool process's own env, reused across its episodes
    _DEMO = _make_demonstrator(WorldConfig.model_validate(world_json))


def _thumbnail_world(world: WorldConfig) -> WorldConfig:
    """`world` with a camera to render thumbnails from when it records no images (cameras
    are not simulated: they change no trajectory)."""
    return world if world.cameras is not None else world.with_cameras(CameraWorld())


def _make_demonstrator(world: WorldConfig):  # noqa: ANN202
    from worker.demos.expert import Demonstrator, ExpertConfig
    from worker.sim.world import make_env

    env = make_env(_thumbnail_world(world))
    return Demonstrator(env, ExpertConfig(images=world.cameras is not None))


def _run_demo(demo, seed: int, distribution: str) -> tuple[dict, dict, dict, np.ndarray]:  # noqa: ANN001
    ep = demo.run(seed=seed, distribution=distribution)
    rgb = demo.env.cameras.render("cam_front")[0] if demo.env.cameras else None
    return ep.data, ep.stream, ep.attrs, rgb


def _run_demo_in_pool(args: tuple[int, str]) -> tuple[dict, dict, dict, np.ndarray]:
    return _run_demo(_DEMO, *args)


def _episodes(params: GenerateDemosParams, seeds: list[int]) -> Iterator[tuple]:
    """Demonstrations in seed order, from this process or a pool of `processes`."""
    world = params.dataset_world()
    if params.processes == 1 or len(seeds) <= 1:
        demo = _make_demonstrator(world)
        try:
            for seed in seeds:
                yield _run_demo(demo, seed, params.distribution)
        finally:
            demo.env.close()
        return
    import multiprocessing as mp

    ctx = mp.get_context("spawn")
    with ctx.Pool(params.processes, _demo_worker_init, (world.model_dump(mode="json"),)) as pool:
        yield from pool.imap(_run_demo_in_pool, [(s, params.distribution) for s in seeds])


def run_generate_demos(ctx: JobContext, params: GenerateDemosParams) -> dict[str, Any]:
    world = params.dataset_world()
    dataset_id, path = _dataset_for_job(
        ctx, params.name, "scripted", params.model_dump(), world=world
    )
    store = _open_store(path, {"kind": "scripted", "params": params.model_dump()})
    _reconcile(ctx, dataset_id, store)
    start = store.n_episodes
    seeds = [episode_seed(params.seed, k) for k in range(start, params.n_episodes)]
    ctx.progress(start / params.n_episodes, f"{start}/{params.n_episodes} episodes", force=True)
    for k, (data, stream, attrs, rgb) in enumerate(_episodes(params, seeds), start=start):
        commit_episode(ctx, dataset_id, store, data, stream, attrs, rgb)
        outcome = attrs["outcome"]["outcome"]
        ctx.progress((k + 1) / params.n_episodes, f"{k + 1}/{params.n_episodes} ({outcome})")
    stats = finalize_stats(ctx, dataset_id, store, {"resumed_at": start or None})
    return {"dataset_id": dataset_id, "episodes": store.n_episodes, "stats": stats}


# ---- perturb_dataset -------------------------------------------------------------------------


def run_perturb_dataset(ctx: JobContext, params: PerturbDatasetParams) -> dict[str, Any]:
    from control.datasets import store_index
    from worker.data.catalog import open_dataset
    from worker.demos.perturb import regenerate
    from worker.sim.world import make_env

    with session_scope(ctx.sessions) as s:
        src_ds, src_view, src_rows = open_dataset(s, ctx.data_dir, params.source_dataset_id)
        src_indices = [store_index(e) for e in src_rows]
        world = stored_world(src_ds)
    src_store = src_view.parent
    dataset_id, path = _dataset_for_job(
        ctx, params.name, "perturbed", params.model_dump(), parent_id=src_ds.id, world=world
    )
    store = _open_store(path, {"kind": "perturbed", "params": params.model_dump()})
    _reconcile(ctx, dataset_id, store)
    done = {store.episode_attrs(i).get("source_episode") for i in range(store.n_episodes)}
    env = make_env(_thumbnail_world(world))
    images = world.cameras is not None
    retried, dropped, skipped, attempts_total = 0, [], [], 0
    n = len(src_indices)
    try:
        for j, si in enumerate(src_indices):
            if si in done:
                continue
            attrs = src_store.episode_attrs(si)
            if (attrs.get("outcome") or {}).get("outcome") != "I":
                skipped.append(si)  # only successful demonstrations are perturbed
                continue
            data = src_store.episode(si)
            stream = artifacts.load_stream(src_store.path, si)
            kept = None
            # eta = 0 replays the source exactly: a retry could only repeat it
            retries = params.max_retries if params.eta > 0 else 0
            for attempt in range(retries + 1):
                attempts_total += 1
                rng = np.random.default_rng([params.seed, si, attempt])
                out = regenerate(env, data, stream, attrs, params.eta, params.alpha, params.arm,
                                 rng, images, params.smoothing_s)  # fmt: skip
                ctx.check()
                if out[2]["outcome"]["outcome"] == "I":
                    kept = out
                    break
            if kept is None:
                dropped.append(si)
            else:
                retried += attempt > 0
                p_data, p_stream, p_attrs = kept
                p_attrs["perturbation"]["attempts"] = attempt + 1
                p_attrs.update(source_episode=si, source_dataset=src_ds.id)
                rgb = env.cameras.render("cam_front")[0] if env.cameras else None
                commit_episode(ctx, dataset_id, store, p_data, p_stream, p_attrs, rgb)
            ctx.progress((j + 1) / n, f"{j + 1}/{n} source episodes, {len(dropped)} dropped")
    finally:
        env.close()
    report = {"eta": params.eta, "retried": retried, "dropped": dropped,
              "skipped_unsuccessful_sources": skipped,
              "regenerations": attempts_total}  # fmt: skip
    if store.n_episodes == 0:  # a "success" with nothing in it says so (the pages show it)
        tries = params.max_retries + 1 if params.eta > 0 else 1
        why = [f"{len(dropped)} dropped after {tries} tries each"] if dropped else []
        why += [f"{len(skipped)} skipped (not successful demonstrations)"] if skipped else []
        hint = (
            f"; try a smaller eta than {params.eta} or a firmer world "
            f"(this one grips with {world.grip_force_n:g} N)"
            if dropped
            else ""
        )
        report["warning"] = f"0 episodes kept of {n} source episodes: {', '.join(why)}{hint}"
    stats = finalize_stats(ctx, dataset_id, store, {"perturbation": report})
    out = {"dataset_id": dataset_id, "episodes": store.n_episodes, "stats": stats}
    return {**out, "warning": report["warning"]} if "warning" in report else out
