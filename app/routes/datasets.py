"""/api/datasets and /api/episodes: browse datasets, edit labels, derive subset views.

Generation and perturbation are jobs (POST /api/jobs); a subset is only rows (the view onto the
parent's store is resolved by the worker), so the app creates it directly.
"""

from __future__ import annotations

from pathlib import Path

from fastapi import APIRouter, HTTPException
from fastapi.responses import FileResponse
from sqlalchemy import func, select

from app.deps import SessionDep, SettingsDep
from app.schemas import DatasetDetail, DatasetPublic, EpisodeLabels, EpisodePublic, SubsetCreate
from control.datasets import choose_subset, dataset_stats
from control.models import Dataset, Episode
from control.results import DatasetStats

router = APIRouter(prefix="/api", tags=["datasets"])


def _dataset_or_404(session: SessionDep, dataset_id: int) -> Dataset:
    ds = session.get(Dataset, dataset_id)
    if ds is None:
        raise HTTPException(404, f"dataset {dataset_id} not found")
    return ds


def _episode_or_404(session: SessionDep, episode_id: int) -> Episode:
    ep = session.get(Episode, episode_id)
    if ep is None:
        raise HTTPException(404, f"episode {episode_id} not found")
    return ep


def dataset_public(session: SessionDep, ds: Dataset) -> DatasetPublic:
    n = session.scalar(select(func.count(Episode.id)).where(Episode.dataset_id == ds.id)) or 0
    out = DatasetPublic.model_validate(ds)
    out.n_episodes = int(n)
    return out


@router.get("/datasets", response_model=list[DatasetPublic])
def list_datasets(session: SessionDep) -> list[DatasetPublic]:
    rows = session.scalars(select(Dataset).order_by(Dataset.id.desc()))
    return [dataset_public(session, d) for d in rows]


@router.get("/datasets/{dataset_id}", response_model=DatasetDetail)
def get_dataset(dataset_id: int, session: SessionDep) -> DatasetDetail:
    ds = _dataset_or_404(session, dataset_id)
    base = dataset_public(session, ds)
    episodes = [EpisodePublic.model_validate(e) for e in ds.episodes]
    return DatasetDetail(**base.model_dump(), episodes=episodes)


def subset_stats(episodes: list[Episode]) -> DatasetStats:
    """Counts, lengths and Table I errors of the chosen episodes (not the parent's)."""
    return dataset_stats(
        [e.length for e in episodes],
        [e.outcome_manual or e.outcome_auto for e in episodes],
        [(e.attrs or {}).get("transport_error") or {} for e in episodes],
    )


@router.post("/datasets/{dataset_id}/subset", response_model=DatasetPublic, status_code=201)
def create_subset(dataset_id: int, body: SubsetCreate, session: SessionDep) -> DatasetPublic:
    parent = _dataset_or_404(session, dataset_id)
    if session.scalar(select(Dataset.id).where(Dataset.name == body.name)) is not None:
        raise HTTPException(
            422, [{"loc": ["body", "name"], "msg": f"a dataset named {body.name!r} exists"}]
        )
    kept = [e for e in parent.episodes if e.include]
    if body.n > len(kept):
        raise HTTPException(
            422,
            [{"loc": ["body", "n"], "msg": f"parent has only {len(kept)} included episodes"}],
        )
    chosen = [kept[i] for i in choose_subset(range(len(kept)), body.n, body.mode, body.seed)]
    subset = Dataset(
        name=body.name,
        kind="subset",
        parent_id=parent.id,
        store_path=parent.store_path,
        params={"mode": body.mode, "n": body.n, "seed": body.seed},
        world=parent.world,
    )
    session.add(subset)
    session.flush()
    for i, ep in enumerate(chosen):
        session.add(
            Episode(
                dataset_id=subset.id,
                index=i,
                length=ep.length,
                seed=ep.seed,
                outcome_auto=ep.outcome_auto,
                outcome_manual=ep.outcome_manual,
                tags=list(ep.tags),
                note=ep.note,
                attrs={**ep.attrs, "parent_episode_id": ep.id, "store_index": store_index(ep)},
            )
        )
    stats = subset_stats(chosen).model_copy(update={"derived_from": parent.id})
    subset.stats = stats.model_dump(mode="json")
    session.flush()
    return dataset_public(session, subset)


def store_index(ep: Episode) -> int:
    """Row of this episode in the zarr store its dataset points at."""
    return int(ep.attrs.get("store_index", ep.index))


@router.get("/datasets/{dataset_id}/episodes", response_model=list[EpisodePublic])
def list_episodes(dataset_id: int, session: SessionDep) -> list[EpisodePublic]:
    ds = _dataset_or_404(session, dataset_id)
    return [EpisodePublic.model_validate(e) for e in ds.episodes]


@router.get("/episodes/{episode_id}", response_model=EpisodePublic)
def get_episode(episode_id: int, session: SessionDep) -> EpisodePublic:
    return EpisodePublic.model_validate(_episode_or_404(session, episode_id))


@router.patch("/episodes/{episode_id}", response_model=EpisodePublic)
def edit_labels(episode_id: int, body: EpisodeLabels, session: SessionDep) -> EpisodePublic:
    ep = _episode_or_404(session, episode_id)
    for field in body.model_fields_set:
        setattr(ep, field, getattr(body, field))
    session.flush()
    return EpisodePublic.model_validate(ep)


def _artifact(settings: SettingsDep, ep: Episode, session: SessionDep, name: str) -> Path:
    """Path of a per-episode artifact the worker wrote next to the store (ids only: no
    user-supplied path component reaches the filesystem)."""
    ds = session.get(Dataset, ep.dataset_id)
    if ds is None or not ds.store_path:
        raise HTTPException(404, "episode has no store")
    root = (settings.data_dir / ds.store_path).resolve()
    path = root / "artifacts" / f"{store_index(ep):06d}" / name
    if not path.is_file():
        raise HTTPException(404, f"{name} not available for episode {ep.id}")
    return path


@router.get("/episodes/{episode_id}/summary.json", response_class=FileResponse)
def episode_summary(episode_id: int, session: SessionDep, settings: SettingsDep):  # noqa: ANN201
    ep = _episode_or_404(session, episode_id)
    return FileResponse(_artifact(settings, ep, session, "summary.json"))


@router.get("/episodes/{episode_id}/thumbnail.png", response_class=FileResponse)
def episode_thumbnail(episode_id: int, session: SessionDep, settings: SettingsDep):  # noqa: ANN201
    ep = _episode_or_404(session, episode_id)
    return FileResponse(_artifact(settings, ep, session, "thumbnail.png"), media_type="image/png")
