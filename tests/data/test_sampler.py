"""Training windows: Diffusion Policy's edge padding, lazy image reads, DataLoader workers."""

from __future__ import annotations

import pickle
from pathlib import Path

import numpy as np
import torch
from torch.utils.data import DataLoader

from worker.data.sampler import (
    PolicyWindowDataset,
    SequenceSampler,
    WindowSpec,
    create_indices,
    split_episodes,
    window_rows,
)
from worker.data.store import EpisodeStore
from worker.data.views import first_n

torch.set_num_threads(1)


def test_indices_match_diffusion_policy_by_hand() -> None:
    # one episode of 5 rows, windows of 4, pad_before 1, pad_after 2 (worked out by hand from
    # diffusion_policy.common.sampler.create_indices)
    idx = create_indices(np.array([0]), np.array([5]), 4, 1, 2)
    expected = [
        [0, 3, 1, 4],
        [0, 4, 0, 4],
        [1, 5, 0, 4],
        [2, 5, 0, 3],
        [3, 5, 0, 2],
    ]
    np.testing.assert_array_equal(idx, expected)
    rows = [window_rows(r, 4).tolist() for r in idx]
    assert rows == [[0, 0, 1, 2], [0, 1, 2, 3], [1, 2, 3, 4], [2, 3, 4, 4], [3, 4, 4, 4]]


def test_windows_stay_inside_their_episode() -> None:
    starts, stops = np.array([0, 30, 47]), np.array([30, 47, 90])
    H, To, Ta = 16, 2, 8
    idx = create_indices(starts, stops, H, To - 1, Ta - 1)
    lengths = stops - starts
    assert len(idx) == int(np.sum(lengths - H + (To - 1) + (Ta - 1) + 1))
    for r in idx:
        rows = window_rows(r, H)
        ep = np.searchsorted(stops, rows[0], side="right")
        assert starts[ep] <= rows.min() and rows.max() < stops[ep]
        # the executed actions [To-1, To-1+Ta) are real rows, never padding
        assert len(set(rows[To - 1 : To - 1 + Ta].tolist())) == Ta


def _store(tmp_path: Path) -> EpisodeStore:
    store = EpisodeStore.create(tmp_path / "ds")
    for e, T in enumerate([20, 25, 18]):
        rows = np.arange(T, dtype=np.float32) + 1000 * e
        store.append_episode(
            {
                "actions": np.repeat(rows[:, None], 16, axis=1),
                "joints": np.repeat(rows[:, None], 14, axis=1),
                "cam_front": np.broadcast_to(
                    (np.arange(T) + 50 * e).astype(np.uint8)[:, None, None, None], (T, 4, 4, 3)
                ).copy(),
            }
        )
    return EpisodeStore.open(tmp_path / "ds")


def test_sampler_pads_by_repeating_edges(tmp_path: Path) -> None:
    store = _store(tmp_path)
    s = SequenceSampler(store, 16, 1, 7, ["actions", "joints", "cam_front"], {"cam_front": 2})
    first = s.sample_sequence(0)
    np.testing.assert_array_equal(first["actions"][:, 0], [0, 0, *range(1, 15)])
    np.testing.assert_array_equal(first["cam_front"][:, 0, 0, 0], [0, 0])
    last_ep0 = s.sample_sequence(20 - 16 + 1 + 7)  # last window of episode 0
    np.testing.assert_array_equal(last_ep0["actions"][:, 0], [*range(11, 20), *[19] * 7])
    # a window of the second episode reads its own image frames
    w = s.sample_sequence(20 - 16 + 1 + 7 + 1 + 3)
    np.testing.assert_array_equal(w["joints"][:2, 0], [1002, 1003])
    np.testing.assert_array_equal(w["cam_front"][:, 0, 0, 0], [52, 53])


def test_dataset_on_a_view_and_with_workers(tmp_path: Path) -> None:
    store = _store(tmp_path)
    view = first_n(store, 2, exclude=[0])  # episodes 1 and 2
    spec = WindowSpec(obs_keys=("joints", "cam_front"))
    ds = PolicyWindowDataset(view, spec)
    assert len(ds) == (25 - 16 + 8 + 1) + (18 - 16 + 8 + 1)
    item = ds[0]
    assert item["obs"]["joints"].shape == (2, 14) and item["action"].shape == (16, 16)
    assert item["obs"]["cam_front"].dtype == torch.uint8
    np.testing.assert_array_equal(item["obs"]["joints"][:, 0].numpy(), [1000, 1000])
    assert len(pickle.dumps(ds)) < 2000  # workers get the spec, not the data
    serial = next(iter(DataLoader(ds, batch_size=8, shuffle=False)))
    parallel = next(iter(DataLoader(ds, batch_size=8, shuffle=False, num_workers=2)))
    for k in ("joints", "cam_front"):
        assert torch.equal(serial["obs"][k], parallel["obs"][k])
    assert torch.equal(serial["action"], parallel["action"])


def test_images_in_memory_give_the_same_windows(tmp_path: Path) -> None:
    """Decoding every frame once (the CPU image preset's loader) changes where a window's
    frames come from, not what they are: every window of a view, key by key."""
    store = _store(tmp_path)
    view = first_n(store, 2, exclude=[0])
    spec = WindowSpec(obs_keys=("joints", "cam_front"))
    lazy = PolicyWindowDataset(view, spec)
    memory = PolicyWindowDataset(view, spec, images_in_memory=True)
    assert "cam_front" in memory._get_sampler()._memory  # really decoded up front
    assert "cam_front" not in lazy._get_sampler()._memory
    assert len(lazy) == len(memory)
    for i in range(len(lazy)):
        a, b = lazy[i], memory[i]
        for k in spec.obs_keys:
            assert torch.equal(a["obs"][k], b["obs"][k]), (i, k)
        assert torch.equal(a["action"], b["action"]), i
    worker_copy = next(iter(DataLoader(memory, batch_size=8, shuffle=False, num_workers=1)))
    assert torch.equal(
        worker_copy["obs"]["cam_front"],
        torch.stack([memory[i]["obs"]["cam_front"] for i in range(8)]),
    )


def test_split_by_episode() -> None:
    train, val = split_episodes(20, 0.1, seed=0)
    assert len(val) == 2 and not set(train) & set(val)
    assert sorted(train + val) == list(range(20))
    assert split_episodes(20, 0.1, seed=0) == (train, val)
    assert split_episodes(3, 0.01, seed=0)[1] != []  # at least one held-out episode
    assert split_episodes(1, 0.5, seed=0) == ([0], [])
