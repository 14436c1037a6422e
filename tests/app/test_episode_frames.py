"""The dataset page's frame endpoint over real HTTP: every PNG holds exactly the pixels the store
holds for that (episode, camera, index), a subset's episode reads its parent's row, and a bad
episode, camera or index is a 4xx naming the field."""

from __future__ import annotations

import io

import httpx
import numpy as np
from PIL import Image

from tests.data.test_lerobot_jobs import add_dataset
from tests.data.test_lerobot_v3 import CAMS
from worker.data.store import EpisodeStore


def _episodes(url: str, ds_id: int) -> list[dict]:
    return httpx.get(f"{url}/api/datasets/{ds_id}/episodes", timeout=10).json()


def _png(url: str, ep_id: int, cam: str, k: int) -> np.ndarray:
    r = httpx.get(f"{url}/api/episodes/{ep_id}/frames/{cam}/{k}.png", timeout=10)
    assert r.status_code == 200, r.text
    assert r.headers["content-type"] == "image/png"
    return np.asarray(Image.open(io.BytesIO(r.content)).convert("RGB"))


def _loc(r: httpx.Response) -> list:
    return r.json()["detail"][0]["loc"]


def test_frames_equal_the_store_arrays(settings, live_app):
    ds_id = add_dataset(settings, "cams", CAMS, include=(True, True, True))
    store = EpisodeStore.open(settings.data_dir / "datasets/cams/store.zarr")
    url = live_app.url
    for ep in _episodes(url, ds_id):
        i = ep["index"]
        info = httpx.get(f"{url}/api/episodes/{ep['id']}/frames", timeout=10).json()
        a, b = store.episode_range(i)
        assert info == {"cameras": list(CAMS), "frames": b - a, "height": 32, "width": 40}
        arrays = store.episode(i, list(CAMS))
        for cam in CAMS:
            for k in (0, (b - a) // 2, b - a - 1):
                np.testing.assert_array_equal(_png(url, ep["id"], cam, k), arrays[cam][k])
    # the box square moves, so the first and last frames differ: equality above is not trivial
    first = _episodes(url, ds_id)[0]
    last = first["length"] - 1
    assert not np.array_equal(
        _png(url, first["id"], "cam_front", 0), _png(url, first["id"], "cam_front", last)
    )


def test_a_subset_episode_shows_its_parent_row(settings, live_app):
    ds_id = add_dataset(settings, "parent", CAMS, include=(True, True, True))
    store = EpisodeStore.open(settings.data_dir / "datasets/parent/store.zarr")
    body = {"name": "pick", "n": 1, "mode": "random", "seed": 3}
    r = httpx.post(f"{live_app.url}/api/datasets/{ds_id}/subset", json=body, timeout=10)
    assert r.status_code == 201, r.text
    (ep,) = _episodes(live_app.url, r.json()["id"])
    parent_row = ep["attrs"]["store_index"]
    assert ep["index"] == 0
    want = store.episode(parent_row, ["cam_side"])["cam_side"][5]
    np.testing.assert_array_equal(_png(live_app.url, ep["id"], "cam_side", 5), want)


def test_bad_episode_camera_or_index_names_the_field(settings, live_app):
    ds_id = add_dataset(settings, "cams", CAMS, include=(True,))
    (ep,) = _episodes(live_app.url, ds_id)
    base = f"{live_app.url}/api/episodes"
    n = ep["length"]
    cases = [
        (f"{base}/999/frames/cam_front/0.png", 404, ["path", "episode_id"]),
        (f"{base}/999/frames", 404, ["path", "episode_id"]),
        (f"{base}/0/frames/cam_front/0.png", 422, ["path", "episode_id"]),
        (f"{base}/{ep['id']}/frames/cam_wrist_left/0.png", 404, ["path", "camera"]),
        (f"{base}/{ep['id']}/frames/front/0.png", 422, ["path", "camera"]),
        (f"{base}/{ep['id']}/frames/cam_front/{n}.png", 404, ["path", "index"]),
        (f"{base}/{ep['id']}/frames/cam_front/-1.png", 422, ["path", "index"]),
        (f"{base}/{ep['id']}/frames/cam_front/one.png", 422, ["path", "index"]),
    ]
    for url, status, loc in cases:
        r = httpx.get(url, timeout=10)
        assert (r.status_code, _loc(r)) == (status, loc), (url, r.text)
    r = httpx.get(f"{base}/{ep['id']}/frames/cam_front/{n}.png", timeout=10)
    assert f"the episode has {n}" in r.json()["detail"][0]["msg"]
    # the last valid index still serves
    assert _png(live_app.url, ep["id"], "cam_front", n - 1).shape == (32, 40, 3)


def test_a_state_only_episode_has_no_cameras(settings, live_app):
    ds_id = add_dataset(settings, "state", (), include=(True,))
    (ep,) = _episodes(live_app.url, ds_id)
    info = httpx.get(f"{live_app.url}/api/episodes/{ep['id']}/frames", timeout=10).json()
    assert info == {"cameras": [], "frames": ep["length"], "height": None, "width": None}
    r = httpx.get(f"{live_app.url}/api/episodes/{ep['id']}/frames/cam_front/0.png", timeout=10)
    assert r.status_code == 404 and _loc(r) == ["path", "camera"]
    assert "state observations" in r.json()["detail"][0]["msg"]
