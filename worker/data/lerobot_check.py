"""The checker of a LeRobot v3 layout (docs/specs/lerobot_v3.md, "Invariants"): what an export
must pass and what an import refuses. Every problem is one sentence naming the file and the
field, so a broken layout says what is wrong instead of failing later in a reader.

`validate_layout(root)` returns the list of problems (empty: valid); `check_layout(root)`
raises `LayoutError` with them.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq

from worker.data.lerobot_v3 import (
    CODEBASE_VERSION,
    INDEX_FEATURES,
    INFO,
    STAT_NAMES,
    STATS,
    TASKS,
    LayoutError,
    array_stats,
    column_values,
)
from worker.data.video import VideoError, read_video

INFO_KEYS = (
    "codebase_version", "fps", "features", "total_episodes", "total_frames", "total_tasks",
    "chunks_size", "data_files_size_in_mb", "video_files_size_in_mb", "data_path",
    "video_path", "robot_type", "splits",
)  # fmt: skip
VIDEO_INFO_KEYS = (
    "video.height", "video.width", "video.codec", "video.pix_fmt", "video.fps",
    "video.channels", "video.is_depth_map", "has_audio",
)  # fmt: skip
EPISODE_COLUMNS = (
    "episode_index", "tasks", "length", "data/chunk_index", "data/file_index",
    "dataset_from_index", "dataset_to_index", "meta/episodes/chunk_index",
    "meta/episodes/file_index",
)  # fmt: skip
VIDEO_COLUMNS = ("chunk_index", "file_index", "from_timestamp", "to_timestamp")
STATS_RTOL, STATS_ATOL = 1e-5, 1e-6


def check_layout(root: Path, decode_videos: bool = True) -> None:
    problems = validate_layout(root, decode_videos)
    if problems:
        raise LayoutError(problems)


def validate_layout(root: Path, decode_videos: bool = True) -> list[str]:
    """Every problem found in the layout at `root`; [] when it is a valid LeRobot v3 dataset."""
    root = Path(root)
    if not root.is_dir():
        return [f"{root}: not a folder"]
    problems: list[str] = []
    info = _check_info(root, problems)
    if info is None:
        return problems
    tasks = _check_tasks(root, info, problems)
    episodes = _check_episodes(root, info, tasks, problems)
    if episodes is None:
        return problems
    _check_data(root, info, episodes, problems)
    if decode_videos:
        _check_videos(root, info, episodes, problems)
    return problems


def _check_info(root: Path, problems: list[str]) -> dict[str, Any] | None:
    path = root / INFO
    if not path.is_file():
        problems.append(f"{INFO}: missing")
        return None
    try:
        info = json.loads(path.read_text())
    except json.JSONDecodeError as exc:
        problems.append(f"{INFO}: not JSON ({exc})")
        return None
    missing = [k for k in INFO_KEYS if k not in info]
    if missing:
        problems.append(f"{INFO}: missing keys {missing}")
        return None
    if info["codebase_version"] != CODEBASE_VERSION:
        problems.append(
            f"{INFO}: codebase_version is {info['codebase_version']!r}, not {CODEBASE_VERSION!r}"
        )
    if not isinstance(info["fps"], int) or info["fps"] <= 0:
        problems.append(f"{INFO}: fps must be a positive int, got {info['fps']!r}")
        return None
    features = info["features"]
    for name, dtype in INDEX_FEATURES.items():
        f = features.get(name)
        if f is None:
            problems.append(f"{INFO}: features lacks {name!r}")
        elif f.get("dtype") != dtype:
            problems.append(f"{INFO}: features.{name}.dtype is {f.get('dtype')!r}, not {dtype!r}")
    for name, f in features.items():
        absent = [k for k in ("dtype", "shape", "names") if k not in f]
        if absent:
            problems.append(f"{INFO}: features.{name} lacks {absent}")
            continue
        if f["dtype"] == "video":
            lacking = [k for k in VIDEO_INFO_KEYS if k not in (f.get("info") or {})]
            if lacking:
                problems.append(f"{INFO}: features.{name}.info lacks {lacking}")
        elif f["dtype"] != "image":
            try:
                np.dtype(f["dtype"])
            except TypeError:
                problems.append(f"{INFO}: features.{name}.dtype {f['dtype']!r} is no dtype")
    has_video = any(f.get("dtype") == "video" for f in features.values())
    if has_video and not info["video_path"]:
        problems.append(f"{INFO}: video_path is empty but there are video features")
    if info["splits"].get("train") != f"0:{info['total_episodes']}":
        problems.append(
            f"{INFO}: splits.train is {info['splits'].get('train')!r}, "
            f"not '0:{info['total_episodes']}'"
        )
    return None if any(p.startswith(f"{INFO}: features") for p in problems) else info


def _check_tasks(root: Path, info: dict[str, Any], problems: list[str]) -> set[str]:
    path = root / TASKS
    if not path.is_file():
        problems.append(f"{TASKS}: missing")
        return set()
    table = pq.read_table(path)
    if "task" not in table.column_names or "task_index" not in table.column_names:
        problems.append(f"{TASKS}: needs a 'task' index and a 'task_index' column")
        return set()
    idx = table.column("task_index").to_pylist()
    if sorted(idx) != list(range(len(idx))):
        problems.append(f"{TASKS}: task_index is not 0..{len(idx) - 1}")
    if info["total_tasks"] != len(idx):
        problems.append(f"{INFO}: total_tasks is {info['total_tasks']}, {TASKS} has {len(idx)}")
    return set(table.column("task").to_pylist())


def _check_episodes(
    root: Path, info: dict[str, Any], tasks: set[str], problems: list[str]
) -> list[dict[str, Any]] | None:
    files = sorted((root / "meta" / "episodes").glob("chunk-*/file-*.parquet"))
    if not files:
        problems.append("meta/episodes: no chunk-*/file-*.parquet")
        return None
    table = pa.concat_tables([pq.read_table(p) for p in files], promote_options="default")
    videos = [n for n, f in info["features"].items() if f["dtype"] == "video"]
    need = [*EPISODE_COLUMNS, *(f"videos/{v}/{c}" for v in videos for c in VIDEO_COLUMNS)]
    missing = [c for c in need if c not in table.column_names]
    if missing:
        problems.append(f"meta/episodes: missing columns {missing}")
        return None
    rows = sorted(table.to_pylist(), key=lambda r: r["episode_index"])
    indices = [r["episode_index"] for r in rows]
    if indices != list(range(len(rows))):
        problems.append(f"meta/episodes: episode_index is not 0..{len(rows) - 1}")
    if info["total_episodes"] != len(rows):
        problems.append(
            f"{INFO}: total_episodes is {info['total_episodes']}, meta/episodes has {len(rows)}"
        )
    expected_from = 0
    for r in rows:
        e = r["episode_index"]
        if r["dataset_to_index"] - r["dataset_from_index"] != r["length"]:
            problems.append(
                f"meta/episodes: episode {e} length {r['length']} != dataset_to_index - "
                f"dataset_from_index ({r['dataset_to_index'] - r['dataset_from_index']})"
            )
        if r["dataset_from_index"] != expected_from:
            problems.append(
                f"meta/episodes: episode {e} starts at index {r['dataset_from_index']}, "
                f"expected {expected_from}"
            )
        expected_from = r["dataset_to_index"]
        unknown = [t for t in r["tasks"] or [] if t not in tasks]
        if tasks and unknown:
            problems.append(f"meta/episodes: episode {e} names tasks {unknown} not in {TASKS}")
    total = sum(r["length"] for r in rows)
    if info["total_frames"] != total:
        problems.append(
            f"{INFO}: total_frames is {info['total_frames']}, the episodes' lengths sum to {total}"
        )
    return rows


def _check_data(
    root: Path, info: dict[str, Any], episodes: list[dict[str, Any]], problems: list[str]
) -> None:
    fps = info["fps"]
    lowdim = {n: f for n, f in info["features"].items() if f["dtype"] not in ("video", "image")}
    files = sorted({(r["data/chunk_index"], r["data/file_index"]) for r in episodes})
    tables = []
    for chunk, file in files:
        rel = info["data_path"].format(chunk_index=chunk, file_index=file)
        if not (root / rel).is_file():
            problems.append(f"{rel}: missing (episodes refer to it)")
            continue
        t = pq.read_table(root / rel)
        absent = [n for n in lowdim if n not in t.column_names]
        if absent:
            problems.append(f"{rel}: missing columns {absent}")
            continue
        for name, f in lowdim.items():
            width = int(np.prod(f["shape"]))
            got = column_values(t, name).reshape(t.num_rows, -1).shape[1] if t.num_rows else 0
            if t.num_rows and got != width:
                problems.append(
                    f"{rel}: column {name} has {got} values a frame, shape says {width}"
                )
        tables.append(t.select(list(lowdim)))
    if len(tables) != len(files) or any(p.startswith("data/") for p in problems):
        return
    data = pa.concat_tables(tables)
    N = data.num_rows
    if info["total_frames"] != N:
        problems.append(f"{INFO}: total_frames is {info['total_frames']}, data files hold {N}")
    index = np.asarray(data.column("index"))
    if not np.array_equal(index, np.arange(N)):
        problems.append(f"data: index is not 0..{N - 1} in file order")
    ep = np.asarray(data.column("episode_index"))
    frame = np.asarray(data.column("frame_index"))
    ts = np.asarray(data.column("timestamp"), dtype=np.float64)
    n_tasks = info["total_tasks"]
    task = np.asarray(data.column("task_index"))
    if len(task) and (task.min() < 0 or task.max() >= n_tasks):
        problems.append(f"data: task_index outside 0..{n_tasks - 1}")
    for r in episodes:
        e, T = r["episode_index"], r["length"]
        rows = np.flatnonzero(ep == e)
        if len(rows) != T:
            problems.append(f"data: episode {e} has {len(rows)} frames, meta/episodes says {T}")
            continue
        if T and rows[-1] - rows[0] + 1 != T:
            problems.append(f"data: episode {e}'s frames are not contiguous")
            continue
        if not np.array_equal(frame[rows], np.arange(T)):
            problems.append(f"data: episode {e}'s frame_index is not 0..{T - 1}")
        if T and index[rows[0]] != r["dataset_from_index"]:
            problems.append(
                f"data: episode {e} starts at index {index[rows[0]]}, "
                f"meta/episodes says {r['dataset_from_index']}"
            )
        if not np.allclose(ts[rows], frame[rows] / fps, atol=1e-4):
            problems.append(f"data: episode {e}'s timestamp is not frame_index / fps")
    _check_stats(root, lowdim, data, problems)


def _check_stats(root: Path, lowdim: dict[str, Any], data: pa.Table, problems: list[str]) -> None:
    path = root / STATS
    if not path.is_file():
        problems.append(f"{STATS}: missing")
        return
    stats = json.loads(path.read_text())
    for name in lowdim:
        have = stats.get(name)
        if have is None:
            problems.append(f"{STATS}: no entry for feature {name!r}")
            continue
        absent = [s for s in STAT_NAMES if s not in have]
        if absent:
            problems.append(f"{STATS}: {name} lacks {absent}")
            continue
        values = column_values(data, name).reshape(data.num_rows, -1)
        for stat, want in array_stats(values).items():
            got = np.asarray(have[stat], dtype=np.float64).reshape(-1)
            if got.shape != want.reshape(-1).shape or not np.allclose(
                got, want.reshape(-1), rtol=STATS_RTOL, atol=STATS_ATOL
            ):
                problems.append(f"{STATS}: {name}.{stat} differs from the data's")


def _check_videos(
    root: Path, info: dict[str, Any], episodes: list[dict[str, Any]], problems: list[str]
) -> None:
    fps = info["fps"]
    for name, f in info["features"].items():
        if f["dtype"] != "video":
            continue
        vinfo = f["info"]
        by_file: dict[tuple[int, int], list[dict[str, Any]]] = {}
        for r in episodes:
            key = (r[f"videos/{name}/chunk_index"], r[f"videos/{name}/file_index"])
            by_file.setdefault(key, []).append(r)
        for (chunk, file), rows in sorted(by_file.items()):
            rel = info["video_path"].format(video_key=name, chunk_index=chunk, file_index=file)
            try:
                frames, meta = read_video(root / rel)
            except VideoError as exc:
                problems.append(f"{rel}: {exc}".replace(f"{root / rel}: ", ""))
                continue
            W, H = meta["size"]
            if (vinfo["video.height"], vinfo["video.width"]) != (H, W):
                problems.append(
                    f"{rel}: frames are {W}x{H}, info says "
                    f"{vinfo['video.width']}x{vinfo['video.height']}"
                )
            for r in rows:
                e, T = r["episode_index"], r["length"]
                a = int(round(r[f"videos/{name}/from_timestamp"] * fps))
                b = int(round(r[f"videos/{name}/to_timestamp"] * fps))
                got = max(0, min(b, len(frames)) - a)
                if b - a != T or got != T:
                    problems.append(
                        f"{rel}: episode {e} has {got} video frames "
                        f"(timestamps span {b - a}), its length is {T}"
                    )
