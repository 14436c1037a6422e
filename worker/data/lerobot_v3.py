"""LeRobot dataset format v3.0: export an episode source, import a layout into a zarr store.

Written with pyarrow and the ffmpeg of imageio-ffmpeg (lerobot itself does not install beside
this torch); docs/specs/lerobot_v3.md says what the layout holds, how our keys map onto its
features and why. The checker that an export passes and a broken layout fails is
`worker/data/lerobot_check.py`.

Mapping (store key -> feature): ``actions`` -> ``action``; ``joints`` + ``prev_grip`` ->
``observation.state`` (concatenated); ``box_pose`` -> ``observation.environment_state``;
``cam_<x>`` -> ``observation.images.<x>`` (an MP4 per camera); any other key ``k`` ->
``observation.<k>`` (flattened). Dtypes are kept, so the round trip is exact; info.json's
``constraint_lab`` block records the mapping, episode attributes travel in the episodes
parquet's ``constraint_lab/attrs`` column (JSON), and the labels a user gave (manual outcome,
include, tags, note) in its ``constraint_lab/labels`` column (JSON; absent when none were given).
"""

from __future__ import annotations

import json
import os
import shutil
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq

from control.job_kinds import LEROBOT_TASK
from control.vocab import ACTIONS, ARM_NAMES, OBS_BOX_POSE, OBS_JOINTS, OBS_PREV_GRIP, OUTCOMES
from worker.data.artifacts import write_atomic
from worker.data.store import IMAGE_PREFIX, EpisodeStore, is_image_key
from worker.data.video import CODECS, VideoWriter, read_video
from worker.data.views import EpisodeSource

CODEBASE_VERSION = "v3.0"
DATA_PATH = "data/chunk-{chunk_index:03d}/file-{file_index:03d}.parquet"
VIDEO_PATH = "videos/{video_key}/chunk-{chunk_index:03d}/file-{file_index:03d}.mp4"
EPISODES_PATH = "meta/episodes/chunk-{chunk_index:03d}/file-{file_index:03d}.parquet"
INFO, STATS, TASKS = "meta/info.json", "meta/stats.json", "meta/tasks.parquet"
EXT = "constraint_lab"  # our block in info.json and our column prefix
ATTRS_COLUMN = f"{EXT}/attrs"
LABELS_COLUMN = f"{EXT}/labels"
LABEL_KEYS = ("outcome_manual", "include", "tags", "note")  # what a user edits on an episode
IMAGE_FEATURE_PREFIX = "observation.images."
DEFAULT_TASK = LEROBOT_TASK
ROBOT_TYPE = "bimanual_kuka_iiwa14"
INDEX_FEATURES: dict[str, str] = {
    "timestamp": "float32",
    "frame_index": "int64",
    "episode_index": "int64",
    "index": "int64",
    "task_index": "int64",
}
QUANTILES = {"q01": 0.01, "q10": 0.10, "q50": 0.50, "q90": 0.90, "q99": 0.99}
STAT_NAMES = ("min", "max", "mean", "std", "count", *QUANTILES)
ProgressFn = Callable[[float, str], None]


class LayoutError(ValueError):
    """A LeRobot layout is broken; `problems` names each thing that is wrong."""

    def __init__(self, problems: Sequence[str]) -> None:
        self.problems = list(problems)
        super().__init__("; ".join(self.problems))


@dataclass(frozen=True)
class ExportOptions:
    """How an export is written; the file limits are LeRobot's defaults."""

    fps: int = 10
    task: str = DEFAULT_TASK
    robot_type: str = ROBOT_TYPE
    video_codec: str = "lossless"
    chunks_size: int = 1000
    data_file_mb: float = 100.0
    video_file_mb: float = 200.0


@dataclass(frozen=True)
class Part:
    """One store key inside a feature: columns [start, stop) of the flattened feature."""

    key: str
    start: int
    stop: int
    shape: tuple[int, ...]  # per-frame shape in the store
    dtype: str

    def to_json(self) -> dict[str, Any]:
        return {"key": self.key, "start": self.start, "stop": self.stop,
                "shape": list(self.shape), "dtype": self.dtype}  # fmt: skip


