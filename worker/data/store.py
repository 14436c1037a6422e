"""Zarr episode store: one directory per dataset, Diffusion Policy's replay-buffer layout.

Layout (zarr v3)::

    <root>/zarr.json            attrs: format, version, dataset attrs
    <root>/data/<key>           (N_total, *feature) arrays, episodes concatenated in time
    <root>/meta/episode_ends    (n_episodes,) int64, exclusive end index of each episode
    <root>/meta/zarr.json       attrs["episodes"]: list of per-episode JSON attributes

Crash safety: an append writes the data arrays first, then the episode's attributes, and
publishes ``meta/episode_ends`` last. Each zarr file write is atomic (tmp file + rename), so a
crash leaves at worst data beyond the last end and a trailing fill value (0) in ``episode_ends``.
Readers only trust the longest strictly increasing prefix of ``episode_ends`` that the arrays
cover; opening for writing truncates everything beyond it. One writer at a time.
"""

from __future__ import annotations

import json
from collections.abc import Iterator, Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np
import zarr
from zarr.codecs import BloscCodec, BloscShuffle

FORMAT = "constraint-lab-episodes"
VERSION = 1
IMAGE_PREFIX = "cam_"
DEFAULT_IMAGE_CHUNK_T = 8  # frames per image chunk: a 2-frame obs window touches 1-2 chunks
DEFAULT_LOWDIM_CHUNK_T = 1024
_ENDS_CHUNK = 4096


class StoreError(RuntimeError):
    """The store is missing, malformed, or an episode does not match its schema."""


def is_image_key(key: str) -> bool:
    return key.startswith(IMAGE_PREFIX)


def _compressor(dtype: np.dtype) -> BloscCodec:
    shuffle = BloscShuffle.bitshuffle if dtype.itemsize == 1 else BloscShuffle.shuffle
    return BloscCodec(cname="zstd", clevel=3, shuffle=shuffle)


def _json_ready(value: Any) -> Any:
    """Episode attributes are JSON: convert numpy scalars/arrays, refuse anything else."""
    try:
        return json.loads(json.dumps(value, default=_np_default))
    except TypeError as exc:
        raise StoreError(f"episode attributes must be JSON-serialisable: {exc}") from exc


def _np_default(obj: Any) -> Any:
    if isinstance(obj, np.ndarray):
        return obj.tolist()
    if isinstance(obj, np.generic):
        return obj.item()
    raise TypeError(f"{type(obj).__name__} is not JSON-serialisable")


def _valid_prefix(ends: np.ndarray, n_rows: int) -> int:
    """Length of the longest strictly increasing prefix of `ends` with ends <= n_rows."""
    prev = 0
    for i, e in enumerate(ends.tolist()):
        if e <= prev or e > n_rows:
            return i
        prev = e
    return len(ends)


