"""Episode store: layout, round trip, schema checks, crash safety (in-process and SIGKILL)."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import textwrap
from pathlib import Path

import numpy as np
import pytest
import zarr

from worker.data.sampler import SequenceSampler
from worker.data.store import EpisodeStore, StoreError
from worker.data.synthetic import episode

REPO = Path(__file__).resolve().parents[2]


def _episode(seed: int, T: int, images: bool = False) -> dict[str, np.ndarray]:
    rng = np.random.default_rng(seed)
    d = {
        "actions": rng.normal(size=(T, 16)).astype(np.float32),
        "joints": rng.normal(size=(T, 14)).astype(np.float32),
    }
    if images:
        d["cam_front"] = rng.integers(0, 256, (T, 12, 10, 3), dtype=np.uint8)
    return d


def _fill(path: Path, n: int, images: bool = False) -> tuple[EpisodeStore, list[dict]]:
    store = EpisodeStore.create(path, {"kind": "scripted"})
    eps = [_episode(i, 20 + 3 * i, images) for i in range(n)]
    for i, ep in enumerate(eps):
        store.append_episode(ep, {"seed": i, "box_start": np.array([0.1, 0.6, 0.2])})
    return store, eps


def test_layout_and_round_trip(tmp_path: Path) -> None:
    _, eps = _fill(tmp_path / "ds", 3, images=True)
    store = EpisodeStore.open(tmp_path / "ds")
    lengths = [len(e["actions"]) for e in eps]
    assert store.n_episodes == 3
    np.testing.assert_array_equal(store.episode_ends, np.cumsum(lengths))
    assert store.keys == ["actions", "cam_front", "joints"]
    for i, ep in enumerate(eps):
        got = store.episode(i)
        for k in ep:
            np.testing.assert_array_equal(got[k], ep[k])
            assert got[k].dtype == ep[k].dtype
        assert store.episode_attrs(i) == {"seed": i, "box_start": [0.1, 0.6, 0.2]}
    assert store.attrs == {"kind": "scripted"}
    # Diffusion Policy's replay-buffer layout, readable by plain zarr
    root = zarr.open_group(str(tmp_path / "ds"), mode="r")
    np.testing.assert_array_equal(root["meta/episode_ends"][:], np.cumsum(lengths))
    assert root["data/actions"].shape == (sum(lengths), 16)
    assert root["data/cam_front"].chunks == (8, 12, 10, 3)
    with pytest.raises(StoreError):
        store.append_episode(eps[0])  # read-only


def test_images_are_compressed(tmp_path: Path) -> None:
    store = EpisodeStore.create(tmp_path / "ds")
    data, attrs = episode(np.random.default_rng(0), cameras=("cam_front",), image_hw=(64, 64))
    store.append_episode(data, attrs)
    raw = data["cam_front"].nbytes
    on_disk = sum(p.stat().st_size for p in (tmp_path / "ds/data/cam_front").rglob("*"))
    assert on_disk < raw / 5


@pytest.mark.parametrize(
    "bad",
    [
        {"actions": np.zeros((5, 16), np.float32)},  # missing key
        {"actions": np.zeros((5, 15), np.float32), "joints": np.zeros((5, 14), np.float32)},
        {"actions": np.zeros((5, 16), np.float64), "joints": np.zeros((5, 14), np.float32)},
        {"actions": np.zeros((5, 16), np.float32), "joints": np.zeros((4, 14), np.float32)},
        {"actions": np.zeros((0, 16), np.float32), "joints": np.zeros((0, 14), np.float32)},
    ],
)
def test_schema_violations_are_refused_and_change_nothing(tmp_path: Path, bad: dict) -> None:
    store, eps = _fill(tmp_path / "ds", 2)
    with pytest.raises(StoreError):
        store.append_episode(bad)
    assert store.n_episodes == 2
    assert EpisodeStore.open(tmp_path / "ds").n_episodes == 2


def test_image_dtype_checked(tmp_path: Path) -> None:
    store = EpisodeStore.create(tmp_path / "ds")
    with pytest.raises(StoreError, match="uint8"):
        store.append_episode({"cam_front": np.zeros((3, 8, 8, 3), np.float32)})


def test_non_json_attrs_refused(tmp_path: Path) -> None:
    store, _ = _fill(tmp_path / "ds", 1)
    with pytest.raises(StoreError, match="JSON"):
        store.append_episode(_episode(9, 10), {"obj": object()})
    assert store.n_episodes == 1


def test_failure_mid_append_leaves_episode_absent(tmp_path: Path, monkeypatch) -> None:
    store, eps = _fill(tmp_path / "ds", 2, images=True)
    calls = {"n": 0}
    original = zarr.Array.__setitem__

    def failing(self, sel, value):  # noqa: ANN001
        calls["n"] += 1
        if calls["n"] == 2:  # first key written, second key fails
            raise OSError("disk full")
        return original(self, sel, value)

    monkeypatch.setattr(zarr.Array, "__setitem__", failing)
    with pytest.raises(OSError):
        store.append_episode(_episode(7, 30, images=True))
    monkeypatch.setattr(zarr.Array, "__setitem__", original)

    reader = EpisodeStore.open(tmp_path / "ds")
    assert reader.n_episodes == 2
    np.testing.assert_array_equal(reader.episode(1)["joints"], eps[1]["joints"])
    # the same writer recovers, and a reopened writer truncates the leftovers
    new = _episode(8, 11, images=True)
    assert store.append_episode(new) == 2
    np.testing.assert_array_equal(
        EpisodeStore.open(tmp_path / "ds").episode(2)["actions"], new["actions"]
    )


def test_failed_first_episode_does_not_fix_the_schema(tmp_path: Path, monkeypatch) -> None:
    store = EpisodeStore.create(tmp_path / "ds")
    original = zarr.Array.__setitem__
    calls = {"n": 0}

    def failing(self, sel, value):  # noqa: ANN001
        calls["n"] += 1
        if calls["n"] == 2:
            raise OSError("disk full")
        return original(self, sel, value)

    monkeypatch.setattr(zarr.Array, "__setitem__", failing)
    with pytest.raises(OSError):
        store.append_episode(_episode(0, 10))
    monkeypatch.setattr(zarr.Array, "__setitem__", original)
    assert EpisodeStore.open(tmp_path / "ds").n_episodes == 0
    retry = {**_episode(1, 12, images=True)}
    EpisodeStore.open(tmp_path / "ds", mode="a").append_episode(retry)
    again = EpisodeStore.open(tmp_path / "ds")
    assert again.keys == ["actions", "cam_front", "joints"]
    np.testing.assert_array_equal(again.episode(0)["cam_front"], retry["cam_front"])


_CHILD = textwrap.dedent(
    """
    import sys, time
    import numpy as np, zarr
    sys.path.insert(0, {repo!r})
    from worker.data.store import EpisodeStore
    store = EpisodeStore.open({path!r}, mode="a")
    target = {target}
    count = {{"n": 0}}
    original = zarr.Array.resize
    def resize(self, *a, **k):
        out = original(self, *a, **k)
        count["n"] += 1
        if count["n"] == target:
            print("MID", flush=True)
            time.sleep(60)
        return out
    zarr.Array.resize = resize
    rng = np.random.default_rng(5)
    store.append_episode({{
        "actions": rng.normal(size=(40, 16)).astype(np.float32),
        "cam_front": rng.integers(0, 256, (40, 12, 10, 3), dtype=np.uint8),
        "joints": rng.normal(size=(40, 14)).astype(np.float32),
    }}, {{"seed": 99}})
    print("DONE", flush=True)
    """
)


@pytest.mark.parametrize("target", [1, 3, 4], ids=["first-key", "last-key", "ends-resized"])
def test_sigkill_mid_append(tmp_path: Path, target: int) -> None:
    """Kill the writer after the target-th resize (3 data keys, then episode_ends)."""
    _, eps = _fill(tmp_path / "ds", 2, images=True)
    script = _CHILD.format(repo=str(REPO), path=str(tmp_path / "ds"), target=target)
    proc = subprocess.Popen([sys.executable, "-c", script], stdout=subprocess.PIPE, text=True)
    try:
        line = proc.stdout.readline().strip()
        assert line == "MID", line
        os.kill(proc.pid, signal.SIGKILL)
    finally:
        proc.wait(timeout=30)
        proc.stdout.close()
    reader = EpisodeStore.open(tmp_path / "ds")
    assert reader.n_episodes == 2
    for i in range(2):
        for k, v in eps[i].items():
            np.testing.assert_array_equal(reader.episode(i)[k], v)
    if target == 4:  # episode_ends grew by a fill value that was never written
        raw = zarr.open_group(str(tmp_path / "ds"), mode="r")["meta/episode_ends"][:]
        assert len(raw) == 3 and raw[-1] == 0
    writer = EpisodeStore.open(tmp_path / "ds", mode="a")  # repairs
    root = zarr.open_group(str(tmp_path / "ds"), mode="r")
    assert root["data/cam_front"].shape[0] == reader.n_steps
    assert root["meta/episode_ends"].shape == (2,)
    new = _episode(3, 9, images=True)
    writer.append_episode(new, {"seed": 3})
    again = EpisodeStore.open(tmp_path / "ds")
    assert again.n_episodes == 3
    np.testing.assert_array_equal(again.episode(2)["cam_front"], new["cam_front"])
    assert again.episode_attrs(2) == {"seed": 3}


def test_reads_are_lazy(tmp_path: Path, monkeypatch) -> None:
    """Opening a store and sampling one window touches only that window's image chunks."""
    store = EpisodeStore.create(tmp_path / "ds")
    rng = np.random.default_rng(0)
    for _ in range(10):
        store.append_episode(
            {
                "actions": rng.normal(size=(64, 16)).astype(np.float32),
                "cam_front": rng.integers(0, 256, (64, 8, 8, 3), dtype=np.uint8),
            }
        )
    n_chunks = len(list((tmp_path / "ds/data/cam_front/c").rglob("*")))
    seen: list[str] = []
    original = zarr.storage.LocalStore.get

    async def spy(self, key, *a, **k):  # noqa: ANN001
        seen.append(key)
        return await original(self, key, *a, **k)

    monkeypatch.setattr(zarr.storage.LocalStore, "get", spy)
    reader = EpisodeStore.open(tmp_path / "ds")
    assert reader.n_episodes == 10
    assert not [k for k in seen if k.startswith("data/cam_front/c")]
    sampler = SequenceSampler(reader, 16, 1, 7, ["actions", "cam_front"], {"cam_front": 2})
    seen.clear()
    w = sampler.sample_sequence(300)
    image_reads = [k for k in seen if k.startswith("data/cam_front/c")]
    assert 1 <= len(image_reads) <= 2 < n_chunks
    assert w["cam_front"].shape == (2, 8, 8, 3)


def test_update_attrs(tmp_path: Path) -> None:
    store, _ = _fill(tmp_path / "ds", 2)
    store.update_episode_attrs(1, outcome="III")
    store.update_attrs(stats={"n": 2})
    r = EpisodeStore.open(tmp_path / "ds")
    assert r.episode_attrs(1)["outcome"] == "III" and r.episode_attrs(1)["seed"] == 1
    assert r.attrs == {"kind": "scripted", "stats": {"n": 2}}
    assert json.loads((tmp_path / "ds/meta/zarr.json").read_text())["attributes"]["episodes"]
