"""LeRobot v3 export/import against ground truth: a zarr store -> LeRobot v3 -> zarr reproduces
every array (dtype included), the episode boundaries and attributes; the export passes the
checker; the checker names what is wrong in each broken layout."""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq
import pytest

from worker.data import synthetic
from worker.data.lerobot_check import check_layout, validate_layout
from worker.data.lerobot_v3 import (
    INFO,
    STATS,
    TASKS,
    ExportOptions,
    LayoutError,
    array_stats,
    export_lerobot,
    image_stats,
    import_lerobot,
)
from worker.data.store import EpisodeStore
from worker.data.video import read_video, write_video
from worker.data.views import select

CAMS = ("cam_front", "cam_side")
H264_MEAN_ABS_TOL = 4.0  # grey levels; measured 1.9 on these frames (chroma subsampling)


def make_store(path: Path, n: int = 3, cameras: tuple[str, ...] = CAMS) -> EpisodeStore:
    """Synthetic episodes of different lengths with every kind of key the recorder writes:
    float32 state, float64 (T, 2, 3), bool (T,), int8 (T,), and camera frames."""
    store = EpisodeStore.create(path, {"kind": "scripted", "note": "fixture"})
    rng = np.random.default_rng(7)
    for i in range(n):
        data, attrs = synthetic.episode(
            rng, n_reach=18 + 3 * i, n_carry=20, cameras=cameras, image_hw=(32, 40)
        )
        T = len(data["actions"])
        data["teleop_lock"] = np.arange(T) >= 18 + 3 * i
        data["teleop_p_WG"] = rng.normal(size=(T, 2, 3))
        data["teleop_control_arm"] = (np.arange(T) % 2).astype(np.int8)
        store.append_episode(data, {**attrs, "seed": 700 + i, "outcome": {"outcome": "I"}})
    return store


@pytest.fixture
def store(tmp_path: Path) -> EpisodeStore:
    return make_store(tmp_path / "src.zarr")


@pytest.fixture
def exported(store: EpisodeStore, tmp_path: Path) -> Path:
    out = tmp_path / "lerobot"
    export_lerobot(store, out, ExportOptions(), {"name": "fixture"})
    return out


def assert_same_store(a: EpisodeStore, b: EpisodeStore, image_tol: float | None = None) -> None:
    assert b.keys == a.keys
    assert np.array_equal(b.episode_ends, a.episode_ends)
    assert b.episode_lengths().tolist() == a.episode_lengths().tolist()
    for k in a.keys:
        x, y = a.array(k)[: a.n_steps], b.array(k)[: b.n_steps]
        assert y.dtype == x.dtype and y.shape == x.shape, k
        if image_tol is not None and k.startswith("cam_"):
            assert np.abs(y.astype(int) - x).mean() <= image_tol, k
        else:
            assert np.array_equal(x, y), k
    for i in range(a.n_episodes):
        assert b.episode_attrs(i) == a.episode_attrs(i)


def test_round_trip_is_exact_with_lossless_video(store, exported, tmp_path):
    assert validate_layout(exported) == []
    back = import_lerobot(exported, tmp_path / "back.zarr")
    assert_same_store(store, back)
    assert back.attrs["name"] == "fixture"
    assert back.attrs["imported_from"]["codebase_version"] == "v3.0"


