"""/api/datasets and /api/episodes: browse datasets, edit labels, derive subset views.

Generation and perturbation are jobs (POST /api/jobs); a subset is only rows (the view onto the
parent's store is resolved by the worker), so the app creates it directly.
"""

from __future__ import annotations

import shutil
from pathlib import Path
from typing import Annotated

from fastapi import APIRouter, Query, Response
from fastapi import Path as PathParam
from fastapi.responses import FileResponse
from sqlalchemy import func, select
from sqlalchemy.exc import IntegrityError

from app.deps import SessionDep, SettingsDep
from app.errors import problem, responses
from app.schemas import (
    DatasetDetail,
    DatasetPublic,
    EpisodeFramesPublic,
    EpisodeLabels,
    EpisodePublic,
    SubsetCreate,
)
from control.datasets import choose_subset, make_subset, store_index
from control.db import ROW_ID_MAX
from control.frames import FrameError, encode_png, episode_frames, read_frame
from control.job_kinds import JOB_KINDS
from control.models import Dataset, Episode, Job, Policy, Study, listed
from control.queue import ACTIVE_STATES, FAILED_KEY, dataset_name_taken

router = APIRouter(prefix="/api", tags=["datasets"])
DatasetId = Annotated[int, PathParam(ge=1, le=ROW_ID_MAX)]
EpisodeId = Annotated[int, PathParam(ge=1, le=ROW_ID_MAX)]


def _dataset_or_404(session: SessionDep, dataset_id: int) -> Dataset:
    ds = session.get(Dataset, dataset_id)
    if ds is None:
        raise problem(404, f"dataset {dataset_id} not found", ["path", "dataset_id"])
    return ds


def _episode_or_404(session: SessionDep, episode_id: int) -> Episode:
    ep = session.get(Episode, episode_id)
    if ep is None:
        raise problem(404, f"episode {episode_id} not found", ["path", "episode_id"])
    return ep


def dataset_public(session: SessionDep, ds: Dataset) -> DatasetPublic:
    n = session.scalar(select(func.count(Episode.id)).where(Episode.dataset_id == ds.id)) or 0
    out = DatasetPublic.model_validate(ds)
    out.n_episodes = int(n)
    return out


@router.get("/datasets", response_model=list[DatasetPublic])
def list_datasets(
    session: SessionDep,
    archived: Annotated[bool, Query(description="include archived datasets")] = False,
) -> list[DatasetPublic]:
    rows = session.scalars(listed(Dataset, archived))
    return [dataset_public(session, d) for d in rows]


@router.get("/datasets/{dataset_id}", response_model=DatasetDetail, responses=responses(404))
def get_dataset(dataset_id: DatasetId, session: SessionDep) -> DatasetDetail:
    ds = _dataset_or_404(session, dataset_id)
    base = dataset_public(session, ds)
    episodes = [EpisodePublic.model_validate(e) for e in ds.episodes]
    return DatasetDetail(**base.model_dump(), episodes=episodes)


@router.post(
    "/datasets/{dataset_id}/subset",
    response_model=DatasetPublic,
    status_code=201,
    responses=responses(404, 409),
)
def create_subset(dataset_id: DatasetId, body: SubsetCreate, session: SessionDep) -> DatasetPublic:
    """A dataset name that exists (in any case) or that a pending job reserved is a 409.
    The name is checked again after the INSERT (SQLite then holds the write lock), so two
    racing requests cannot both take it; the commit happens here, in the request's thread."""
    parent = _dataset_or_404(session, dataset_id)
    taken = problem(409, f"a dataset named {body.name!r} exists", ["body", "name"])
    if dataset_name_taken(session, body.name):
        raise taken
    kept = [e for e in parent.episodes if e.include]
    if body.n > len(kept):
        raise problem(422, f"parent has only {len(kept)} included episodes", ["body", "n"])
    chosen = [kept[i] for i in choose_subset(range(len(kept)), body.n, body.mode, body.seed)]
    params = {"mode": body.mode, "n": body.n, "seed": body.seed}
    try:
        subset = make_subset(session, parent, chosen, body.name, params)
    except IntegrityError as err:  # the exact name, committed by a racing request
        session.rollback()
        raise taken from err
    if dataset_name_taken(session, body.name, except_dataset=subset.id):
        session.rollback()
        raise taken
    out = dataset_public(session, subset)
    session.commit()
    return out


