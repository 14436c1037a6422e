"""The Datasets list as a user sees it: a perturbation that keeps nothing says so (notice, row
flag, kept/dropped, η), empty datasets stay out of the source dropdown, which defaults to the
newest scripted dataset and shows the world it inherits; a dataset something depends on cannot
be deleted and the refusal names the dependant."""

from __future__ import annotations

import httpx
import pytest

from control.db import make_engine, make_session_factory, session_scope
from control.models import Dataset, Episode, Policy
from control.settings import Settings
from tests.data.test_lerobot_jobs import add_dataset
from tests.e2e.conftest import screenshot

pytestmark = pytest.mark.e2e


def _settings(system) -> Settings:  # noqa: ANN001
    return Settings(data_dir=system.data_dir)


def _add_rows(settings: Settings, *rows: object) -> list[int]:
    engine = make_engine(settings.db_url)
    with session_scope(make_session_factory(engine)) as s:
        s.add_all(rows)
        s.flush()
        ids = [r.id for r in rows]
    engine.dispose()
    return ids


def test_zero_kept_perturbation_is_flagged_and_sources_are_sensible(system, browser_page):
    settings = _settings(system)
    failed_src = add_dataset(settings, "failed-demos", (), include=(True,), outcome="III")
    good_src = add_dataset(settings, "good-demos", (), include=(True, True))
    newest_scripted = add_dataset(settings, "copy", (), include=(True,))
    (empty,) = _add_rows(settings, Dataset(name="hollow", kind="scripted", stats={}))
    (subset,) = _add_rows(
        settings,
        Dataset(name="good-first1", kind="subset", parent_id=good_src,
                store_path="datasets/good-demos/store.zarr"),
    )  # fmt: skip
    _add_rows(settings, Episode(dataset_id=subset, index=0, length=5))  # newest, not empty
    page = browser_page
    page.goto(f"{system.url}/datasets")
    options = page.locator("#pert-source option")
    values = [int(v) for v in options.evaluate_all("os => os.map(o => o.value)")]
    assert empty not in values  # no episodes: not a source
    assert values[0] == subset and set(values) == {subset, newest_scripted, good_src, failed_src}
    # the newest scripted dataset (not the newer subset) is the default, and the form shows
    # the world the perturbation inherits from it
    assert page.locator("#pert-source").input_value() == str(newest_scripted)
    assert page.locator("#pert-world").inner_text() == "firm-16N (16 N)"
    row = page.locator(f"#datasets-table tr[data-dataset-id='{empty}']")
    assert row.locator(".empty-flag").inner_text() == "empty"

    page.select_option("#pert-source", str(failed_src))
    page.fill("#pert-name", "nothing-kept")
    page.fill("#pert-eta", "0.002")
    page.click("#pert-submit")
    # the job "succeeds" with nothing in it: the page reloads and says so
    page.wait_for_selector("#datasets-table a:has-text('nothing-kept')", timeout=180_000)
    notice = page.locator("#notice")
    notice.wait_for(state="visible", timeout=10_000)
    assert "0 episodes kept of 1 source episodes" in notice.inner_text()
    assert "1 skipped (not successful demonstrations)" in notice.inner_text()
    new = page.locator(
        "#datasets-table tr[data-dataset-id]", has=page.locator("a:has-text('nothing-kept')")
    )
    new_id = new.get_attribute("data-dataset-id")
    assert new.locator(".n-episodes").inner_text().startswith("0")
    assert new.locator(".empty-flag").is_visible()
    assert new.locator(".eta").inner_text() == "0.002"
    assert new.locator(".kept-dropped").inner_text().startswith("0 / 0")
    assert "(+1 skipped)" in new.locator(".kept-dropped").inner_text()
    warning = page.locator(f"tr[data-warning-for='{new_id}']")
    assert "0 episodes kept" in warning.inner_text()  # stays after the notice is gone
    assert new_id not in page.locator("#pert-source option").evaluate_all(
        "os => os.map(o => o.value)"
    )
    screenshot(page, "datasets_zero_kept")


def test_delete_is_refused_while_something_depends_on_it(system, browser_page):
    settings = _settings(system)
    used = add_dataset(settings, "trained-on", (), include=(True,))
    (policy,) = _add_rows(
        settings, Policy(name="pol-a", dataset_id=used, preset="smoke", config={})
    )
    spare = add_dataset(settings, "spare", (), include=(True,))
    page = browser_page
    dialogs: list[str] = []  # the confirmation is in the page now, never a browser dialog
    page.on("dialog", lambda d: (dialogs.append(d.message), d.dismiss()))
    page.goto(f"{system.url}/datasets")
    page.locator(f"tr[data-dataset-id='{used}'] .ds-delete").click()
    page.locator(f"tr[data-dataset-id='{used}'] .lc-confirm-yes").click()
    notice = page.locator("#notice")
    notice.wait_for(state="visible", timeout=10_000)
    assert f"is used by policy {policy} 'pol-a'" in notice.inner_text()
    assert page.locator(f"tr[data-dataset-id='{used}']").count() == 1
    # the API says the same, naming the dependant; without confirm a good dataset stays
    r = httpx.delete(f"{system.url}/api/datasets/{used}?confirm=true")
    assert r.status_code == 409 and f"policy {policy} 'pol-a'" in r.json()["detail"][0]["msg"]
    r = httpx.delete(f"{system.url}/api/datasets/{spare}")
    assert r.status_code == 409 and r.json()["detail"][0]["loc"] == ["query", "confirm"]
    page.locator(f"tr[data-dataset-id='{spare}'] .ds-delete").click()
    page.locator(f"tr[data-dataset-id='{spare}'] .lc-confirm-yes").click()
    page.wait_for_selector("#notice.info", timeout=10_000)
    assert "deleted" in page.locator("#notice").inner_text()
    assert page.locator(f"tr[data-dataset-id='{spare}']").count() == 0
    assert not (settings.data_dir / "datasets/spare").exists()
    assert dialogs == []
    screenshot(page, "datasets_delete_refused")
