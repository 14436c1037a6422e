"""The Archive / Unarchive / Delete buttons of the dataset, training run and evaluation run
pages, clicked in Chromium: an archived dataset leaves the list and the perturbation dropdown
and comes back; a delete asks in the page, a refusal shows the server's message in the page
notice, a delete goes back to the list, says so, and the rows and files are gone."""

from __future__ import annotations

import httpx
import pytest

from control.db import make_engine, make_session_factory, session_scope
from control.models import EvalRun, EvalTrial, Job, Policy
from control.settings import Settings
from control.world import WORLDS
from tests.data.test_lerobot_jobs import add_dataset
from tests.e2e.conftest import screenshot

pytestmark = pytest.mark.e2e
WORLD = WORLDS["firm-16N"].model_dump(mode="json")


def _add(settings: Settings, row: object) -> int:
    engine = make_engine(settings.db_url)
    with session_scope(make_session_factory(engine)) as s:
        s.add(row)
        s.flush()
        row_id = row.id
    engine.dispose()
    return row_id


def _policy_and_run(settings: Settings, dataset_id: int) -> tuple[int, int]:
    """A trained policy with a checkpoint folder, and a finished run of it with trial records."""
    train = _add(settings, Job(kind="train_policy", params={}, state="succeeded", progress=1.0))
    run_dir = settings.data_dir / f"policies/job_{train:06d}"
    (run_dir / "checkpoints" / "step_000010").mkdir(parents=True)
    (run_dir / "checkpoints" / "step_000010" / "model.safetensors").write_bytes(b"x")
    policy = _add(settings, Policy(
        name="pol-e2e", preset="smoke", config={}, dataset_id=dataset_id, job_id=train,
        checkpoint_path=f"policies/job_{train:06d}/checkpoints/step_000010",
        metrics={"run_dir": f"policies/job_{train:06d}"}, world=WORLD,
    ))  # fmt: skip
    evaluate = _add(settings, Job(kind="evaluate", params={}, state="succeeded", progress=1.0))
    out_dir = f"evals/job_{evaluate:06d}"
    (settings.data_dir / out_dir / "trials").mkdir(parents=True)
    (settings.data_dir / out_dir / "trials" / "trial_0000.npz").write_bytes(b"x")
    run = _add(settings, EvalRun(
        policy_id=policy, job_id=evaluate, n_trials=1, params={"out_dir": out_dir}, world=WORLD,
    ))  # fmt: skip
    _add(settings, EvalTrial(run_id=run, index=0, seed=0, outcome="I",
                             artifact_path=f"{out_dir}/trials/trial_0000.npz"))  # fmt: skip
    return policy, run


def _notice(page) -> str:  # noqa: ANN001
    notice = page.locator("#notice")
    notice.wait_for(state="visible", timeout=10_000)
    return notice.inner_text()


def _delete(page) -> None:  # noqa: ANN001
    """Delete, asked for in the page (no dialog), then confirmed."""
    page.click("#lifecycle .lc-delete")
    bar = page.locator("#lifecycle .lc-confirm")
    assert bar.is_visible() and "for good?" in bar.inner_text()
    page.click("#lifecycle .lc-confirm-yes")


def test_archive_hides_a_dataset_from_the_list_and_its_dropdown(system, browser_page):
    settings = Settings(data_dir=system.data_dir)
    ds = add_dataset(settings, "to-archive", (), include=(True,))
    other = add_dataset(settings, "stays", (), include=(True,))
    page = browser_page
    page.on("dialog", lambda d: pytest.fail(f"unexpected dialog: {d.message}"))
    page.goto(f"{system.url}/datasets/{ds}")
    assert page.locator("#lifecycle .lc-unarchive").is_hidden()
    page.click("#lifecycle .lc-archive")
    page.wait_for_selector("#lifecycle .archived-badge", timeout=10_000)  # reloaded, archived
    assert f"Dataset {ds} “to-archive” archived" in _notice(page)
    assert page.locator("#lifecycle .lc-unarchive").is_visible()
    assert page.locator("#lifecycle .lc-archive").is_hidden()

    page.goto(f"{system.url}/datasets")
    assert page.locator(f"tr[data-dataset-id='{ds}']").count() == 0
    assert page.locator(f"tr[data-dataset-id='{other}']").count() == 1
    sources = page.locator("#pert-source option").evaluate_all("os => os.map(o => o.value)")
    assert str(ds) not in sources and str(other) in sources
    page.click("#show-archived")
    page.wait_for_selector(f"tr[data-dataset-id='{ds}'] .archived-badge", timeout=10_000)
    assert "archived=true" in page.url
    assert page.locator(f"tr[data-dataset-id='{other}'] .archived-badge").count() == 0
    sources = page.locator("#pert-source option").evaluate_all("os => os.map(o => o.value)")
    assert str(ds) not in sources  # listed again, still not offered as a source
    screenshot(page, "lifecycle_archived_list")

    page.goto(f"{system.url}/datasets/{ds}")
    page.click("#lifecycle .lc-unarchive")
    page.wait_for_selector("#lifecycle .lc-archive:visible", timeout=10_000)
    assert "unarchived" in _notice(page)
    page.goto(f"{system.url}/datasets")
    assert page.locator(f"tr[data-dataset-id='{ds}']").count() == 1


