"""Subset views of an episode store: the first/random N or explicit episodes, nothing copied.

A view is a list of parent episode indices; it reads the parent's zarr arrays directly, so a
subset dataset is just its `ViewSpec` (JSON in the DB). Excluded episodes are dropped from the
view before the first/random N is taken.
"""

from __future__ import annotations

from collections.abc import Iterable, Sequence
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any, Protocol

import numpy as np
import zarr

from control.datasets import choose_subset
from worker.data.store import EpisodeStore


class EpisodeSource(Protocol):
    """What readers (sampler, training, pages) need: episodes as row ranges of lazy arrays."""

    @property
    def n_episodes(self) -> int: ...
    @property
    def keys(self) -> list[str]: ...
    def episode_range(self, i: int) -> tuple[int, int]: ...
    def episode_lengths(self) -> np.ndarray: ...
    def array(self, key: str) -> zarr.Array: ...
    def episode(self, i: int, keys: Sequence[str] | None = None) -> dict[str, np.ndarray]: ...
    def episode_attrs(self, i: int) -> dict[str, Any]: ...


@dataclass(frozen=True)
class ViewSpec:
    """A serialisable description of a source: a store path and (optionally) episode indices."""

    path: str
    indices: tuple[int, ...] | None = None  # None: every episode of the store

    def to_json(self) -> dict[str, Any]:
        d = asdict(self)
        d["indices"] = None if self.indices is None else list(self.indices)
        return d

    @classmethod
    def from_json(cls, d: dict[str, Any]) -> ViewSpec:
        idx = d.get("indices")
        return cls(path=str(d["path"]), indices=None if idx is None else tuple(int(i) for i in idx))

    def open(self) -> EpisodeStore | EpisodeView:
        store = EpisodeStore.open(self.path, mode="r")
        return store if self.indices is None else EpisodeView(store, self.indices)


class EpisodeView:
    """Episodes `indices` of `parent`, in that order; reads the parent's arrays (no copy)."""

    def __init__(self, parent: EpisodeStore, indices: Iterable[int]) -> None:
        idx = [int(i) for i in indices]
        bad = [i for i in idx if not 0 <= i < parent.n_episodes]
        if bad:
            raise IndexError(f"episodes {bad} not in the parent store ({parent.n_episodes})")
        if len(set(idx)) != len(idx):
            raise ValueError("a view lists each parent episode at most once")
        self.parent = parent
        self.indices = tuple(idx)

    @property
    def n_episodes(self) -> int:
        return len(self.indices)

    @property
    def keys(self) -> list[str]:
        return self.parent.keys

    @property
    def path(self) -> Path:
        return self.parent.path

    def parent_index(self, i: int) -> int:
        return self.indices[i]

    def episode_range(self, i: int) -> tuple[int, int]:
        return self.parent.episode_range(self.indices[i])

    def episode_lengths(self) -> np.ndarray:
        return self.parent.episode_lengths()[list(self.indices)].astype(np.int64)

    def array(self, key: str) -> zarr.Array:
        return self.parent.array(key)

    def episode(self, i: int, keys: Sequence[str] | None = None) -> dict[str, np.ndarray]:
        return self.parent.episode(self.indices[i], keys)

    def episode_attrs(self, i: int) -> dict[str, Any]:
        return self.parent.episode_attrs(self.indices[i])

    def spec(self) -> ViewSpec:
        return ViewSpec(str(self.parent.path), self.indices)

    def __len__(self) -> int:
        return self.n_episodes


def _kept(parent: EpisodeStore, exclude: Iterable[int]) -> list[int]:
    ex = {int(i) for i in exclude}
    return [i for i in range(parent.n_episodes) if i not in ex]


def first_n(parent: EpisodeStore, n: int, exclude: Iterable[int] = ()) -> EpisodeView:
    """The first `n` non-excluded episodes, in store order."""
    return EpisodeView(parent, choose_subset(_kept(parent, exclude), n, "first"))


def random_n(parent: EpisodeStore, n: int, seed: int, exclude: Iterable[int] = ()) -> EpisodeView:
    """`n` non-excluded episodes drawn without replacement (seeded), kept in store order."""
    return EpisodeView(parent, choose_subset(_kept(parent, exclude), n, "random", seed))


def select(
    parent: EpisodeStore, indices: Iterable[int], exclude: Iterable[int] = ()
) -> EpisodeView:
    """Explicit parent episodes, minus the excluded ones."""
    ex = {int(i) for i in exclude}
    return EpisodeView(parent, [i for i in indices if int(i) not in ex])


def spec_of(source: EpisodeStore | EpisodeView) -> ViewSpec:
    """The ViewSpec that reopens `source` (in a DataLoader worker, say)."""
    if isinstance(source, EpisodeView):
        return source.spec()
    return ViewSpec(str(source.path), None)