def test_layout_holds_lerobot_conventions(store, exported):
    info = json.loads((exported / INFO).read_text())
    assert info["codebase_version"] == "v3.0" and info["fps"] == 10
    assert info["total_episodes"] == 3 and info["total_frames"] == store.n_steps
    assert info["splits"] == {"train": "0:3"}
    f = info["features"]
    assert f["action"]["shape"] == [16] and f["action"]["names"][-1] == "right_grip"
    assert f["observation.state"]["shape"] == [16]  # joints (14) + prev_grip (2)
    assert f["observation.environment_state"]["names"] == ["x", "y", "z", "qx", "qy", "qz", "qw"]
    assert f["observation.teleop_p_WG"] == {
        "dtype": "float64", "shape": [6], "names": [f"teleop_p_WG_{i}" for i in range(6)]
    }  # fmt: skip
    video = f["observation.images.front"]
    assert video["dtype"] == "video" and video["shape"] == [32, 40, 3]
    assert video["info"]["video.codec"] == "h264" and video["info"]["video.fps"] == 10
    for name in ("timestamp", "frame_index", "episode_index", "index", "task_index"):
        assert f[name]["shape"] == [1]
    data = pq.read_table(exported / "data/chunk-000/file-000.parquet")
    assert data.column("timestamp").type == pa.float32()
    assert data.column("index").to_pylist() == list(range(store.n_steps))
    lengths = store.episode_lengths().tolist()
    assert data.column("frame_index").to_pylist() == [t for T in lengths for t in range(T)]
    # the state column is joints then prev_grip, exactly
    state = np.asarray(data.column("observation.state").combine_chunks().flatten()).reshape(-1, 16)
    np.testing.assert_array_equal(state[:, :14], store.array("joints")[:])
    np.testing.assert_array_equal(state[:, 14:], store.array("prev_grip")[:])
    # tasks.parquet reads as pandas' frame indexed by task (LeRobot's reader)
    pd = pytest.importorskip("pandas")
    tasks = pd.read_parquet(exported / TASKS)
    assert tasks.index.name == "task" and tasks["task_index"].tolist() == [0]
    # episodes: contiguous global ranges and video spans in the concatenated MP4s
    eps = pq.read_table(exported / "meta/episodes/chunk-000/file-000.parquet").to_pylist()
    ends = np.cumsum(lengths).tolist()
    assert [e["dataset_to_index"] for e in eps] == ends
    assert [e["videos/observation.images.side/to_timestamp"] for e in eps] == [
        pytest.approx(e / 10) for e in ends
    ]
    frames, _ = read_video(exported / "videos/observation.images.front/chunk-000/file-000.mp4")
    np.testing.assert_array_equal(frames, store.array("cam_front")[:])


def test_stats_match_numpy_and_images_are_per_channel(store, exported):
    stats = json.loads((exported / STATS).read_text())
    joints = store.array("joints")[:].astype(np.float64)
    assert stats["observation.state"]["mean"][:14] == pytest.approx(joints.mean(0).tolist())
    assert stats["observation.state"]["q90"][:14] == pytest.approx(
        np.quantile(joints, 0.9, axis=0).tolist()
    )
    img = store.array("cam_side")[:].astype(np.float64) / 255.0
    s = stats["observation.images.side"]
    assert np.asarray(s["mean"]).shape == (3, 1, 1)
    for c in range(3):
        ch = img[..., c].reshape(-1)
        assert s["mean"][c][0][0] == pytest.approx(ch.mean())
        assert s["std"][c][0][0] == pytest.approx(ch.std())
        assert s["q50"][c][0][0] == pytest.approx(np.quantile(ch, 0.5))
        assert s["q01"][c][0][0] == pytest.approx(np.quantile(ch, 0.01))
    assert s["count"] == [store.n_steps]


def test_histogram_quantiles_equal_numpy():
    rng = np.random.default_rng(3)
    frames = rng.integers(0, 256, size=(5, 7, 9, 3), dtype=np.uint8)
    hist = np.stack([np.bincount(frames[..., c].reshape(-1), minlength=256) for c in range(3)])
    got = image_stats(hist, 5)
    want = array_stats(frames.reshape(-1, 3) / 255.0)
    for k in ("min", "max", "mean", "std", "q01", "q10", "q50", "q90", "q99"):
        np.testing.assert_allclose(got[k].reshape(-1), want[k], rtol=1e-12, atol=1e-12)


