"""The interop job kinds through a real worker, DB and data dir: export a dataset to LeRobot v3
(zip served by the API), import it back as a new dataset with the same arrays and rows, an
episode's cameras as an MP4; each refusal says why."""

from __future__ import annotations

import io
import zipfile

import httpx
import numpy as np
import pytest
from sqlalchemy import select

from control.db import make_engine, make_session_factory, session_scope
from control.models import Dataset, Episode
from control.world import WORLDS, CameraWorld
from tests.data.test_lerobot_v3 import CAMS, make_store
from worker.data.lerobot_check import validate_layout
from worker.data.store import EpisodeStore
from worker.data.video import read_video


def add_dataset(
    settings, name: str, cameras: tuple[str, ...], include=(True, True, True), outcome: str = "I"
) -> int:
    """A synthetic store under the data dir and its dataset and episode rows."""
    rel = f"datasets/{name}/store.zarr"
    store = make_store(settings.data_dir / rel, n=len(include), cameras=cameras)
    for i in range(store.n_episodes):
        store.update_episode_attrs(i, outcome={"outcome": outcome})
    world = WORLDS["firm-16N"]
    if cameras:
        world = world.with_cameras(CameraWorld(names=cameras, width=40, height=32))
    engine = make_engine(settings.db_url)
    with session_scope(make_session_factory(engine)) as s:
        ds = Dataset(name=name, kind="scripted", store_path=rel,
                     world=world.model_dump(mode="json"))  # fmt: skip
        s.add(ds)
        s.flush()
        for i, inc in enumerate(include):
            a, b = store.episode_range(i)
            s.add(
                Episode(dataset_id=ds.id, index=i, length=b - a, outcome_auto=outcome, include=inc)
            )
        ds_id = ds.id
    engine.dispose()
    return ds_id


def _run(queue, workers, kind: str, params: dict):  # noqa: ANN202
    job = queue.enqueue(kind, params)
    assert workers.start("--exit-when-idle").wait(timeout=300) == 0
    return queue.get(job.id)


def test_export_then_import_gives_the_same_dataset(settings, queue, workers, live_app):
    src_id = add_dataset(settings, "cams", CAMS, include=(True, False, True))
    labels = {0: {"outcome_manual": "II", "tags": ["wobbly", "push"], "note": "left slipped"},
              2: {"outcome_manual": None, "tags": [], "note": ""}}  # fmt: skip
    engine = make_engine(settings.db_url)
    with session_scope(make_session_factory(engine)) as s:
        for e in s.scalars(select(Episode).where(Episode.dataset_id == src_id)):
            for k, v in labels.get(e.index, {}).items():
                setattr(e, k, v)
    engine.dispose()
    job = _run(queue, workers, "export_lerobot", {"dataset_id": src_id})
    assert job.state == "succeeded", job.error
    res = job.result
    assert res["episodes"] == 2 and res["valid"] is True and res["video_codec"] == "lossless"
    folder = settings.data_dir / res["folder"]
    assert validate_layout(folder) == []
    # the zip the dataset page links, served by the API
    r = httpx.get(f"{live_app.url}/api/jobs/{job.id}/artifact", timeout=30)
    assert r.status_code == 200 and r.headers["content-type"] == "application/zip"
    assert "attachment" in r.headers["content-disposition"]
    names = zipfile.ZipFile(io.BytesIO(r.content)).namelist()
    assert f"{folder.name}/meta/info.json" in names
    assert any(n.endswith("observation.images.front/chunk-000/file-000.mp4") for n in names)

    imp = _run(queue, workers, "import_lerobot", {"name": "back", "source": res["artifact"]})
    assert imp.state == "succeeded", imp.error
    engine = make_engine(settings.db_url)
    with session_scope(make_session_factory(engine)) as s:
        src = s.get(Dataset, src_id)
        new = s.get(Dataset, imp.result["dataset_id"])
        rows = list(s.scalars(select(Episode).where(Episode.dataset_id == new.id)))
        assert new.kind == "imported" and new.world == src.world  # the export carried it
        rows.sort(key=lambda e: e.index)
        assert [e.length for e in rows] == [e.length for e in src.episodes if e.include]
        # the labels a user gave travel with the export (constraint_lab/labels) and come back
        for e, i_src in zip(rows, [0, 2], strict=True):
            assert {k: getattr(e, k) for k in labels[i_src]} == labels[i_src], e.index
            assert e.include is True and e.outcome_auto == "I"
        src_path, new_path = src.store_path, new.store_path
    engine.dispose()
    a = EpisodeStore.open(settings.data_dir / src_path)
    b = EpisodeStore.open(settings.data_dir / new_path)
    for i_new, i_src in enumerate([0, 2]):  # the excluded episode 1 was not exported
        x, y = a.episode(i_src), b.episode(i_new)
        assert set(y) == set(x)
        for k in x:
            assert y[k].dtype == x[k].dtype and np.array_equal(y[k], x[k]), k
    assert (b.path / "artifacts/000000/thumbnail.png").is_file()


def test_episode_video_tiles_the_cameras(settings, queue, workers, live_app):
    ds_id = add_dataset(settings, "vid", CAMS)
    engine = make_engine(settings.db_url)
    with session_scope(make_session_factory(engine)) as s:
        ep = s.scalars(select(Episode).where(Episode.dataset_id == ds_id, Episode.index == 1)).one()
        ep_id, length = ep.id, ep.length
    engine.dispose()
    job = _run(queue, workers, "export_episode_video", {"episode_id": ep_id})
    assert job.state == "succeeded", job.error
    assert job.result["cameras"] == list(CAMS) and job.result["frames"] == length
    frames, meta = read_video(settings.data_dir / job.result["artifact"])
    assert frames.shape == (length, 32, 80, 3)  # two 40 px cameras side by side
    truth = EpisodeStore.open(settings.data_dir / "datasets/vid/store.zarr").episode(1)
    assert np.abs(frames[:, :, 40:].astype(int) - truth["cam_side"]).mean() < 4.0
    r = httpx.get(f"{live_app.url}/api/jobs/{job.id}/artifact", timeout=30)
    assert r.status_code == 200 and r.headers["content-type"] == "video/mp4"
    assert r.headers["content-disposition"].startswith("inline")


def test_refusals_name_the_reason(settings, queue, workers, live_app):
    ds_id = add_dataset(settings, "state", (), include=(True,))
    engine = make_engine(settings.db_url)
    with session_scope(make_session_factory(engine)) as s:
        ep_id = s.scalars(select(Episode.id).where(Episode.dataset_id == ds_id)).one()
    engine.dispose()
    video = _run(queue, workers, "export_episode_video", {"episode_id": ep_id})
    assert video.state == "failed" and "records no camera images" in video.error
    # a file that is not a layout, and a path out of the data dir
    (settings.data_dir / "exports").mkdir(exist_ok=True)
    (settings.data_dir / "exports" / "junk").mkdir()
    junk = _run(queue, workers, "import_lerobot", {"name": "junk", "source": "exports/junk"})
    assert junk.state == "failed" and "no meta/info.json" in junk.error
    with pytest.raises(ValueError, match="without '..'"):
        queue.enqueue("import_lerobot", {"name": "x", "source": "exports/../../etc"})
    # the API: a failed job has no artifact (409), an unknown job 404
    r = httpx.get(f"{live_app.url}/api/jobs/{video.id}/artifact")
    assert r.status_code == 409 and "no file" in r.json()["detail"][0]["msg"]
    assert httpx.get(f"{live_app.url}/api/jobs/99999/artifact").status_code == 404