@dataclass
class Feature:
    name: str
    dtype: str  # numpy dtype name, or "video"
    shape: tuple[int, ...]
    names: list[str] | None
    parts: list[Part] = field(default_factory=list)

    @property
    def is_video(self) -> bool:
        return self.dtype == "video"


# ---- the mapping ---------------------------------------------------------------------------


def _component_names(key: str, shape: tuple[int, ...]) -> list[str]:
    n = int(np.prod(shape)) if shape else 1
    if key in (ACTIONS, OBS_JOINTS) and n in (14, 16):
        names = [f"{arm}_q{j}" for arm in ARM_NAMES for j in range(1, 8)]
        return names + ([f"{arm}_grip" for arm in ARM_NAMES] if n == 16 else [])
    if key == OBS_PREV_GRIP and n == 2:
        return [f"{arm}_grip_prev" for arm in ARM_NAMES]
    if key == OBS_BOX_POSE and n == 7:
        return ["x", "y", "z", "qx", "qy", "qz", "qw"]
    return [key] if not shape else [f"{key}_{i}" for i in range(n)]


def feature_of(key: str) -> str:
    if key == ACTIONS:
        return "action"
    if key in (OBS_JOINTS, OBS_PREV_GRIP):
        return "observation.state"
    if key == OBS_BOX_POSE:
        return "observation.environment_state"
    if is_image_key(key):
        return IMAGE_FEATURE_PREFIX + key[len(IMAGE_PREFIX) :]
    return f"observation.{key}"


def plan_features(source: EpisodeSource) -> dict[str, Feature]:
    """Features of an export, from the source's keys, per-frame shapes and dtypes."""
    order = {ACTIONS: 0, OBS_JOINTS: 1, OBS_PREV_GRIP: 2, OBS_BOX_POSE: 3}
    keys = sorted(source.keys, key=lambda k: (order.get(k, 9), k))
    features: dict[str, Feature] = {}
    grouped: dict[str, list[str]] = {}
    for key in keys:
        grouped.setdefault(feature_of(key), []).append(key)
    for name, members in grouped.items():
        arrays = [source.array(k) for k in members]
        if is_image_key(members[0]):
            _, H, W, C = arrays[0].shape
            features[name] = Feature(name, "video", (H, W, C), ["height", "width", "channels"])
            features[name].parts.append(Part(members[0], 0, 1, (H, W, C), "uint8"))
            continue
        dtypes = [np.dtype(a.dtype) for a in arrays]
        dtype = np.result_type(*dtypes) if len(dtypes) > 1 else dtypes[0]
        if len(members) > 1 and not all(np.issubdtype(d, np.floating) for d in dtypes):
            raise ValueError(f"{name}: only float keys are concatenated, got {dtypes}")
        parts, names, start = [], [], 0
        for k, a, d in zip(members, arrays, dtypes, strict=True):
            shape = tuple(int(s) for s in a.shape[1:])
            n = int(np.prod(shape)) if shape else 1
            parts.append(Part(k, start, start + n, shape, d.name))
            names += _component_names(k, shape)
            start += n
        features[name] = Feature(name, np.dtype(dtype).name, (start,), names, parts)
    return features


def _feature_values(feature: Feature, data: dict[str, np.ndarray], T: int) -> np.ndarray:
    """(T, n) array of a non-video feature for one episode."""
    cols = [np.asarray(data[p.key]).reshape(T, -1).astype(feature.dtype) for p in feature.parts]
    return np.concatenate(cols, axis=1) if len(cols) > 1 else cols[0]


# ---- statistics ----------------------------------------------------------------------------


def array_stats(values: np.ndarray) -> dict[str, np.ndarray]:
    """min, max, mean, std (population), count and quantiles per column of (N, n) values."""
    v = np.asarray(values, dtype=np.float64).reshape(len(values), -1)
    out = {
        "min": v.min(axis=0),
        "max": v.max(axis=0),
        "mean": v.mean(axis=0),
        "std": v.std(axis=0),
        "count": np.array([len(v)], dtype=np.int64),
    }
    for name, q in QUANTILES.items():
        out[name] = np.quantile(v, q, axis=0)
    return out