def test_many_files_roll_and_still_round_trip(store, tmp_path):
    out = tmp_path / "rolled"
    opts = ExportOptions(data_file_mb=1e-3, video_file_mb=1e-6, chunks_size=2)
    summary = export_lerobot(store, out, opts)
    assert summary["data_files"] == 3 and summary["video_files"] == 2 * 3
    assert (out / "data/chunk-001/file-000.parquet").is_file()  # 2 files a chunk
    assert validate_layout(out) == []
    assert_same_store(store, import_lerobot(out, tmp_path / "back.zarr"))


def test_browser_codec_round_trips_within_tolerance(store, tmp_path):
    out = tmp_path / "h264"
    export_lerobot(store, out, ExportOptions(video_codec="h264"))
    info = json.loads((out / INFO).read_text())
    assert info["features"]["observation.images.front"]["info"]["video.pix_fmt"] == "yuv420p"
    assert validate_layout(out) == []
    assert_same_store(store, import_lerobot(out, tmp_path / "back.zarr"), H264_MEAN_ABS_TOL)


def test_a_view_exports_its_episodes_only(store, tmp_path):
    view = select(store, [2, 0])
    out = tmp_path / "view"
    export_lerobot(view, out)
    back = import_lerobot(out, tmp_path / "back.zarr")
    assert back.n_episodes == 2
    np.testing.assert_array_equal(back.episode(0)["actions"], store.episode(2)["actions"])
    np.testing.assert_array_equal(back.episode(1)["cam_side"], store.episode(0)["cam_side"])


def test_state_only_store_has_no_videos(tmp_path):
    store = make_store(tmp_path / "s.zarr", n=2, cameras=())
    out = tmp_path / "state"
    summary = export_lerobot(store, out)
    assert summary["video_files"] == 0 and not (out / "videos").exists()
    assert json.loads((out / INFO).read_text())["video_path"] is None
    assert validate_layout(out) == []
    assert_same_store(store, import_lerobot(out, tmp_path / "back.zarr"))


def test_foreign_layout_without_our_block_imports_by_convention(exported, tmp_path):
    info = json.loads((exported / INFO).read_text())
    del info["constraint_lab"]
    (exported / INFO).write_text(json.dumps(info))
    back = import_lerobot(exported, tmp_path / "back.zarr")
    assert {"actions", "state", "environment_state", "cam_front", "teleop_lock"} <= set(back.keys)
    assert back.array("state").shape[1:] == (16,) and back.array("teleop_lock").dtype == bool


def test_export_refuses_an_existing_folder_and_leaves_nothing_half_written(store, exported):
    with pytest.raises(FileExistsError):
        export_lerobot(store, exported)
    assert not list(exported.parent.glob(".*tmp*"))


# ---- broken layouts: the checker names each problem ------------------------------------------


def _edit_json(path: Path, fn) -> None:  # noqa: ANN001
    d = json.loads(path.read_text())
    fn(d)
    path.write_text(json.dumps(d))


def _edit_parquet(path: Path, fn) -> None:  # noqa: ANN001
    path.write_bytes(b"") if fn is None else pq.write_table(fn(pq.read_table(path)), path)


DATA = "data/chunk-000/file-000.parquet"
EPISODES = "meta/episodes/chunk-000/file-000.parquet"
FRONT = "videos/observation.images.front/chunk-000/file-000.mp4"


def _drop_last_row(root: Path) -> None:
    _edit_parquet(root / DATA, lambda t: t.slice(0, t.num_rows - 1))


def _shuffle_frame_index(root: Path) -> None:
    def fn(t: pa.Table) -> pa.Table:
        fi = t.column("frame_index").to_pylist()
        fi[3], fi[4] = fi[4], fi[3]
        return t.set_column(t.column_names.index("frame_index"), "frame_index", pa.array(fi))

    _edit_parquet(root / DATA, fn)


