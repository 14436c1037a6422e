"""Per-episode files beside a store: the teleop stream (npz), a plot summary (JSON), and a
thumbnail (PNG), under `<store>/artifacts/<store_index:06d>/`. Each file is written to a
temporary name and renamed, so a reader never sees half a file."""

from __future__ import annotations

import io
import json
import os
from pathlib import Path
from typing import Any

import numpy as np


def episode_dir(store_root: Path, store_index: int) -> Path:
    return store_root / "artifacts" / f"{store_index:06d}"


def write_atomic(path: Path, payload: bytes) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(f".{path.name}.tmp-{os.getpid()}")
    with open(tmp, "wb") as f:
        f.write(payload)
        f.flush()
        os.fsync(f.fileno())
    os.replace(tmp, path)


def save_stream(store_root: Path, store_index: int, stream: dict[str, np.ndarray]) -> Path:
    """The teleop-rate command stream (for perturbation and replay); no object arrays."""
    buf = io.BytesIO()
    arrays = {k: np.asarray(v) for k, v in stream.items()}
    for k, v in arrays.items():
        if v.dtype == object:
            arrays[k] = v.astype(str)
    np.savez_compressed(buf, **arrays)
    path = episode_dir(store_root, store_index) / "stream.npz"
    write_atomic(path, buf.getvalue())
    return path


def load_stream(store_root: Path, store_index: int) -> dict[str, np.ndarray]:
    path = episode_dir(store_root, store_index) / "stream.npz"
    with np.load(path, allow_pickle=False) as z:
        return {k: z[k] for k in z.files}


def save_summary(store_root: Path, store_index: int, summary: dict[str, Any]) -> Path:
    path = episode_dir(store_root, store_index) / "summary.json"
    write_atomic(path, json.dumps(summary, separators=(",", ":")).encode())
    return path


def save_thumbnail(store_root: Path, store_index: int, rgb: np.ndarray) -> Path:
    from PIL import Image

    buf = io.BytesIO()
    Image.fromarray(np.asarray(rgb, dtype=np.uint8)).save(buf, format="PNG")
    path = episode_dir(store_root, store_index) / "thumbnail.png"
    write_atomic(path, buf.getvalue())
    return path
