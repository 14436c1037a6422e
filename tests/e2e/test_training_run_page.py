"""The training run page as a researcher reads it, in a real browser: the config panel (names,
not ids), loss and learning-rate curves (the LR as the trainer's schedule gives it, a sentence
for an old run without one), the wall-clock in words, a checkpoint download that is the
checkpoint's bytes, "Evaluate this policy" preselecting it, no cancel button once the job is
over; the Training form's dataset choice (episode counts, empty ones disabled) and the
Evaluation dropdown showing a cancelled policy's state."""

from __future__ import annotations

import datetime as dt
import io
import json
import re
import zipfile

import httpx
import pytest

from app.routes.policies import duration_words
from control.models import Dataset, Policy
from control.policy_config import make_config
from control.settings import Settings
from control.world import WORLDS
from tests.conftest import add_rows, wait_until
from tests.e2e.conftest import screenshot
from worker.policy.train import lr_at

pytestmark = pytest.mark.e2e

OVERRIDES = {"train.num_steps": 60, "train.log_every": 5, "train.val_every": 30}


def _job_done(url: str, job_id: int) -> dict:
    def done():
        j = httpx.get(f"{url}/api/jobs/{job_id}").json()
        return j if j["state"] in ("succeeded", "failed", "cancelled") else None

    return wait_until(done, timeout=600, interval=0.5, what=f"job {job_id}")


def _cell(page, table: str, key: str) -> str:
    return page.inner_text(f"#{table} tr[data-key='{key}'] td").strip()


def _parse(t: str) -> dt.datetime:
    d = dt.datetime.fromisoformat(t)
    return d if d.tzinfo else d.replace(tzinfo=dt.UTC)