def _hist_quantile(hist: np.ndarray, q: float) -> float:
    """np.quantile(x, q) ("linear") of the uint8 values whose counts are `hist`."""
    cum = np.cumsum(hist)
    N = int(cum[-1])
    h = (N - 1) * q
    lo = int(np.floor(h))

    def order_stat(i: int) -> float:
        return float(np.searchsorted(cum, i + 1))

    a = order_stat(lo)
    b = order_stat(min(lo + 1, N - 1))
    return a + (h - lo) * (b - a)


def image_stats(hist: np.ndarray, n_frames: int) -> dict[str, np.ndarray]:
    """Per-channel statistics of images scaled to [0, 1] (LeRobot's shape (3, 1, 1)), from
    (3, 256) value histograms: exact, and additive across episodes."""
    levels = np.arange(256) / 255.0
    n = hist.sum(axis=1)
    mean = (hist * levels).sum(axis=1) / n
    var = (hist * levels**2).sum(axis=1) / n - mean**2
    nz = [np.flatnonzero(h) for h in hist]
    out = {
        "min": np.array([z[0] for z in nz]) / 255.0,
        "max": np.array([z[-1] for z in nz]) / 255.0,
        "mean": mean,
        "std": np.sqrt(np.maximum(var, 0.0)),
        "count": np.array([n_frames], dtype=np.int64),
    }
    for name, q in QUANTILES.items():
        out[name] = np.array([_hist_quantile(h, q) for h in hist]) / 255.0
    return {k: (v if k == "count" else v.reshape(3, 1, 1)) for k, v in out.items()}


def _histogram(frames: np.ndarray) -> np.ndarray:
    f = np.asarray(frames).reshape(-1, 3)
    return np.stack([np.bincount(f[:, c], minlength=256) for c in range(3)])


def stats_json(stats: dict[str, np.ndarray]) -> dict[str, Any]:
    return {k: np.asarray(v).tolist() for k, v in stats.items()}


# ---- writing -------------------------------------------------------------------------------


def _arrow_column(values: np.ndarray, dtype: str) -> pa.Array:
    """(T,) scalars as a plain column, (T, n) as a fixed-size list (what HF datasets reads as
    Sequence(length=n))."""
    values = np.ascontiguousarray(values, dtype=dtype)
    if values.ndim == 1:
        return pa.array(values)
    flat = pa.array(values.reshape(-1))
    return pa.FixedSizeListArray.from_arrays(flat, values.shape[1])


def _write_parquet(path: Path, table: pa.Table) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(f".{path.name}.tmp-{os.getpid()}")
    pq.write_table(table, tmp, compression="snappy")
    os.replace(tmp, path)


def _tasks_table(tasks: list[str]) -> pa.Table:
    """tasks.parquet as pandas writes a frame indexed by "task" (LeRobot reads it so)."""
    table = pa.table(
        {"task_index": pa.array(range(len(tasks)), pa.int64()), "task": pa.array(tasks)}
    )
    pandas_meta = {
        "index_columns": ["task"],
        "column_indexes": [],
        "columns": [
            {
                "name": "task_index",
                "field_name": "task_index",
                "pandas_type": "int64",
                "numpy_type": "int64",
                "metadata": None,
            },
            {
                "name": "task",
                "field_name": "task",
                "pandas_type": "unicode",
                "numpy_type": "object",
                "metadata": None,
            },
        ],  # fmt: skip
        "creator": {"library": "pyarrow", "version": pa.__version__},
        "pandas_version": "2.2.0",
    }
    return table.replace_schema_metadata({b"pandas": json.dumps(pandas_meta).encode()})


class _FileRoller:
    """chunk/file indices of LeRobot's path template: a new file past a size, 1000 a chunk."""

    def __init__(self, chunks_size: int) -> None:
        self.chunks_size = chunks_size
        self.chunk, self.file = 0, 0

    def advance(self) -> None:
        self.file += 1
        if self.file >= self.chunks_size:
            self.chunk, self.file = self.chunk + 1, 0


