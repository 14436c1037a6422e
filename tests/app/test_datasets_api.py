"""Dataset/episode API over real HTTP on a real DB file: labels round-trip, subset views,
referential 422s for dataset jobs, 404s. (Generation itself is tested in tests/jobs.)"""

from __future__ import annotations

import httpx
import pytest

from control.db import make_engine, make_session_factory, session_scope
from control.models import Dataset, Episode
from control.world import WORLDS


@pytest.fixture
def dataset_id(settings) -> int:
    engine = make_engine(settings.db_url)
    with session_scope(make_session_factory(engine)) as s:
        ds = Dataset(
            name="demo",
            kind="scripted",
            store_path="datasets/1/store.zarr",
            stats={"episodes": 6, "outcomes": {"I": 5, "III": 1}, "grip_note": "parent"},
            world=WORLDS["firm-16N"].model_dump(mode="json"),
        )
        s.add(ds)
        s.flush()
        for i in range(6):
            err = {"commanded": {"pos_cm_mean": float(i), "rot_deg_mean": 2.0 * i}}
            s.add(
                Episode(
                    dataset_id=ds.id,
                    index=i,
                    length=100 + i,
                    seed=i,
                    outcome_auto="III" if i == 3 else "I",
                    attrs={"transport_error": err},
                )
            )
        ds_id = ds.id
    engine.dispose()
    return ds_id


def test_labels_round_trip(live_app, dataset_id):
    url = live_app.url
    eps = httpx.get(f"{url}/api/datasets/{dataset_id}/episodes").json()
    ep = eps[2]
    body = {"outcome_manual": "III", "include": False, "tags": ["push", "recovery"], "note": "slip"}
    r = httpx.patch(f"{url}/api/episodes/{ep['id']}", json=body)
    assert r.status_code == 200, r.text
    back = httpx.get(f"{url}/api/episodes/{ep['id']}").json()
    assert back["outcome_manual"] == "III" and back["outcome_auto"] == "I"
    assert back["outcome"] == "III"  # the override wins, the automatic label is kept
    assert back["include"] is False and back["tags"] == ["push", "recovery"]
    assert back["note"] == "slip"
    # a partial edit leaves other labels alone; null clears the override
    httpx.patch(f"{url}/api/episodes/{ep['id']}", json={"outcome_manual": None})
    back = httpx.get(f"{url}/api/episodes/{ep['id']}").json()
    assert back["outcome"] == "I" and back["tags"] == ["push", "recovery"]


@pytest.mark.parametrize(
    ("body", "field"),
    [
        ({"outcome_manual": "V"}, "outcome_manual"),
        ({"include": "maybe"}, "include"),
        ({"colour": "red"}, "colour"),
    ],
)
def test_bad_labels_are_422(live_app, dataset_id, body, field):
    ep = httpx.get(f"{live_app.url}/api/datasets/{dataset_id}/episodes").json()[0]
    r = httpx.patch(f"{live_app.url}/api/episodes/{ep['id']}", json=body)
    assert r.status_code == 422
    assert any(field in d["loc"] for d in r.json()["detail"])


def test_subset_excludes_excluded_episodes_and_maps_store_rows(live_app, dataset_id):
    url = live_app.url
    eps = httpx.get(f"{url}/api/datasets/{dataset_id}/episodes").json()
    httpx.patch(f"{url}/api/episodes/{eps[1]['id']}", json={"include": False})
    r = httpx.post(f"{url}/api/datasets/{dataset_id}/subset", json={"name": "first3", "n": 3})
    assert r.status_code == 201, r.text
    sub = httpx.get(f"{url}/api/datasets/{r.json()['id']}").json()
    assert sub["kind"] == "subset" and sub["parent_id"] == dataset_id
    assert [e["attrs"]["store_index"] for e in sub["episodes"]] == [0, 2, 3]
    assert [e["length"] for e in sub["episodes"]] == [100, 102, 103]
    # the subset's stats describe its own episodes, not the parent's
    stats = sub["stats"]
    assert stats["episodes"] == 3 and stats["outcomes"] == {"I": 2, "III": 1}
    assert stats["length_mean"] == pytest.approx(305 / 3)
    assert stats["transport_pos_err_cm_mean"] == pytest.approx(5 / 3)
    assert stats["transport_rot_err_deg_mean"] == pytest.approx(10 / 3)
    assert stats["derived_from"] == dataset_id and "grip_note" not in stats  # parent's own
    assert sub["world"] == WORLDS["firm-16N"].model_dump(mode="json")  # the parent's world
    rnd = httpx.post(
        f"{url}/api/datasets/{dataset_id}/subset",
        json={"name": "rand4", "n": 4, "mode": "random", "seed": 3},
    ).json()
    rows = [
        e["attrs"]["store_index"]
        for e in httpx.get(f"{url}/api/datasets/{rnd['id']}").json()["episodes"]
    ]
    assert len(rows) == 4 and 1 not in rows and rows == sorted(rows)
    # the same seeded rule as the worker's store views: same seed, same episodes
    from control.datasets import choose_subset

    kept = [e["attrs"].get("store_index", e["index"]) for e in eps if e["id"] != eps[1]["id"]]
    assert rows == choose_subset(kept, 4, "random", 3)
    too_many = httpx.post(f"{url}/api/datasets/{dataset_id}/subset", json={"name": "x", "n": 6})
    assert too_many.status_code == 422 and "n" in too_many.json()["detail"][0]["loc"]
    dup = httpx.post(f"{url}/api/datasets/{dataset_id}/subset", json={"name": "first3", "n": 1})
    assert dup.status_code == 409 and "name" in dup.json()["detail"][0]["loc"]


@pytest.mark.parametrize(
    ("kind", "params", "field", "status"),
    [
        ("generate_demos", {"name": "g", "n_episodes": 0}, "n_episodes", 422),
        ("generate_demos", {"name": "g", "n_episodes": -5}, "n_episodes", 422),
        ("generate_demos", {"name": "../escape"}, "name", 422),
        ("generate_demos", {"name": "demo"}, "name", 409),  # taken
        ("generate_demos", {"name": " DEMO "}, "name", 409),  # the same name normalised
        (
            "perturb_dataset",
            {"source_dataset_id": 999, "name": "p", "eta": 0.001},
            "source_dataset_id",
            422,
        ),
        ("perturb_dataset", {"source_dataset_id": 1, "name": "p", "eta": -0.001}, "eta", 422),
    ],
)
def test_dataset_job_params_rejected(live_app, dataset_id, kind, params, field, status):
    r = httpx.post(f"{live_app.url}/api/jobs", json={"kind": kind, "params": params})
    assert r.status_code == status, r.text
    assert any(field in d["loc"] for d in r.json()["detail"]), r.json()


def test_unknown_dataset_and_episode_404(live_app):
    assert httpx.get(f"{live_app.url}/api/datasets/77").status_code == 404
    assert httpx.get(f"{live_app.url}/datasets/77").status_code == 404
    assert httpx.patch(f"{live_app.url}/api/episodes/77", json={}).status_code == 404
    assert httpx.get(f"{live_app.url}/api/episodes/77/thumbnail.png").status_code == 404


def test_dataset_pages_render(live_app, dataset_id):
    r = httpx.get(f"{live_app.url}/datasets")
    assert r.status_code == 200 and "demo" in r.text and 'id="generate-form"' in r.text
    page = httpx.get(f"{live_app.url}/datasets/{dataset_id}")
    assert page.status_code == 200 and page.text.count("data-episode-id=") == 6
