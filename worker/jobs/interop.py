"""`export_lerobot`, `import_lerobot` and `export_episode_video`: data that leaves the tool and
comes back (docs/specs/lerobot_v3.md).

Exports are written under ``<data dir>/exports/job_<id>/`` (folder, then a zip of it, each
published by a rename) and the job's result names the file the API serves as its artifact
(``GET /api/jobs/{id}/artifact``). An import checks the layout first and fails naming every
problem; its episodes enter the DB the way generated ones do (store first, then rows).
"""

from __future__ import annotations

import os
import re
import shutil
import zipfile
from pathlib import Path
from typing import Any

import numpy as np

from control.datasets import store_index
from control.db import session_scope
from control.job_kinds import ExportEpisodeVideoParams, ExportLerobotParams, ImportLerobotParams
from control.models import Dataset, Episode
from control.vocab import ACTIONS, OBS_JOINTS, TELEOP_LOCK
from control.world import WorldConfig, resolve_world
from worker.data import artifacts
from worker.data.catalog import open_dataset, store_path
from worker.data.lerobot_check import check_layout
from worker.data.lerobot_v3 import INFO, ExportOptions, export_lerobot, import_lerobot, read_json
from worker.data.store import EpisodeStore, is_image_key
from worker.data.video import tile, write_video
from worker.jobs.context import JobContext
from worker.jobs.datasets import _dataset_for_job, _reconcile, finalize_stats


def job_dir(ctx: JobContext) -> Path:
    return ctx.data_dir / "exports" / f"job_{ctx.job_id:06d}"


def _slug(name: str) -> str:
    return re.sub(r"[^A-Za-z0-9_.-]+", "-", name).strip("-.") or "dataset"


def fps_of(world: dict[str, Any] | None) -> int:
    """LeRobot's fps is an int: the dataset world's policy rate, which must be whole."""
    hz = WorldConfig.model_validate(world).rates.policy_hz if world else 10.0
    if abs(hz - round(hz)) > 1e-9:
        raise ValueError(f"policy rate {hz} Hz is not a whole number of frames per second")
    return int(round(hz))


def _zip_folder(folder: Path, archive: Path) -> None:
    """`folder` as `archive` (entries under the folder's name), published by a rename."""
    tmp = archive.with_name(f".{archive.name}.tmp-{os.getpid()}")
    with zipfile.ZipFile(tmp, "w", compression=zipfile.ZIP_STORED) as z:
        for p in sorted(folder.rglob("*")):
            if p.is_file():
                z.write(p, Path(folder.name) / p.relative_to(folder))
    os.replace(tmp, archive)


def run_export_lerobot(ctx: JobContext, params: ExportLerobotParams) -> dict[str, Any]:
    with session_scope(ctx.sessions) as s:
        ds, view, rows = open_dataset(s, ctx.data_dir, params.dataset_id)
        name, world = ds.name, ds.world
        labels = [
            {"outcome_manual": e.outcome_manual, "include": e.include, "tags": list(e.tags or []),
             "note": e.note or ""}
            for e in rows
        ]  # fmt: skip
        attrs = {"name": ds.name, "kind": ds.kind, "dataset_id": ds.id, "world": ds.world}
    out_root = job_dir(ctx)
    shutil.rmtree(out_root, ignore_errors=True)  # a retried job starts over
    folder = out_root / f"{_slug(name)}-lerobot-v3"
    options = ExportOptions(fps=fps_of(world), task=params.task, video_codec=params.video_codec)

    def progress(fraction: float, message: str) -> None:
        ctx.progress(0.9 * fraction, message)

    summary = export_lerobot(view, folder, options, attrs, progress, labels)
    ctx.progress(0.92, "checking the layout", force=True)
    check_layout(folder)  # an export that the checker refuses is a failed job
    archive = folder.with_suffix(".zip")
    _zip_folder(folder, archive)
    return {
        "source_dataset_id": params.dataset_id,
        **summary,
        "fps": options.fps,
        "valid": True,
        "folder": str(folder.relative_to(ctx.data_dir)),
        "artifact": str(archive.relative_to(ctx.data_dir)),
        "bytes": archive.stat().st_size,
    }