def export_lerobot(
    source: EpisodeSource,
    out: Path,
    options: ExportOptions | None = None,
    dataset_attrs: dict[str, Any] | None = None,
    progress: ProgressFn | None = None,
    labels: Sequence[dict[str, Any]] | None = None,
) -> dict[str, Any]:
    """Write `source` (a store or view) as a LeRobot v3 dataset at `out` (must not exist).
    `labels`: one dict of LABEL_KEYS per episode of `source`, in its order (the DB's labels).

    The layout is built in a temporary sibling folder and renamed into place at the end, so
    `out` either holds a whole export or does not exist. Returns a summary (counts, files).
    """
    opts = options or ExportOptions()
    out = Path(out)
    if out.exists():
        raise FileExistsError(f"{out} already exists")
    if source.n_episodes == 0:
        raise ValueError("the source has no episodes to export")
    if opts.video_codec not in CODECS:
        raise ValueError(f"video_codec: one of {sorted(CODECS)}, not {opts.video_codec!r}")
    if labels is not None and len(labels) != source.n_episodes:
        raise ValueError(f"labels: {len(labels)} for {source.n_episodes} episodes")
    tmp = out.with_name(f".{out.name}.tmp-{os.getpid()}")
    shutil.rmtree(tmp, ignore_errors=True)
    tmp.mkdir(parents=True)
    try:
        summary = _write_layout(source, tmp, opts, dataset_attrs or {}, progress, labels)
        os.replace(tmp, out)
    except BaseException:
        shutil.rmtree(tmp, ignore_errors=True)
        raise
    return summary


