"""Training windows from an episode source, padded at episode edges like Diffusion Policy.

`create_indices` follows diffusion_policy.common.sampler.create_indices: a window of
`sequence_length` rows may start up to `pad_before` rows before an episode and end up to
`pad_after` rows after it; missing rows repeat the episode's first/last row. With
pad_before = n_obs - 1 and pad_after = n_action - 1 the first window observes the first frame
twice and the last windows still execute n_action real actions.

Low-dim keys are loaded into memory once (a 200-episode dataset is a few MB); image keys are
read lazily from zarr, and only the first `n_obs` frames of each window (`key_first_k`), unless
`images_in_memory` decodes them all once as well: a window then costs a memcpy instead of a
chunk decompression per camera, which on a CPU made the loader slower than a small image
policy's training step (100 episodes of 4 cameras at 96 px hold about 1.9 GB).
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass

import numpy as np
import torch
from torch.utils.data import Dataset

from control.vocab import ACTIONS
from worker.data.store import EpisodeStore, is_image_key
from worker.data.views import EpisodeSource, EpisodeView, ViewSpec, spec_of


def create_indices(
    starts: np.ndarray, stops: np.ndarray, sequence_length: int, pad_before: int, pad_after: int
) -> np.ndarray:
    """(N, 4) rows [buffer_start, buffer_end, sample_start, sample_end] for every window.

    Episodes are rows [starts[i], stops[i]) of a buffer; the window's valid rows
    buffer[buffer_start:buffer_end] land at window positions [sample_start, sample_end).
    """
    pad_before = min(max(pad_before, 0), sequence_length - 1)
    pad_after = min(max(pad_after, 0), sequence_length - 1)
    out: list[tuple[int, int, int, int]] = []
    for start, stop in zip(np.asarray(starts).tolist(), np.asarray(stops).tolist(), strict=True):
        length = stop - start
        for idx in range(-pad_before, length - sequence_length + pad_after + 1):
            b0 = max(idx, 0) + start
            b1 = min(idx + sequence_length, length) + start
            s0 = b0 - (idx + start)
            s1 = sequence_length - ((idx + sequence_length + start) - b1)
            out.append((b0, b1, s0, s1))
    return np.asarray(out, dtype=np.int64).reshape(-1, 4)


def window_rows(index: np.ndarray, sequence_length: int) -> np.ndarray:
    """Buffer row of each window position: edge padding is index clamping inside the episode."""
    b0, b1, s0, _ = (int(v) for v in index)
    return np.clip(np.arange(sequence_length) - s0 + b0, b0, b1 - 1)


def split_episodes(n_episodes: int, val_fraction: float, seed: int) -> tuple[list[int], list[int]]:
    """Seeded split of episode positions into train/val (at least one each when possible)."""
    if n_episodes <= 0:
        raise ValueError("no episodes to split")
    n_val = 0
    if val_fraction > 0 and n_episodes >= 2:
        n_val = min(max(round(n_episodes * val_fraction), 1), n_episodes - 1)
    perm = np.random.default_rng(seed).permutation(n_episodes)
    val = sorted(perm[:n_val].tolist())
    train = sorted(perm[n_val:].tolist())
    return train, val


class SequenceSampler:
    """Windows over the episodes of `source`; `sample_sequence(i)` returns (L, ...) arrays."""

    def __init__(
        self,
        source: EpisodeSource,
        sequence_length: int,
        pad_before: int,
        pad_after: int,
        keys: Sequence[str],
        key_first_k: Mapping[str, int] | None = None,
        images_in_memory: bool = False,
    ) -> None:
        self.source = source
        self.sequence_length = sequence_length
        self.keys = list(keys)
        self.key_first_k = dict(key_first_k or {})
        ranges = np.asarray(
            [source.episode_range(i) for i in range(source.n_episodes)], dtype=np.int64
        ).reshape(-1, 2)
        lengths = ranges[:, 1] - ranges[:, 0]
        local_stops = np.cumsum(lengths)
        local_starts = local_stops - lengths
        self.indices = create_indices(
            local_starts, local_stops, sequence_length, pad_before, pad_after
        )
        # local row -> source row offset, per window (windows never cross episodes)
        ep = np.searchsorted(local_stops, self.indices[:, 0], side="right")
        self._offset = (ranges[ep, 0] - local_starts[ep]) if len(ep) else np.zeros(0, np.int64)
        self._memory: dict[str, np.ndarray] = {}
        self._lazy: dict = {}  # image key -> its zarr array, opened once (not per window)
        for k in self.keys:
            arr = source.array(k)
            if images_in_memory or not is_image_key(k):
                self._memory[k] = np.concatenate([arr[a:b] for a, b in ranges.tolist()], axis=0)
            else:
                self._lazy[k] = arr

    def __len__(self) -> int:
        return len(self.indices)

    def sample_sequence(self, i: int) -> dict[str, np.ndarray]:
        rows = window_rows(self.indices[i], self.sequence_length)
        out: dict[str, np.ndarray] = {}
        for k in self.keys:
            r = rows[: self.key_first_k[k]] if k in self.key_first_k else rows
            if k in self._memory:
                out[k] = self._memory[k][r]
            else:
                src = r + self._offset[i]
                lo, hi = int(src.min()), int(src.max()) + 1
                out[k] = self._lazy[k][lo:hi][src - lo]
        return out


@dataclass(frozen=True)
class WindowSpec:
    """Which keys a policy window holds and how long it is (DP's symbols)."""

    obs_keys: tuple[str, ...]
    action_key: str = ACTIONS
    horizon: int = 16  # predicted actions per window
    n_obs_steps: int = 2
    n_action_steps: int = 8


class PolicyWindowDataset(Dataset):
    """torch Dataset of {"obs": {key: (n_obs, ...)}, "action": (horizon, Da)} windows.

    Holds only a `ViewSpec`, so DataLoader workers reopen the store themselves (lazily, on the
    first item). Images stay uint8 (n_obs, H, W, 3): scaling happens on the model's device.
    `images_in_memory`: see the module docstring (each loader process holds its own copy).
    """

    def __init__(
        self,
        source: EpisodeStore | EpisodeView | ViewSpec,
        spec: WindowSpec,
        images_in_memory: bool = False,
    ) -> None:
        self.view_spec = source if isinstance(source, ViewSpec) else spec_of(source)
        self.spec = spec
        self.images_in_memory = images_in_memory
        self._sampler: SequenceSampler | None = None
        self._sampler_source = None if isinstance(source, ViewSpec) else source
        self._len = len(self._get_sampler())

    def _get_sampler(self) -> SequenceSampler:
        if self._sampler is None:
            src = self._sampler_source or self.view_spec.open()
            s = self.spec
            self._sampler = SequenceSampler(
                src,
                sequence_length=s.horizon,
                pad_before=s.n_obs_steps - 1,
                pad_after=s.n_action_steps - 1,
                keys=[*s.obs_keys, s.action_key],
                key_first_k={k: s.n_obs_steps for k in s.obs_keys},
                images_in_memory=self.images_in_memory,
            )
        return self._sampler

    def __getstate__(self) -> dict:
        # workers get the spec and reopen; zarr handles and in-memory copies stay behind
        return {**self.__dict__, "_sampler": None, "_sampler_source": None}

    def __len__(self) -> int:
        return self._len

    def __getitem__(self, i: int) -> dict:
        w = self._get_sampler().sample_sequence(i)
        obs = {k: torch.from_numpy(np.ascontiguousarray(w[k])) for k in self.spec.obs_keys}
        action = torch.from_numpy(np.ascontiguousarray(w[self.spec.action_key], np.float32))
        return {"obs": obs, "action": action}