def dependants(session: SessionDep, ds: Dataset) -> list[str]:
    """What would break if `ds` went away, each named: subsets and perturbations of it,
    policies trained on it, queued or running jobs that read it, the study that made it."""
    out = [
        f"{c.kind} dataset {c.id} {c.name!r}"
        for c in session.scalars(select(Dataset).where(Dataset.parent_id == ds.id))
    ]
    out += [
        f"policy {p.id} {p.name!r}"
        for p in session.scalars(select(Policy).where(Policy.dataset_id == ds.id))
    ]
    active = session.scalars(select(Job).where(Job.state.in_(ACTIVE_STATES)))
    for job in active:
        schema = JOB_KINDS.get(job.kind)
        fields = [
            f for f, table in (schema.references if schema else {}).items() if table == "datasets"
        ]
        params = job.params or {}
        ids = [params.get(f) for f in fields] + list(params.get("level_dataset_ids") or [])
        if ds.id in ids and job.id != ds.job_id:
            out.append(f"{job.state} job {job.id} ({job.kind})")
    made_by = session.get(Job, ds.job_id) if ds.job_id else None
    if made_by is not None and made_by.study_id is not None:
        study = session.get(Study, made_by.study_id)
        out.append(f"study {made_by.study_id} {study.name if study else ''!r}")
    return out


@router.delete(
    "/datasets/{dataset_id}",
    status_code=204,
    responses=responses(404, 409),
    response_class=Response,
)
def delete_dataset(
    dataset_id: DatasetId,
    session: SessionDep,
    settings: SettingsDep,
    confirm: Annotated[
        bool, Query(description="required for a dataset whose job succeeded")
    ] = False,
) -> Response:
    """Remove a dataset: its rows, and its store unless another dataset's rows point at it
    (a subset shares its parent's store). Refused (409, naming them) while anything depends
    on it; what a failed job left behind goes without `confirm`, anything else needs it."""
    ds = _dataset_or_404(session, dataset_id)
    job = session.get(Job, ds.job_id) if ds.job_id else None
    if job is not None and job.state in ACTIVE_STATES:
        raise problem(409, f"its job {job.id} is still {job.state}", ["path", "dataset_id"])
    users = dependants(session, ds)
    if users:
        msg = f"dataset {ds.id} {ds.name!r} is used by " + ", ".join(users)
        raise problem(409, msg, ["path", "dataset_id"])
    failed = FAILED_KEY in (ds.params or {}) or (job is not None and job.state == "failed")
    if not failed and not confirm:
        n = len(ds.episodes)
        msg = f"dataset {ds.id} {ds.name!r} holds {n} episodes: delete it with confirm=true"
        raise problem(409, msg, ["query", "confirm"])
    shared = session.scalar(
        select(func.count(Dataset.id)).where(
            Dataset.store_path == ds.store_path, Dataset.id != ds.id
        )
    )
    store = (settings.data_dir / ds.store_path).resolve() if ds.store_path and not shared else None
    session.delete(ds)
    session.commit()
    root = settings.data_dir.resolve()
    if store is not None and root in store.parents and store.exists():
        shutil.rmtree(store.parent if store.name == "store.zarr" else store, ignore_errors=True)
    return Response(status_code=204)


@router.get(
    "/datasets/{dataset_id}/episodes", response_model=list[EpisodePublic], responses=responses(404)
)
def list_episodes(dataset_id: DatasetId, session: SessionDep) -> list[EpisodePublic]:
    ds = _dataset_or_404(session, dataset_id)
    return [EpisodePublic.model_validate(e) for e in ds.episodes]


@router.get("/episodes/{episode_id}", response_model=EpisodePublic, responses=responses(404))
def get_episode(episode_id: EpisodeId, session: SessionDep) -> EpisodePublic:
    return EpisodePublic.model_validate(_episode_or_404(session, episode_id))