def test_delete_is_refused_in_the_page_then_goes_in_order(system, browser_page):
    settings = Settings(data_dir=system.data_dir)
    ds = add_dataset(settings, "trained-on", (), include=(True,))
    policy, run = _policy_and_run(settings, ds)
    page = browser_page
    page.on("dialog", lambda d: pytest.fail(f"unexpected dialog: {d.message}"))

    # the policy: asked in the page, "keep it" keeps it, then the refusal names its run
    page.goto(f"{system.url}/training/{policy}")
    page.click("#lifecycle .lc-delete")
    page.click("#lifecycle .lc-confirm-no")
    assert page.locator("#lifecycle .lc-confirm").is_hidden()
    _delete(page)
    text = _notice(page)
    assert f"policy {policy} 'pol-e2e' is used by evaluation run {run}" in text
    assert page.url.endswith(f"/training/{policy}")
    assert httpx.get(f"{system.url}/api/policies/{policy}").status_code == 200
    screenshot(page, "lifecycle_delete_refused")

    # the dataset it was trained on: refused too
    page.goto(f"{system.url}/datasets/{ds}")
    _delete(page)
    assert f"is used by policy {policy} 'pol-e2e'" in _notice(page)

    # the run goes: back to the list, which says so; rows and trial records gone
    page.goto(f"{system.url}/evaluation/{run}")
    _delete(page)
    page.wait_for_url(f"{system.url}/evaluation", timeout=10_000)
    assert f"Evaluation run {run} deleted" in _notice(page)
    assert page.locator(f"#runs-table tr[data-run-id='{run}']").count() == 0
    assert httpx.get(f"{system.url}/api/evals/{run}").status_code == 404
    assert not list((settings.data_dir / "evals").iterdir())

    # then the policy, then the dataset
    page.goto(f"{system.url}/training/{policy}")
    _delete(page)
    page.wait_for_url(f"{system.url}/training", timeout=10_000)
    assert f"Policy {policy} “pol-e2e” deleted" in _notice(page)
    assert page.locator(f"#policies-table tr[data-policy-id='{policy}']").count() == 0
    assert not list((settings.data_dir / "policies").iterdir())
    page.goto(f"{system.url}/datasets/{ds}")
    _delete(page)
    page.wait_for_url(f"{system.url}/datasets", timeout=10_000)
    assert f"Dataset {ds} “trained-on” deleted" in _notice(page)
    assert page.locator(f"tr[data-dataset-id='{ds}']").count() == 0
    assert not (settings.data_dir / "datasets" / "trained-on").exists()
    screenshot(page, "lifecycle_deleted")


def test_the_list_asks_in_the_page_and_says_when_all_are_archived(system, browser_page):
    settings = Settings(data_dir=system.data_dir)
    used = add_dataset(settings, "list-used", (), include=(True,))
    spare = add_dataset(settings, "list-spare", (), include=(True,))
    policy = _add(settings, Policy(name="pol-list", preset="smoke", config={}, dataset_id=used))
    page = browser_page
    page.on("dialog", lambda d: pytest.fail(f"unexpected dialog: {d.message}"))
    page.goto(f"{system.url}/datasets")

    def row(ds: int):  # noqa: ANN202
        return page.locator(f"tr[data-dataset-id='{ds}']")

    # a row's delete asks in the page; "keep it" keeps it
    row(spare).locator(".ds-delete").click()
    bar = row(spare).locator(".lc-confirm")
    assert bar.is_visible()
    assert bar.inner_text().startswith(
        f"Delete dataset {spare} “list-spare” and its files for good?"
    )
    row(spare).locator(".lc-confirm-no").click()
    assert bar.is_hidden() and row(spare).count() == 1
    # a refusal names the dependant in the page notice, and the row stays
    row(used).locator(".ds-delete").click()
    row(used).locator(".lc-confirm-yes").click()
    assert f"is used by policy {policy} 'pol-list'" in _notice(page)
    assert row(used).count() == 1 and row(used).locator(".lc-confirm").is_hidden()
    # confirmed: the list again, saying so; row and files gone
    row(spare).locator(".ds-delete").click()
    row(spare).locator(".lc-confirm-yes").click()
    page.wait_for_selector("#notice.info", timeout=10_000)
    assert f"Dataset {spare} “list-spare” deleted" in _notice(page)
    assert row(spare).count() == 0 and row(used).count() == 1
    assert httpx.get(f"{system.url}/api/datasets/{spare}").status_code == 404
    assert not (settings.data_dir / "datasets" / "list-spare").exists()

    # every dataset archived: the empty list says so and links to them
    other = add_dataset(settings, "list-other", (), include=(True,))
    for ds in (used, other):
        assert httpx.post(f"{system.url}/api/datasets/{ds}/archive").status_code == 200
    page.goto(f"{system.url}/datasets")
    empty = page.locator("#datasets-empty")
    page.wait_for_selector("#empty-show-archived", timeout=10_000)
    assert empty.inner_text() == "All 2 datasets are archived — show archived"
    page.click("#empty-show-archived")
    page.wait_for_selector(f"tr[data-dataset-id='{used}'] .archived-badge", timeout=10_000)
    assert row(other).count() == 1
    screenshot(page, "lifecycle_list_all_archived")
    # one dataset, archived
    for ds in (used, other):
        httpx.post(f"{system.url}/api/datasets/{ds}/unarchive")
    assert httpx.delete(f"{system.url}/api/datasets/{other}?confirm=true").status_code == 204
    httpx.post(f"{system.url}/api/datasets/{used}/archive")
    page.goto(f"{system.url}/datasets")
    page.wait_for_selector("#empty-show-archived", timeout=10_000)
    assert empty.inner_text() == "The only dataset is archived — show archived"
