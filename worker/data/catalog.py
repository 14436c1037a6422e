"""The DB's datasets as readable episode sources: a dataset row -> a view onto its zarr store.

The DB decides what exists: a dataset's episodes are its Episode rows, in index order, minus
the excluded ones; each row's `attrs["store_index"]` (default: its index) is the episode's row
in the store. So subsets, exclusions and the store's contents never disagree.
"""

from __future__ import annotations

from pathlib import Path

from sqlalchemy import select
from sqlalchemy.orm import Session

from control.datasets import store_index
from control.models import Dataset, Episode
from worker.data.store import EpisodeStore
from worker.data.views import EpisodeView


class DatasetUnavailable(LookupError):
    pass


def store_path(data_dir: Path, ds: Dataset) -> Path:
    if not ds.store_path:
        raise DatasetUnavailable(f"dataset {ds.id} has no store")
    path = (data_dir / ds.store_path).resolve()
    if data_dir.resolve() not in path.parents:
        raise DatasetUnavailable(f"dataset {ds.id}: store path escapes the data dir")
    return path


def open_dataset(
    session: Session, data_dir: Path, dataset_id: int, included_only: bool = True
) -> tuple[Dataset, EpisodeView, list[Episode]]:
    """The dataset row, a lazy view of its (included) episodes, and their rows in view order."""
    ds = session.get(Dataset, dataset_id)
    if ds is None:
        raise DatasetUnavailable(f"dataset {dataset_id} not found")
    stmt = select(Episode).where(Episode.dataset_id == ds.id).order_by(Episode.index)
    rows = [e for e in session.scalars(stmt) if e.include or not included_only]
    if not rows:
        raise DatasetUnavailable(f"dataset {dataset_id} has no included episodes")
    store = EpisodeStore.open(store_path(data_dir, ds), mode="r")
    return ds, EpisodeView(store, [store_index(e) for e in rows]), rows