def test_training_run_page_shows_what_a_researcher_expects(system, browser_page):
    url, page, data_dir = system.url, browser_page, system.data_dir
    gen = httpx.post(
        f"{url}/api/jobs",
        json={"kind": "generate_demos", "params": {"name": "pipe", "n_episodes": 2, "seed": 2}},
    ).json()
    assert _job_done(url, gen["id"])["state"] == "succeeded"
    (empty_id,) = add_rows(
        Settings(data_dir=data_dir).db_url, Dataset(name="hollow", kind="subset")
    )

    # the Training form: counts shown, the empty dataset listed but not selectable
    page.goto(f"{url}/training")
    page.wait_for_selector("#train-dataset[data-counted]", state="attached")
    pipe_opt = page.locator("#train-dataset option[value='1']")
    empty_opt = page.locator(f"#train-dataset option[value='{empty_id}']")
    assert pipe_opt.inner_text() == "1 · pipe (scripted) · 2 episodes"
    assert empty_opt.inner_text().endswith("(empty)") and empty_opt.is_disabled()
    assert page.input_value("#train-dataset") == "1"  # the newest (empty) one is not preselected
    page.select_option("#train-preset", "smoke")
    page.fill("#train-overrides", json.dumps(OVERRIDES))
    page.click("#train-submit")
    page.wait_for_url("**/training/*", timeout=120_000)
    policy_id = int(page.url.rsplit("/", 1)[1])
    page.wait_for_selector("#run-state:text('succeeded')", timeout=600_000)
    page.wait_for_selector("#run-download:not([hidden])", timeout=30_000)

    # no cancel button on a finished run
    assert page.locator("#run-cancel").count() == 0

    # config panel: names and values of the stored config
    cfg = make_config("smoke", OVERRIDES)
    assert page.inner_text("#config-dataset") == "pipe"
    assert page.get_attribute("#config-dataset", "href") == "/datasets/1"
    assert "2 episodes" in page.inner_text("#config-data tr[data-key='dataset'] td")
    assert _cell(page, "config-data", "world") == WORLDS["tight-9N"].label()
    assert _cell(page, "config-train", "train.num_steps") == "60"
    assert _cell(page, "config-train", "train.batch_size") == str(cfg.train.batch_size)
    assert _cell(page, "config-train", "train.lr") == f"{cfg.train.lr:g}"
    assert _cell(page, "config-train", "train.seed") == str(cfg.train.seed)
    assert _cell(page, "config-model", "horizon") == str(cfg.horizon)
    assert _cell(page, "config-model", "n_obs_steps") == str(cfg.n_obs_steps)
    assert page.inner_text("#run-dataset-title") == "pipe"

    # the LR curve: drawn, one point per logged row, the schedule's value at each step
    page.wait_for_function("() => +document.getElementById('lr-plot').dataset.points === 12")
    assert page.locator("#lr-plot .scatterlayer .trace").count() == 1
    assert page.locator("#lr-missing").is_hidden()
    xs, ys = page.evaluate(
        "() => { const t = document.getElementById('lr-plot').data[0]; return [t.x, t.y]; }"
    )
    assert xs == list(range(5, 61, 5))
    assert ys == pytest.approx([lr_at(s - 1, cfg) for s in xs], rel=1e-12)
    assert page.locator("#loss-plot .scatterlayer .trace").count() == 2

    # wall-clock in words, from the job row
    policy = httpx.get(f"{url}/api/policies/{policy_id}").json()
    job = httpx.get(f"{url}/api/jobs/{policy['job_id']}").json()
    start, end = _parse(job["started_at"]), _parse(job["finished_at"])
    took = duration_words((end - start).total_seconds())
    timing = page.inner_text("#run-timing")
    assert timing == (
        f"Started {start:%Y-%m-%d %H:%M:%S} UTC, finished {end:%Y-%m-%d %H:%M:%S} UTC "
        f"(succeeded): took {took}."
    )
    screenshot(page, "training_run_page")

    # the download link's target is the checkpoint directory, byte for byte
    href = page.get_attribute("#run-download", "href")
    assert href == f"/api/policies/{policy_id}/checkpoint"
    with page.expect_download() as dl:
        page.click("#run-download")
    with open(dl.value.path(), "rb") as f:
        blob = f.read()
    ckpt_dir = data_dir / policy["checkpoint_path"]
    on_disk = {p.name: p.read_bytes() for p in ckpt_dir.iterdir() if p.is_file()}
    assert {"checkpoint.json", "weights.safetensors"} <= set(on_disk)
    with zipfile.ZipFile(io.BytesIO(blob)) as zf:
        got = {n.rsplit("/", 1)[1]: zf.read(n) for n in zf.namelist()}
    assert got == on_disk

    # "Evaluate this policy" opens the Evaluation form with it chosen
    assert page.get_attribute("#run-evaluate", "href") == f"/evaluation?policy_id={policy_id}"
    page.click("#run-evaluate")
    page.wait_for_url(f"**/evaluation?policy_id={policy_id}")
    assert page.input_value("#eval-policy") == str(policy_id)

    # a run cancelled from its page: the button while it runs, gone once cancelled
    long = {"train.num_steps": 100_000, "train.log_every": 5, "train.checkpoint_every": 50}
    body = {"kind": "train_policy", "params": {"dataset_id": 1, "name": "long", "overrides": long}}
    job2 = httpx.post(f"{url}/api/jobs", json=body).json()

    def started():
        mine = [p for p in httpx.get(f"{url}/api/policies").json() if p["job_id"] == job2["id"]]
        return mine[0]["id"] if mine else None

    long_id = wait_until(started, timeout=120, interval=0.5, what="the long run's policy")
    page.goto(f"{url}/training/{long_id}")
    page.wait_for_selector("#run-cancel:not([hidden])", timeout=60_000)
    assert page.locator("#run-evaluate").is_hidden()
    # the note arrives with the page's first summary fetch, which may follow the button
    page.wait_for_function(
        "() => document.getElementById('run-actions-note').textContent.includes('running')",
        timeout=60_000,
    )
    page.click("#run-cancel")
    page.wait_for_selector("#run-state:text('cancelled')", timeout=120_000)
    page.wait_for_function("() => !document.getElementById('run-cancel')", timeout=30_000)
    assert page.locator("#run-evaluate").is_hidden()
    assert re.search(r"finished .* \(cancelled\): took ", page.inner_text("#run-timing"))

    # the Evaluation dropdown says which policy was cancelled
    page.goto(f"{url}/evaluation")
    page.wait_for_selector("#eval-policy[data-labelled]", state="attached")
    assert page.locator(f"#eval-policy option[value='{long_id}']").inner_text() == (
        f"{long_id} · long (cancelled)"
    )
    assert "(" not in page.locator(f"#eval-policy option[value='{policy_id}']").inner_text()


def test_an_old_run_without_lr_says_so_instead_of_an_empty_plot(system, browser_page):
    url, page, data_dir = system.url, browser_page, system.data_dir
    run_dir = data_dir / "policies" / "old_run"
    run_dir.mkdir(parents=True)
    rows = [{"step": 10, "loss": 0.5}, {"step": 20, "loss": 0.25, "val_loss": 0.3}]
    (run_dir / "metrics.jsonl").write_text("".join(json.dumps(r) + "\n" for r in rows))
    cfg = make_config("smoke", {})
    policy = Policy(
        name="old", preset="smoke", config=cfg.to_dict(), metrics={"run_dir": "policies/old_run"}
    )
    (policy_id,) = add_rows(Settings(data_dir=data_dir).db_url, policy)
    page.goto(f"{url}/training/{policy_id}")
    page.wait_for_selector("#lr-missing:not([hidden])")
    assert "no learning rate" in page.inner_text("#lr-missing")
    assert page.locator("#lr-plot").is_hidden()
    assert page.locator("#loss-plot .scatterlayer .trace").count() == 2
    assert page.inner_text("#run-timing") == "No training job is recorded for this policy."
    assert page.locator("#run-download").is_hidden() and page.locator("#run-evaluate").is_hidden()
    assert "no checkpoint_path" in page.inner_text("#run-actions-note")
    assert page.locator("#run-cancel").count() == 0