def _layout_root(ctx: JobContext, source: str) -> Path:
    """The folder holding meta/info.json: `source` itself, or what a zip unpacks to."""
    base = ctx.data_dir.resolve()
    path = (base / source).resolve()
    if base not in path.parents:
        raise ValueError(f"source: {source!r} is not inside the data dir")
    if not path.exists():
        raise ValueError(f"source: {source!r} does not exist under the data dir")
    if path.is_file():
        if not zipfile.is_zipfile(path):
            raise ValueError(f"source: {source!r} is neither a folder nor a zip")
        dest = ctx.data_dir / "imports" / f"job_{ctx.job_id:06d}"
        shutil.rmtree(dest, ignore_errors=True)
        with zipfile.ZipFile(path) as z:
            for member in z.namelist():  # no absolute paths, no way out of dest
                target = (dest / member).resolve()
                if dest.resolve() not in target.parents and target != dest.resolve():
                    raise ValueError(f"source: zip member {member!r} escapes the folder")
            z.extractall(dest)
        path = dest
    if (path / INFO).is_file():
        return path
    inner = [p for p in path.iterdir() if (p / INFO).is_file()]
    if len(inner) == 1:
        return inner[0]
    raise ValueError(f"source: no {INFO} in {source!r} or in one folder directly inside it")


def _import_world(info: dict[str, Any], params: ImportLerobotParams) -> WorldConfig:
    stored = ((info.get("constraint_lab") or {}).get("dataset_attrs") or {}).get("world")
    return WorldConfig.model_validate(stored) if stored else resolve_world(params.world)


def _side_files(store: EpisodeStore, i: int, hz: float) -> dict[str, Any]:
    """Plot summary and thumbnail of an imported episode, where its keys allow."""
    from worker.data.stats import episode_summary, episode_transport_error

    keys = set(store.keys)
    attrs = store.episode_attrs(i)
    extra: dict[str, Any] = {}
    if {ACTIONS, OBS_JOINTS, TELEOP_LOCK} <= keys:
        data = store.episode(i, [ACTIONS, OBS_JOINTS, TELEOP_LOCK])
        if np.asarray(data[ACTIONS]).shape[1] >= 14 and np.asarray(data[OBS_JOINTS]).shape[1] == 14:
            artifacts.save_summary(store.path, i, episode_summary(data, attrs, hz))
            if "transport_error" not in attrs:
                extra["transport_error"] = episode_transport_error(data)
    cams = sorted(k for k in keys if is_image_key(k))
    if cams:
        start, _ = store.episode_range(i)
        artifacts.save_thumbnail(store.path, i, store.array(cams[0])[start])
    return extra


def run_import_lerobot(ctx: JobContext, params: ImportLerobotParams) -> dict[str, Any]:
    root = _layout_root(ctx, params.source)
    ctx.progress(0.02, "checking the layout", force=True)
    check_layout(root)  # LayoutError names every problem
    info = read_json(root / INFO)
    world = _import_world(info, params)
    dataset_id, path = _dataset_for_job(
        ctx, params.name, "imported", params.model_dump(), world=world
    )
    if not (path / "zarr.json").exists():  # a retry after the store was published reuses it
        path.parent.mkdir(parents=True, exist_ok=True)
        import_lerobot(root, path, lambda f, m: ctx.progress(0.05 + 0.85 * f, m))
    store = EpisodeStore.open(path, mode="a")
    hz = float(info["fps"])
    for i in range(store.n_episodes):
        extra = _side_files(store, i, hz)
        if extra:
            store.update_episode_attrs(i, **extra)
    _reconcile(ctx, dataset_id, store)
    stats = finalize_stats(ctx, dataset_id, store, {"imported_from": params.source})
    return {"dataset_id": dataset_id, "episodes": store.n_episodes, "stats": stats}


def run_export_episode_video(ctx: JobContext, params: ExportEpisodeVideoParams) -> dict[str, Any]:
    with session_scope(ctx.sessions) as s:
        ep = s.get(Episode, params.episode_id)
        ds = s.get(Dataset, ep.dataset_id)
        path, index, world = store_path(ctx.data_dir, ds), store_index(ep), ds.world
        label = f"{ds.name} episode {ep.index}"
        ep_index = ep.index
        dataset_id = ds.id
    store = EpisodeStore.open(path, mode="r")
    cams = sorted(k for k in store.keys if is_image_key(k))
    if not cams:
        raise ValueError(
            f"{label}: the dataset records no camera images (state observations); "
            "generate it with obs mode 'image' to export video"
        )
    data = store.episode(index, cams)
    frames = tile([np.asarray(data[c]) for c in cams])
    if frames.shape[1] % 2 or frames.shape[2] % 2:  # yuv420p needs even sizes
        frames = np.pad(
            frames, ((0, 0), (0, frames.shape[1] % 2), (0, frames.shape[2] % 2), (0, 0))
        )
    out = job_dir(ctx) / f"{_slug(label)}.mp4"
    write_video(out, frames, fps_of(world), "h264")
    return {
        "episode_id": params.episode_id,
        "source_dataset_id": dataset_id,
        "episode_index": ep_index,
        "cameras": cams,
        "frames": len(frames),
        "artifact": str(out.relative_to(ctx.data_dir)),
        "bytes": out.stat().st_size,
    }