def _write_layout(
    source: EpisodeSource,
    root: Path,
    opts: ExportOptions,
    dataset_attrs: dict[str, Any],
    progress: ProgressFn | None,
    labels: Sequence[dict[str, Any]] | None = None,
) -> dict[str, Any]:
    features = plan_features(source)
    lowdim = [f for f in features.values() if not f.is_video]
    videos = [f for f in features.values() if f.is_video]
    fps = int(opts.fps)
    data_roll = _FileRoller(opts.chunks_size)
    pending: list[pa.Table] = []
    pending_bytes = 0
    writers: dict[str, VideoWriter] = {}
    video_rolls = {f.name: _FileRoller(opts.chunks_size) for f in videos}
    all_values: dict[str, list[np.ndarray]] = {f.name: [] for f in lowdim}
    all_values.update({k: [] for k in INDEX_FEATURES})
    hists = {f.name: np.zeros((3, 256), dtype=np.int64) for f in videos}
    episode_rows: list[dict[str, Any]] = []
    n_files = {"data": 0, "video": 0}
    global_index = 0

    def flush_data() -> None:
        nonlocal pending, pending_bytes
        if pending:
            path = root / DATA_PATH.format(chunk_index=data_roll.chunk, file_index=data_roll.file)
            _write_parquet(path, pa.concat_tables(pending))
            n_files["data"] += 1
            data_roll.advance()
        pending, pending_bytes = [], 0

    try:
        for e in range(source.n_episodes):
            data = source.episode(e)
            T = len(next(iter(data.values())))
            frame_index = np.arange(T, dtype=np.int64)
            columns: dict[str, np.ndarray] = {
                "timestamp": (frame_index / fps).astype(np.float32),
                "frame_index": frame_index,
                "episode_index": np.full(T, e, dtype=np.int64),
                "index": np.arange(global_index, global_index + T, dtype=np.int64),
                "task_index": np.zeros(T, dtype=np.int64),
            }
            row: dict[str, Any] = {"episode_index": e, "tasks": [opts.task], "length": T}
            for f in lowdim:
                columns[f.name] = _feature_values(f, data, T)
            for name, values in columns.items():
                all_values[name].append(values)
                for stat, v in array_stats(values).items():
                    row[f"stats/{name}/{stat}"] = np.asarray(v).reshape(-1).tolist()
            dtypes = {**INDEX_FEATURES, **{f.name: f.dtype for f in lowdim}}
            table = pa.table({n: _arrow_column(v, dtypes[n]) for n, v in columns.items()})
            if pending and pending_bytes + table.nbytes > opts.data_file_mb * 1e6:
                flush_data()
            row["data/chunk_index"], row["data/file_index"] = data_roll.chunk, data_roll.file
            pending.append(table)
            pending_bytes += table.nbytes
            row["dataset_from_index"] = global_index
            row["dataset_to_index"] = global_index + T
            for f in videos:
                frames = np.asarray(data[f.parts[0].key])
                roll, w = video_rolls[f.name], writers.get(f.name)
                if w is not None and w.bytes_written() > opts.video_file_mb * 1e6:
                    w.close()
                    n_files["video"] += 1
                    roll.advance()
                    w = None
                if w is None:
                    path = root / VIDEO_PATH.format(
                        video_key=f.name, chunk_index=roll.chunk, file_index=roll.file
                    )
                    w = writers[f.name] = VideoWriter(
                        path, f.shape[1], f.shape[0], fps, opts.video_codec
                    )
                start = w.frames
                w.write(frames)
                hist = _histogram(frames)
                hists[f.name] += hist
                for stat, v in image_stats(hist, T).items():
                    row[f"stats/{f.name}/{stat}"] = np.asarray(v).reshape(-1).tolist()
                row[f"videos/{f.name}/chunk_index"] = roll.chunk
                row[f"videos/{f.name}/file_index"] = roll.file
                row[f"videos/{f.name}/from_timestamp"] = start / fps
                row[f"videos/{f.name}/to_timestamp"] = (start + T) / fps
            row["meta/episodes/chunk_index"], row["meta/episodes/file_index"] = 0, 0
            row[ATTRS_COLUMN] = json.dumps(source.episode_attrs(e), separators=(",", ":"))
            if labels is not None:
                row[LABELS_COLUMN] = json.dumps(
                    {k: labels[e][k] for k in LABEL_KEYS if k in labels[e]}, separators=(",", ":")
                )
            episode_rows.append(row)
            global_index += T
            if progress is not None:
                progress((e + 1) / source.n_episodes, f"{e + 1}/{source.n_episodes} episodes")
        flush_data()
        for w in writers.values():
            w.close()
            n_files["video"] += 1
        writers.clear()
    finally:
        for w in writers.values():
            w.abort()

    stats = {n: stats_json(array_stats(np.concatenate(v))) for n, v in all_values.items()}
    for f in videos:
        stats[f.name] = stats_json(image_stats(hists[f.name], global_index))
    _write_parquet(root / EPISODES_PATH.format(chunk_index=0, file_index=0),
                   pa.Table.from_pylist(episode_rows))  # fmt: skip
    _write_parquet(root / TASKS, _tasks_table([opts.task]))
    write_atomic(root / STATS, json.dumps(stats, indent=2).encode())
    info = _info(features, opts, source.n_episodes, global_index, dataset_attrs)
    write_atomic(root / INFO, json.dumps(info, indent=2).encode())
    return {
        "episodes": source.n_episodes,
        "frames": global_index,
        "data_files": n_files["data"],
        "video_files": n_files["video"],
        "cameras": [f.name for f in videos],
        "video_codec": opts.video_codec if videos else None,
    }


