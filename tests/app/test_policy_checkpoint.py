"""The training run API over real HTTP: the checkpoint download (a zip of the checkpoint
directory, byte for byte; 404 naming `checkpoint_path` when there is none, off-disk or outside
the data dir), the run summary the page shows, job states in the policy list, and the
refusal to train on an empty dataset."""

from __future__ import annotations

import datetime as dt
import io
import zipfile
from pathlib import Path

import httpx
import pytest

from control.models import Dataset, Episode, Job, Policy
from control.policy_config import make_config
from tests.conftest import add_rows

FILES = {  # a checkpoint directory as the trainer writes it (contents arbitrary bytes)
    "checkpoint.json": b'{"format": "constraint-lab-policy", "step": 40}',
    "weights.safetensors": bytes(range(256)) * 4096,  # 1 MiB: more than one stream chunk
    "train_state.safetensors": b"\x00\x01moments",
}


def _checkpoint(data_dir: Path, job_id: int) -> str:
    rel = f"policies/job_{job_id:06d}/checkpoints/step_0000040"
    d = data_dir / rel
    d.mkdir(parents=True)
    for name, blob in FILES.items():
        (d / name).write_bytes(blob)
    return rel


@pytest.fixture
def trained(settings, data_dir):
    """A dataset with one episode, its succeeded training job and the policy it made."""
    t0 = dt.datetime(2026, 12, 20, 10, 0, 0, tzinfo=dt.UTC)
    ds, job = Dataset(name="pipe", kind="scripted"), Job(kind="train_policy", state="succeeded")
    job.created_at, job.started_at = t0, t0 + dt.timedelta(seconds=5)
    job.finished_at = t0 + dt.timedelta(seconds=5 + 185)
    ds_id, job_id = add_rows(settings.db_url, ds, job)
    add_rows(settings.db_url, Episode(dataset_id=ds_id, index=0, length=10))
    cfg = make_config("smoke", {"train.num_steps": 40, "train.seed": 7})
    policy = Policy(
        name="pipe smoke/1", dataset_id=ds_id, job_id=job_id, preset="smoke",
        config=cfg.to_dict(), checkpoint_path=_checkpoint(data_dir, job_id), step=40,
    )  # fmt: skip
    (policy_id,) = add_rows(settings.db_url, policy)
    return policy_id, ds_id, job_id


def test_checkpoint_download_is_the_checkpoint_directory_byte_for_byte(live_app, trained):
    policy_id, _, _ = trained
    r = httpx.get(f"{live_app.url}/api/policies/{policy_id}/checkpoint")
    assert r.status_code == 200, r.text
    assert r.headers["content-type"] == "application/zip"
    assert 'filename="pipe_smoke_1-step_0000040.zip"' in r.headers["content-disposition"]
    with zipfile.ZipFile(io.BytesIO(r.content)) as zf:
        assert zf.testzip() is None
        got = {n.split("/", 1)[1]: zf.read(n) for n in zf.namelist()}
        assert {n.split("/", 1)[0] for n in zf.namelist()} == {"pipe_smoke_1-step_0000040"}
    assert got == FILES


def test_run_summary_names_the_dataset_and_says_the_wall_clock(live_app, trained):
    policy_id, ds_id, _ = trained
    run = httpx.get(f"{live_app.url}/api/policies/{policy_id}/run").json()
    assert run["dataset"] == {"id": ds_id, "name": "pipe", "kind": "scripted", "n_episodes": 1}
    train = {f["key"]: f["value"] for f in run["training"]}
    assert train["train.num_steps"] == "40" and train["train.seed"] == "7"
    assert train["train.batch_size"] == "32" and train["train.lr"] == "0.002"
    model = {f["key"]: f["value"] for f in run["model"]}
    assert model["horizon"] == "16" and model["n_obs_steps"] == "2"
    assert model["unet.down_dims"] == "64 · 128"
    assert run["timing"]["duration_s"] == 185.0
    assert run["timing"]["text"] == (
        "Started 2026-12-20 10:00:05 UTC, finished 2026-12-20 10:03:10 UTC (succeeded): "
        "took 3 min 5 s."
    )
    assert run["terminal"] is True
    assert run["checkpoint_url"] == f"/api/policies/{policy_id}/checkpoint"
    assert run["evaluate_url"] == f"/evaluation?policy_id={policy_id}"
    listed = httpx.get(f"{live_app.url}/api/policies").json()
    assert [(p["id"], p["job_state"]) for p in listed] == [(policy_id, "succeeded")]