class EpisodeStore:
    """An episode store on disk. Open with `create()` or `open()`; arrays are read lazily.

    Also the identity `EpisodeSource` (see views.py): `episode_range(i)` gives the rows of
    episode i in every `array(key)`.
    """

    def __init__(self, root: zarr.Group, path: Path, writable: bool) -> None:
        self._root = root
        self.path = path
        self.writable = writable
        self._ends = np.zeros(0, dtype=np.int64)
        self._attrs: list[dict[str, Any]] = []
        self._load_index(repair=writable)

    # ---- opening -------------------------------------------------------------------------
    @classmethod
    def create(
        cls,
        path: str | Path,
        attrs: Mapping[str, Any] | None = None,
        *,
        image_chunk_t: int = DEFAULT_IMAGE_CHUNK_T,
        lowdim_chunk_t: int = DEFAULT_LOWDIM_CHUNK_T,
    ) -> EpisodeStore:
        """Create an empty store at `path` (must not exist). Arrays appear on first append."""
        path = Path(path)
        if path.exists():
            raise StoreError(f"{path} already exists")
        root = zarr.open_group(str(path), mode="w-")
        root.attrs.update(
            {
                "format": FORMAT,
                "version": VERSION,
                "image_chunk_t": int(image_chunk_t),
                "lowdim_chunk_t": int(lowdim_chunk_t),
                "dataset": _json_ready(dict(attrs or {})),
            }
        )
        root.create_group("data")
        meta = root.create_group("meta")
        meta.create_array(
            "episode_ends", shape=(0,), chunks=(_ENDS_CHUNK,), dtype="int64", fill_value=0
        )
        meta.attrs.update({"episodes": []})
        return cls(root, path, writable=True)

    @classmethod
    def open(cls, path: str | Path, mode: str = "r") -> EpisodeStore:
        """Open an existing store; mode "r" (read-only) or "a" (append; repairs a torn append)."""
        path = Path(path)
        if mode not in ("r", "a"):
            raise ValueError(f"mode must be 'r' or 'a', not {mode!r}")
        if not (path / "zarr.json").exists():
            raise StoreError(f"no episode store at {path}")
        root = zarr.open_group(str(path), mode="r" if mode == "r" else "r+")
        if root.attrs.get("format") != FORMAT:
            raise StoreError(f"{path} is not a {FORMAT} store")
        return cls(root, path, writable=(mode == "a"))

    def _load_index(self, repair: bool) -> None:
        meta = self._root["meta"]
        ends = np.asarray(meta["episode_ends"][:], dtype=np.int64)
        data = self._root["data"]
        lengths = [data[k].shape[0] for k in data.array_keys()]
        n_rows = min(lengths) if lengths else 0
        n = _valid_prefix(ends, n_rows)
        attrs = list(meta.attrs.get("episodes", []))
        n = min(n, len(attrs))
        self._ends = ends[:n].copy()
        self._attrs = attrs[:n]
        if repair:
            self._truncate_to_committed(meta, ends, attrs)

    def _truncate_to_committed(self, meta: zarr.Group, ends: np.ndarray, attrs: list) -> None:
        """Drop whatever a crashed append left beyond the last published episode end."""
        end = int(self._ends[-1]) if len(self._ends) else 0
        data = self._root["data"]
        for k in data.array_keys():
            arr = data[k]
            if arr.shape[0] != end:
                arr.resize((end, *arr.shape[1:]))
        if len(ends) != len(self._ends):
            meta["episode_ends"].resize((len(self._ends),))
        if len(attrs) != len(self._attrs):
            meta.attrs.update({"episodes": self._attrs})

    # ---- reading -------------------------------------------------------------------------
    @property
    def n_episodes(self) -> int:
        return len(self._ends)

    @property
    def episode_ends(self) -> np.ndarray:
        return self._ends.copy()

    @property
    def n_steps(self) -> int:
        return int(self._ends[-1]) if len(self._ends) else 0

    @property
    def keys(self) -> list[str]:
        return sorted(self._root["data"].array_keys())

    @property
    def attrs(self) -> dict[str, Any]:
        return dict(self._root.attrs.get("dataset", {}))

    def episode_range(self, i: int) -> tuple[int, int]:
        """Rows [start, stop) of episode i in every data array."""
        if not 0 <= i < self.n_episodes:
            raise IndexError(f"episode {i} out of range (store has {self.n_episodes})")
        start = int(self._ends[i - 1]) if i > 0 else 0
        return start, int(self._ends[i])

    def episode_lengths(self) -> np.ndarray:
        return np.diff(np.concatenate([[0], self._ends]))

    def array(self, key: str) -> zarr.Array:
        """The lazy zarr array for `key` (rows beyond `n_steps` are not part of the store)."""
        try:
            return self._root["data"][key]
        except KeyError:
            raise StoreError(f"no data key {key!r}; store has {self.keys}") from None

    def episode(self, i: int, keys: Sequence[str] | None = None) -> dict[str, np.ndarray]:
        """Read one episode's arrays (only this episode's chunks are decompressed)."""
        start, stop = self.episode_range(i)
        return {k: self.array(k)[start:stop] for k in (keys or self.keys)}

    def episode_attrs(self, i: int) -> dict[str, Any]:
        self.episode_range(i)
        return dict(self._attrs[i])

    def __len__(self) -> int:
        return self.n_episodes

    def __iter__(self) -> Iterator[dict[str, np.ndarray]]:
        for i in range(self.n_episodes):
            yield self.episode(i)

    # ---- writing -------------------------------------------------------------------------
    def _require_writable(self) -> None:
        if not self.writable:
            raise StoreError(f"{self.path} is open read-only")

    def _schema_check(self, data: Mapping[str, np.ndarray]) -> int:
        if not data:
            raise StoreError("an episode needs at least one array")
        lengths = {k: np.asarray(v).shape[0] if np.ndim(v) else -1 for k, v in data.items()}
        T = next(iter(lengths.values()))
        if T <= 0 or any(t != T for t in lengths.values()):
            raise StoreError(f"episode arrays need one common length T > 0, got {lengths}")
        existing = set(self.keys) if self.n_episodes else set()
        if existing and set(data) != existing:
            raise StoreError(
                f"episode keys {sorted(data)} differ from the store's {sorted(existing)}"
            )
        for k, v in data.items():
            v = np.asarray(v)
            if is_image_key(k) and (v.dtype != np.uint8 or v.ndim != 4 or v.shape[-1] != 3):
                raise StoreError(f"{k}: images are (T, H, W, 3) uint8, got {v.shape} {v.dtype}")
            if k in existing:
                arr = self.array(k)
                if tuple(arr.shape[1:]) != v.shape[1:] or np.dtype(arr.dtype) != v.dtype:
                    raise StoreError(
                        f"{k}: expected (T, {tuple(arr.shape[1:])}) {arr.dtype}, "
                        f"got {v.shape} {v.dtype}"
                    )
        return T

    def _create_array(self, key: str, value: np.ndarray) -> zarr.Array:
        attrs = self._root.attrs
        chunk_t = attrs["image_chunk_t"] if is_image_key(key) else attrs["lowdim_chunk_t"]
        return self._root["data"].create_array(
            key,
            shape=(0, *value.shape[1:]),
            chunks=(int(chunk_t), *value.shape[1:]),
            dtype=value.dtype,
            compressors=_compressor(value.dtype),
            fill_value=0,
        )

    def append_episode(
        self, data: Mapping[str, np.ndarray], attrs: Mapping[str, Any] | None = None
    ) -> int:
        """Append one episode atomically and return its index.

        `data` maps keys to (T, ...) arrays (images `cam_*` as (T, H, W, 3) uint8); all
        episodes of a store share keys, feature shapes and dtypes. `attrs` is JSON.
        """
        self._require_writable()
        data = {k: np.ascontiguousarray(v) for k, v in data.items()}
        T = self._schema_check(data)
        attrs_json = _json_ready(dict(attrs or {}))
        start = self.n_steps
        stop = start + T
        if self.n_episodes == 0:  # the first episode fixes the schema; drop a failed attempt's
            for k in list(self._root["data"].array_keys()):
                del self._root["data"][k]
        for k, v in data.items():
            arr = self.array(k) if k in self.keys else self._create_array(k, v)
            if arr.shape[0] != start:  # leftovers of a failed append in this process
                arr.resize((start, *arr.shape[1:]))
            arr.resize((stop, *arr.shape[1:]))
            arr[start:stop] = v
        meta = self._root["meta"]
        new_attrs = [*self._attrs, attrs_json]
        meta.attrs.update({"episodes": new_attrs})
        ends = meta["episode_ends"]
        n = self.n_episodes
        ends.resize((n + 1,))
        ends[n] = stop  # the commit point
        self._ends = np.append(self._ends, np.int64(stop))
        self._attrs = new_attrs
        return n

    def update_episode_attrs(self, i: int, **updates: Any) -> dict[str, Any]:
        """Merge `updates` into episode i's attributes (e.g. an outcome found later)."""
        self._require_writable()
        self.episode_range(i)
        merged = {**self._attrs[i], **_json_ready(updates)}
        new_attrs = [*self._attrs]
        new_attrs[i] = merged
        self._root["meta"].attrs.update({"episodes": new_attrs})
        self._attrs = new_attrs
        return dict(merged)

    def update_attrs(self, **updates: Any) -> None:
        """Merge dataset-level attributes (e.g. statistics computed after generation)."""
        self._require_writable()
        merged = {**self.attrs, **_json_ready(updates)}
        self._root.attrs.update({"dataset": merged})

    # ---- accounting ----------------------------------------------------------------------
    def nbytes_on_disk(self) -> int:
        return sum(p.stat().st_size for p in self.path.rglob("*") if p.is_file())