def _info(
    features: dict[str, Feature],
    opts: ExportOptions,
    n_episodes: int,
    n_frames: int,
    dataset_attrs: dict[str, Any],
) -> dict[str, Any]:
    codec = CODECS[opts.video_codec]
    out: dict[str, Any] = {}
    for f in features.values():
        entry: dict[str, Any] = {"dtype": f.dtype, "shape": list(f.shape), "names": f.names}
        if f.is_video:
            H, W, C = f.shape
            entry["info"] = {
                "video.height": H, "video.width": W, "video.codec": codec.codec_name,
                "video.pix_fmt": codec.pix_fmt, "video.is_depth_map": False,
                "video.fps": int(opts.fps), "video.channels": C, "has_audio": False,
            }  # fmt: skip
        out[f.name] = entry
    for name, dtype in INDEX_FEATURES.items():
        out[name] = {"dtype": dtype, "shape": [1], "names": None}
    n_videos = sum(f.is_video for f in features.values())
    return {
        "codebase_version": CODEBASE_VERSION,
        "robot_type": opts.robot_type,
        "total_episodes": n_episodes,
        "total_frames": n_frames,
        "total_tasks": 1,
        "chunks_size": opts.chunks_size,
        "data_files_size_in_mb": opts.data_file_mb,
        "video_files_size_in_mb": opts.video_file_mb,
        "fps": int(opts.fps),
        "splits": {"train": f"0:{n_episodes}"},
        "data_path": DATA_PATH,
        "video_path": VIDEO_PATH if n_videos else None,
        "features": out,
        EXT: {
            "format": 1,
            "video_encoder": (
                {
                    "ffmpeg_codec": codec.ffmpeg_codec,
                    "params": list(codec.params),
                    "lossless": codec.lossless,
                }
                if n_videos
                else None
            ),  # fmt: skip
            "features": {
                f.name: [p.to_json() for p in f.parts] for f in features.values() if f.parts
            },
            "dataset_attrs": dataset_attrs,
        },
    }


# ---- reading -------------------------------------------------------------------------------


def read_json(path: Path) -> dict[str, Any]:
    return json.loads(Path(path).read_text())


def read_episodes(root: Path) -> pa.Table:
    files = sorted((root / "meta" / "episodes").glob("chunk-*/file-*.parquet"))
    return pa.concat_tables([pq.read_table(p) for p in files])


def _parts_for(info: dict[str, Any]) -> dict[str, list[Part]]:
    """Store keys per feature: our recorded mapping, or a generic one for foreign datasets
    (``action`` -> actions, ``observation.images.x`` -> cam_x, ``observation.y`` -> y)."""
    ext = (info.get(EXT) or {}).get("features")
    if ext:
        return {name: [Part(p["key"], p["start"], p["stop"], tuple(p["shape"]), p["dtype"])
                       for p in parts] for name, parts in ext.items()}  # fmt: skip
    out: dict[str, list[Part]] = {}
    for name, f in info["features"].items():
        if name in INDEX_FEATURES:
            continue
        shape = tuple(int(s) for s in f["shape"])
        if f["dtype"] in ("video", "image"):
            key = IMAGE_PREFIX + name.removeprefix(IMAGE_FEATURE_PREFIX).replace(".", "_")
            out[name] = [Part(key, 0, 1, shape, "uint8")]
            continue
        key = "actions" if name == "action" else name.removeprefix("observation.")
        n = int(np.prod(shape))
        out[name] = [Part(key.replace(".", "_"), 0, n, shape if n > 1 else (), f["dtype"])]
    return out


def column_values(table: pa.Table, name: str) -> np.ndarray:
    col = table.column(name).combine_chunks()
    if pa.types.is_fixed_size_list(col.type) or pa.types.is_list(col.type):
        flat = col.flatten().to_numpy(zero_copy_only=False)
        return flat.reshape(len(col), -1)
    return col.to_numpy(zero_copy_only=False)


def checked_labels(labels: Any, episode: int) -> dict[str, Any]:
    """An imported episode's labels, refused (ValueError naming the field) unless they have the
    shapes the dataset page writes: they come from a file a user supplied."""
    where = f"episode {episode}: {LABELS_COLUMN}"
    if not isinstance(labels, dict) or set(labels) - set(LABEL_KEYS):
        raise ValueError(f"{where} must be an object with keys among {list(LABEL_KEYS)}")
    outcome = labels.get("outcome_manual")
    if outcome is not None and outcome not in OUTCOMES:
        raise ValueError(f"{where}.outcome_manual must be one of {list(OUTCOMES)} or null")
    if "include" in labels and not isinstance(labels["include"], bool):
        raise ValueError(f"{where}.include must be true or false")
    tags = labels.get("tags", [])
    if not isinstance(tags, list) or not all(isinstance(t, str) for t in tags):
        raise ValueError(f"{where}.tags must be a list of strings")
    if not isinstance(labels.get("note", ""), str):
        raise ValueError(f"{where}.note must be a string")
    return dict(labels)