def _interleave_episodes(root: Path) -> None:
    def fn(t: pa.Table) -> pa.Table:
        ep = t.column("episode_index").to_pylist()
        i = ep.index(1)
        order = list(range(t.num_rows))
        order[i - 1], order[i] = order[i], order[i - 1]
        return t.take(pa.array(order))

    _edit_parquet(root / DATA, fn)


def _short_video(root: Path) -> None:
    frames, _ = read_video(root / FRONT)
    (root / FRONT).unlink()
    write_video(root / FRONT, frames[:-3], 10, "lossless")


def _wrong_length(root: Path) -> None:
    def fn(t: pa.Table) -> pa.Table:
        n = t.column("length").to_pylist()
        n[0] += 1
        return t.set_column(t.column_names.index("length"), "length", pa.array(n, pa.int64()))

    _edit_parquet(root / EPISODES, fn)


BREAKAGES = {
    "no info": (lambda r: (r / INFO).unlink(), "meta/info.json: missing"),
    "old version": (
        lambda r: _edit_json(r / INFO, lambda d: d.update(codebase_version="v2.1")),
        "codebase_version is 'v2.1'",
    ),
    "total_frames": (
        lambda r: _edit_json(r / INFO, lambda d: d.update(total_frames=d["total_frames"] + 1)),
        "total_frames is",
    ),
    "no timestamp feature": (
        lambda r: _edit_json(r / INFO, lambda d: d["features"].pop("timestamp")),
        "features lacks 'timestamp'",
    ),
    "video info": (
        lambda r: _edit_json(
            r / INFO, lambda d: d["features"]["observation.images.side"]["info"].pop("video.fps")
        ),
        "observation.images.side.info lacks ['video.fps']",
    ),
    "no stats": (lambda r: (r / STATS).unlink(), "meta/stats.json: missing"),
    "stats off": (
        lambda r: _edit_json(
            r / STATS, lambda d: d["action"]["mean"].__setitem__(0, d["action"]["mean"][0] + 1)
        ),
        "meta/stats.json: action.mean differs",
    ),
    "no tasks": (lambda r: (r / TASKS).unlink(), "meta/tasks.parquet: missing"),
    "dropped frame": (_drop_last_row, "data: episode 2 has"),
    "frame_index": (_shuffle_frame_index, "data: episode 0's frame_index is not"),
    "interleaved": (_interleave_episodes, "not contiguous"),
    "episode length": (_wrong_length, "episode 0 length"),
    "no data file": (lambda r: (r / DATA).unlink(), f"{DATA}: missing"),
    "no video": (lambda r: (r / FRONT).unlink(), f"{FRONT}: no such video"),
    "short video": (_short_video, "episode 2 has"),
}


@pytest.mark.parametrize("case", sorted(BREAKAGES))
def test_checker_names_what_is_broken(exported, tmp_path, case):
    broken = tmp_path / "broken"
    shutil.copytree(exported, broken)
    breaker, expected = BREAKAGES[case]
    breaker(broken)
    problems = validate_layout(broken)
    assert any(expected in p for p in problems), problems
    with pytest.raises(LayoutError) as err:
        check_layout(broken)
    assert expected in str(err.value)
    assert validate_layout(exported) == []  # the original is untouched


@pytest.mark.parametrize(
    ("labels", "field"),
    [
        ({"outcome_manual": "V"}, "outcome_manual"),
        ({"include": "yes"}, "include"),
        ({"tags": "push"}, "tags"),
        ({"tags": [1]}, "tags"),
        ({"note": 3}, "note"),
        ({"owner": "me"}, "keys among"),
        (["II"], "an object"),
    ],
)
def test_imported_labels_are_checked_and_refusals_name_the_field(labels, field):
    from worker.data.lerobot_v3 import checked_labels

    with pytest.raises(ValueError, match=f"episode 4: constraint_lab/labels.*{field}"):
        checked_labels(labels, 4)
    good = {"outcome_manual": "III", "include": False, "tags": ["push"], "note": "slipped"}
    assert checked_labels(good, 4) == good