@router.patch("/episodes/{episode_id}", response_model=EpisodePublic, responses=responses(404))
def edit_labels(episode_id: EpisodeId, body: EpisodeLabels, session: SessionDep) -> EpisodePublic:
    ep = _episode_or_404(session, episode_id)
    for field in body.model_fields_set:
        setattr(ep, field, getattr(body, field))
    session.commit()  # in this thread: the write lock is never held while waiting for one
    return EpisodePublic.model_validate(ep)


def _store_root(settings: SettingsDep, ep: Episode, session: SessionDep) -> Path:
    """The store the episode's dataset points at (a subset: its parent's)."""
    ds = session.get(Dataset, ep.dataset_id)
    if ds is None or not ds.store_path:
        raise problem(404, "episode has no store", ["path", "episode_id"])
    return (settings.data_dir / ds.store_path).resolve()


def _artifact(settings: SettingsDep, ep: Episode, session: SessionDep, name: str) -> Path:
    """Path of a per-episode artifact the worker wrote next to the store (ids only: no
    user-supplied path component reaches the filesystem)."""
    root = _store_root(settings, ep, session)
    path = root / "artifacts" / f"{store_index(ep):06d}" / name
    if not path.is_file():
        raise problem(404, f"{name} not available for episode {ep.id}", ["path", "episode_id"])
    return path


@router.get(
    "/episodes/{episode_id}/summary.json", response_class=FileResponse, responses=responses(404)
)
def episode_summary(episode_id: EpisodeId, session: SessionDep, settings: SettingsDep):  # noqa: ANN201
    ep = _episode_or_404(session, episode_id)
    return FileResponse(_artifact(settings, ep, session, "summary.json"))


@router.get(
    "/episodes/{episode_id}/thumbnail.png", response_class=FileResponse, responses=responses(404)
)
def episode_thumbnail(episode_id: EpisodeId, session: SessionDep, settings: SettingsDep):  # noqa: ANN201
    ep = _episode_or_404(session, episode_id)
    return FileResponse(_artifact(settings, ep, session, "thumbnail.png"), media_type="image/png")


Camera = Annotated[
    str, PathParam(pattern=r"^cam_[a-z0-9_]{1,40}$", description="an image key, e.g. cam_front")
]
FrameIndex = Annotated[int, PathParam(ge=0, le=10_000_000, description="0-based, per episode")]


@router.get(
    "/episodes/{episode_id}/frames", response_model=EpisodeFramesPublic, responses=responses(404)
)
def episode_cameras(
    episode_id: EpisodeId, session: SessionDep, settings: SettingsDep
) -> EpisodeFramesPublic:
    """Which cameras the episode recorded and how many frames each has (the scrubber's range)."""
    ep = _episode_or_404(session, episode_id)
    try:
        info = episode_frames(_store_root(settings, ep, session), store_index(ep))
    except FrameError as err:
        raise problem(404, str(err), ["path", err.field]) from err
    return EpisodeFramesPublic(
        cameras=list(info.cameras), frames=info.frames, height=info.height, width=info.width
    )


@router.get(
    "/episodes/{episode_id}/frames/{camera}/{index}.png",
    response_class=Response,
    responses={**responses(404), 200: {"content": {"image/png": {}}}},
)
def episode_frame(
    episode_id: EpisodeId,
    camera: Camera,
    index: FrameIndex,
    session: SessionDep,
    settings: SettingsDep,
) -> Response:
    """One camera frame (lossless PNG) straight from the store: frame k is the observation
    at the episode's k-th policy-rate knot, t = k / policy_hz."""
    ep = _episode_or_404(session, episode_id)
    try:
        rgb = read_frame(_store_root(settings, ep, session), store_index(ep), camera, index)
    except FrameError as err:
        raise problem(404, str(err), ["path", err.field]) from err
    return Response(
        encode_png(rgb), media_type="image/png", headers={"Cache-Control": "private, max-age=300"}
    )