def import_lerobot(
    root: Path,
    store_path: Path,
    progress: ProgressFn | None = None,
) -> EpisodeStore:
    """A LeRobot v3 layout at `root` into a new episode store at `store_path`.

    Check the layout first (`lerobot_check.check_layout`: LayoutError lists what is wrong);
    the store is built under a temporary name and renamed at the end.
    """
    root = Path(root)
    info = read_json(root / INFO)
    parts = _parts_for(info)
    fps = int(info["fps"])
    episodes = read_episodes(root).to_pylist()
    episodes.sort(key=lambda r: r["episode_index"])
    store_path = Path(store_path)
    tmp = store_path.with_name(f".{store_path.name}.tmp-{os.getpid()}")
    shutil.rmtree(tmp, ignore_errors=True)
    dataset_attrs = dict((info.get(EXT) or {}).get("dataset_attrs") or {})
    dataset_attrs["imported_from"] = {"format": "lerobot", "codebase_version": CODEBASE_VERSION,
                                      "robot_type": info.get("robot_type"), "fps": fps}  # fmt: skip
    store = EpisodeStore.create(tmp, dataset_attrs)
    data_cache: dict[tuple[int, int], pa.Table] = {}
    video_cache: dict[tuple[str, int, int], np.ndarray] = {}
    try:
        for n, row in enumerate(episodes):
            key = (row["data/chunk_index"], row["data/file_index"])
            if key not in data_cache:
                data_cache.clear()  # files come in order: keep one at a time
                path = root / info["data_path"].format(chunk_index=key[0], file_index=key[1])
                data_cache[key] = pq.read_table(path)
            table = data_cache[key]
            ep_idx = np.asarray(table.column("episode_index"))
            rows = np.flatnonzero(ep_idx == row["episode_index"])
            sub = table.take(pa.array(rows))
            T = int(row["length"])
            data: dict[str, np.ndarray] = {}
            for name, feature_parts in parts.items():
                fdef = info["features"][name]
                if fdef["dtype"] in ("video", "image"):
                    data[feature_parts[0].key] = _episode_frames(
                        root, info, name, row, fps, T, video_cache
                    )
                    continue
                values = column_values(sub, name).reshape(T, -1)
                for p in feature_parts:
                    data[p.key] = values[:, p.start : p.stop].astype(p.dtype).reshape(T, *p.shape)
            own = row.get(ATTRS_COLUMN)
            attrs = json.loads(own) if own else {"tasks": row.get("tasks"), "source": "lerobot"}
            if row.get(LABELS_COLUMN):
                attrs["labels"] = checked_labels(json.loads(row[LABELS_COLUMN]), n)
            store.append_episode(data, attrs)
            if progress is not None:
                progress((n + 1) / len(episodes), f"{n + 1}/{len(episodes)} episodes")
        del store
        os.replace(tmp, store_path)
    except BaseException:
        shutil.rmtree(tmp, ignore_errors=True)
        raise
    return EpisodeStore.open(store_path, mode="r")


def _episode_frames(
    root: Path,
    info: dict[str, Any],
    name: str,
    row: dict[str, Any],
    fps: int,
    T: int,
    cache: dict[tuple[str, int, int], np.ndarray],
) -> np.ndarray:
    chunk, file = row[f"videos/{name}/chunk_index"], row[f"videos/{name}/file_index"]
    key = (name, chunk, file)
    if key not in cache:
        for k in [k for k in cache if k[0] == name]:
            del cache[k]
        path = root / info["video_path"].format(video_key=name, chunk_index=chunk, file_index=file)
        cache[key] = read_video(path)[0]
    start = int(round(row[f"videos/{name}/from_timestamp"] * fps))
    return cache[key][start : start + T]