def test_a_cancelled_run_without_checkpoint_is_404_naming_the_field(live_app, settings):
    (job_id,) = add_rows(settings.db_url, Job(kind="train_policy", state="cancelled"))
    (policy_id,) = add_rows(settings.db_url, Policy(name="c", job_id=job_id, checkpoint_path=None))
    r = httpx.get(f"{live_app.url}/api/policies/{policy_id}/checkpoint")
    assert r.status_code == 404
    (d,) = r.json()["detail"]
    assert d["loc"] == ["path", "policy_id"] and "checkpoint_path" in d["msg"]
    run = httpx.get(f"{live_app.url}/api/policies/{policy_id}/run").json()
    assert run["checkpoint_url"] is None and run["evaluate_url"] is None
    assert "no checkpoint" in run["evaluate_note"]
    assert run["job_state"] == "cancelled" and run["terminal"] is True
    assert httpx.get(f"{live_app.url}/api/policies/{policy_id}").json()["job_state"] == "cancelled"


@pytest.mark.parametrize(
    "stored",
    [
        "../outside",  # traversal out of the data dir
        "/etc",  # an absolute path elsewhere
        "policies/job_000009/checkpoints/step_0000001",  # inside, but not on disk
    ],
)
def test_a_checkpoint_path_off_disk_or_outside_the_data_dir_is_404(
    live_app, settings, data_dir, stored
):
    (data_dir.parent / "outside").mkdir(exist_ok=True)
    (data_dir.parent / "outside" / "secret.txt").write_text("not yours")
    (policy_id,) = add_rows(settings.db_url, Policy(name="p", checkpoint_path=stored))
    r = httpx.get(f"{live_app.url}/api/policies/{policy_id}/checkpoint")
    assert r.status_code == 404, r.text
    (d,) = r.json()["detail"]
    assert d["loc"] == ["path", "policy_id"] and "checkpoint_path" in d["msg"]
    assert "not yours" not in r.text


def test_unknown_policy_is_404(live_app):
    for path in ("checkpoint", "run"):
        r = httpx.get(f"{live_app.url}/api/policies/77/{path}")
        assert r.status_code == 404 and r.json()["detail"][0]["loc"] == ["path", "policy_id"]


def test_a_running_job_has_no_evaluate_link_and_counts_time_so_far(live_app, settings, data_dir):
    job = Job(kind="train_policy", state="running")
    job.started_at = dt.datetime.now(dt.UTC) - dt.timedelta(seconds=30)
    (job_id,) = add_rows(settings.db_url, job)
    ckpt = _checkpoint(data_dir, job_id)
    (policy_id,) = add_rows(settings.db_url, Policy(name="r", job_id=job_id, checkpoint_path=ckpt))
    run = httpx.get(f"{live_app.url}/api/policies/{policy_id}/run").json()
    assert run["terminal"] is False and run["evaluate_url"] is None
    assert "running" in run["evaluate_note"]
    assert run["checkpoint_url"] is not None  # the latest checkpoint can be fetched mid-run
    assert run["timing"]["duration_s"] >= 30 and run["timing"]["text"].endswith("so far.")
    assert run["dataset"] is None and "no longer exists" in run["dataset_note"]


def test_training_on_an_empty_dataset_is_422_naming_dataset_id(live_app, settings):
    empty, excluded = Dataset(name="empty", kind="subset"), Dataset(name="ex", kind="scripted")
    empty_id, excluded_id = add_rows(settings.db_url, empty, excluded)
    add_rows(settings.db_url, Episode(dataset_id=excluded_id, index=0, length=5, include=False))
    for ds_id, name in ((empty_id, "empty"), (excluded_id, "ex")):
        body = {"kind": "train_policy", "params": {"dataset_id": ds_id}}
        r = httpx.post(f"{live_app.url}/api/jobs", json=body)
        assert r.status_code == 422, r.text
        (d,) = r.json()["detail"]
        assert d["loc"] == ["body", "params", "dataset_id"] and repr(name) in d["msg"]
    assert httpx.get(f"{live_app.url}/api/jobs").json()["total"] == 0
    # one included episode is enough to queue
    add_rows(settings.db_url, Episode(dataset_id=excluded_id, index=1, length=5))
    body = {"kind": "train_policy", "params": {"dataset_id": excluded_id}}
    assert httpx.post(f"{live_app.url}/api/jobs", json=body).status_code == 201
