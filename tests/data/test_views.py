"""Subset views read the parent's arrays: identical data, no copies, exclusions honoured."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from worker.data.store import EpisodeStore
from worker.data.synthetic import fill_store
from worker.data.views import EpisodeView, ViewSpec, first_n, random_n, select, spec_of


@pytest.fixture()
def parent(tmp_path: Path) -> EpisodeStore:
    store = EpisodeStore.create(tmp_path / "ds")
    fill_store(store, 8, seed=3, n_reach=6, n_carry=6, cameras=("cam_front",), image_hw=(16, 16))
    return EpisodeStore.open(tmp_path / "ds")


def _dir_state(p: Path) -> dict[str, int]:
    return {str(f): f.stat().st_mtime_ns for f in p.rglob("*") if f.is_file()}


def test_first_n_skips_excluded_and_reads_identical_arrays(parent: EpisodeStore) -> None:
    before = _dir_state(parent.path)
    view = first_n(parent, 4, exclude=[1, 2])
    assert view.indices == (0, 3, 4, 5)
    for i, p in enumerate(view.indices):
        got, want = view.episode(i), parent.episode(p)
        assert got.keys() == want.keys()
        for k in want:
            np.testing.assert_array_equal(got[k], want[k])
        assert view.episode_attrs(i) == parent.episode_attrs(p)
        assert view.episode_range(i) == parent.episode_range(p)
    assert view.array("cam_front") is parent.array("cam_front") or (
        view.array("cam_front").store_path == parent.array("cam_front").store_path
    )
    np.testing.assert_array_equal(view.episode_lengths(), parent.episode_lengths()[[0, 3, 4, 5]])
    assert _dir_state(parent.path) == before  # nothing written, nothing copied


def test_random_n_is_seeded_and_never_excluded(parent: EpisodeStore) -> None:
    a = random_n(parent, 5, seed=11, exclude=[0, 7])
    b = random_n(parent, 5, seed=11, exclude=[0, 7])
    assert a.indices == b.indices and len(set(a.indices)) == 5
    assert not {0, 7} & set(a.indices)
    assert list(a.indices) == sorted(a.indices)
    draws = {random_n(parent, 3, seed=s).indices for s in range(10)}
    assert len(draws) > 1


def test_select_and_spec_round_trip(parent: EpisodeStore) -> None:
    view = select(parent, [6, 2, 4], exclude=[4])
    assert view.indices == (6, 2)
    spec = ViewSpec.from_json(view.spec().to_json())
    reopened = spec.open()
    assert isinstance(reopened, EpisodeView) and reopened.indices == (6, 2)
    np.testing.assert_array_equal(reopened.episode(0)["actions"], parent.episode(6)["actions"])
    whole = spec_of(parent).open()
    assert isinstance(whole, EpisodeStore) and whole.n_episodes == 8


def test_bad_views_refused(parent: EpisodeStore) -> None:
    with pytest.raises(ValueError):
        first_n(parent, 7, exclude=[0, 1])
    with pytest.raises(ValueError):
        random_n(parent, 0, seed=0)
    with pytest.raises(IndexError):
        EpisodeView(parent, [8])
    with pytest.raises(ValueError):
        EpisodeView(parent, [1, 1])
