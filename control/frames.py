"""Camera frames of one stored episode, read-only, for the dataset page's scrubber.

The web app may import only `control`, so it cannot use the worker's `EpisodeStore` (which
also writes); this reads the store's published layout (worker/data/store.py: `data/cam_*`
arrays of (N_total, H, W, 3) uint8, `meta/episode_ends`) and trusts an episode only when its
end is published and covered by the arrays, as the store's own readers do.
"""

from __future__ import annotations

import io
from dataclasses import dataclass
from pathlib import Path

import numpy as np

IMAGE_PREFIX = "cam_"  # the store's image keys (worker/data/store.py)


class FrameError(LookupError):
    """What is missing, and which request field names it (episode_id, camera or index)."""

    def __init__(self, msg: str, field: str) -> None:
        super().__init__(msg)
        self.field = field


@dataclass(frozen=True)
class EpisodeFrames:
    """The cameras an episode has frames for, and how many (one per policy-rate knot)."""

    cameras: tuple[str, ...]
    frames: int
    height: int | None
    width: int | None


def _group(store_root: Path):  # noqa: ANN202 (zarr.Group, imported lazily)
    import zarr

    if not (store_root / "zarr.json").is_file():
        raise FrameError(f"no episode store at {store_root.name}", "episode_id")
    return zarr.open_group(str(store_root), mode="r")


def _rows(group, store_index: int) -> tuple[int, int]:  # noqa: ANN001
    """Rows [start, stop) of episode `store_index`, if its end is published."""
    ends = np.asarray(group["meta"]["episode_ends"][: store_index + 1], dtype=np.int64)
    if len(ends) <= store_index or np.any(np.diff(np.concatenate([[0], ends])) <= 0):
        raise FrameError(f"episode {store_index} is not in the store", "episode_id")
    return (int(ends[-2]) if store_index > 0 else 0), int(ends[-1])


def _camera_names(group) -> list[str]:  # noqa: ANN001
    """Image keys, from the listing alone (opening each array costs a metadata read)."""
    return sorted(k for k in group["data"].array_keys() if k.startswith(IMAGE_PREFIX))


def _camera(group, name: str, stop: int):  # noqa: ANN001, ANN202 (zarr.Array)
    arr = group["data"][name]
    if arr.shape[0] < stop:
        raise FrameError(f"{name} does not cover the episode yet (a torn append)", "episode_id")
    return arr


def episode_frames(store_root: Path, store_index: int) -> EpisodeFrames:
    """Cameras and frame count of one episode (no cameras: a state-only dataset)."""
    group = _group(store_root)
    start, stop = _rows(group, store_index)
    names = _camera_names(group)
    shape = _camera(group, names[0], stop).shape if names else None
    return EpisodeFrames(
        cameras=tuple(names),
        frames=stop - start,
        height=int(shape[1]) if shape else None,
        width=int(shape[2]) if shape else None,
    )


def read_frame(store_root: Path, store_index: int, camera: str, index: int) -> np.ndarray:
    """Frame `index` (0-based within the episode) of `camera`: (H, W, 3) uint8."""
    group = _group(store_root)
    start, stop = _rows(group, store_index)
    names = _camera_names(group)
    if camera not in names:
        have = ", ".join(names) or "none (state observations)"
        raise FrameError(f"no camera {camera!r} in this episode; cameras: {have}", "camera")
    if not 0 <= index < stop - start:
        raise FrameError(f"frame {index} out of range: the episode has {stop - start}", "index")
    return np.asarray(_camera(group, camera, stop)[start + index], dtype=np.uint8)


def encode_png(rgb: np.ndarray) -> bytes:
    """Lossless, so the page shows exactly the pixels the policy was trained on."""
    from PIL import Image

    buf = io.BytesIO()
    Image.fromarray(np.ascontiguousarray(rgb, dtype=np.uint8)).save(buf, format="PNG")
    return buf.getvalue()
