"""/api/studies over real HTTP: 201 with the planned jobs, 422 naming the field, 409 on a
name clash, YAML in and out, status and report of a study that has not run yet."""

from __future__ import annotations

import httpx

from control.db import make_engine, make_session_factory, session_scope
from control.models import Dataset

BODY = {
    "name": "api", "sizes": [2], "levels": [{"name": "L0", "eta": 0.0}],
    "source": {"kind": "generate", "n_episodes": 3},
    "train": {"preset": "smoke"}, "evaluation": {"n_trials": 1}, "analysis": False,
}  # fmt: skip


def test_submit_status_yaml_report_and_errors(live_app, settings):
    url = live_app.url
    r = httpx.post(f"{url}/api/studies", json=BODY)
    assert r.status_code == 201, r.text
    sid = r.json()["id"]
    assert r.json()["created_jobs"] == 5  # source, L0, subsets, train, evaluate
    st = httpx.get(f"{url}/api/studies/{sid}").json()
    assert st["state"] == "queued" and st["cells"][0]["state"] == "waiting"
    assert st["cells"][0]["stages"] == {"train": "queued", "evaluate": "queued"}
    text = httpx.get(f"{url}/api/studies/{sid}/study.yaml").text
    again = httpx.post(f"{url}/api/studies", content=text,
                       headers={"content-type": "application/yaml"})  # fmt: skip
    assert again.status_code == 201 and again.json() == {
        "id": sid,
        "name": "api",
        "created_jobs": 0,
        "reused_jobs": 5,
    }
    report = httpx.get(f"{url}/api/studies/{sid}/report.json").json()
    assert report["glm"]["status"] == "too few cells" and report["cells"][0]["size"] == 2
    csv_text = httpx.get(f"{url}/api/studies/{sid}/report.csv").text
    assert csv_text.splitlines()[0].startswith("size,level,eta") and len(csv_text.splitlines()) == 2

    bad = httpx.post(f"{url}/api/studies", json={**BODY, "sizes": [0]})
    assert bad.status_code == 422 and "sizes" in bad.json()["detail"][0]["loc"]
    bad = httpx.post(f"{url}/api/studies", json={**BODY, "train": {"preset": "huge"}})
    assert bad.status_code == 422 and bad.json()["detail"][0]["loc"][:2] == ["body", "train"]
    bad = httpx.post(f"{url}/api/studies", content="- a list",
                     headers={"content-type": "application/yaml"})  # fmt: skip
    assert bad.status_code == 422
    bad = httpx.post(
        f"{url}/api/studies",
        json={**BODY, "name": "x", "source": {"kind": "dataset", "dataset_id": 99}},
    )
    assert bad.status_code == 422 and bad.json()["detail"][0]["loc"][-1] == "dataset_id"
    assert httpx.get(f"{url}/api/studies/999").status_code == 404

    engine = make_engine(settings.db_url)
    with session_scope(make_session_factory(engine)) as s:
        s.add(Dataset(name="clash-source", kind="scripted"))
    engine.dispose()
    # (the same source as "api" would be reused by its content key: give it another one)
    source4 = {"kind": "generate", "n_episodes": 4}
    clash = httpx.post(f"{url}/api/studies", json={**BODY, "name": "clash", "source": source4})
    assert clash.status_code == 409 and clash.json()["detail"][0]["loc"] == ["body", "name"]
    assert [s["name"] for s in httpx.get(f"{url}/api/studies").json()] == ["api"]

    cancelled = httpx.post(f"{url}/api/studies/{sid}/cancel").json()
    assert cancelled["state"] == "cancelled"
    resumed = httpx.post(f"{url}/api/studies/{sid}/resume").json()
    assert resumed["created_jobs"] == 5
