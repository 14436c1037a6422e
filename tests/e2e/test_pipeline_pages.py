"""A real browser trains a smoke policy from the Training form (the loss plot updates), then
evaluates it from the Evaluation form and sees the study-style success bar."""

from __future__ import annotations

import httpx
import pytest

from tests.conftest import wait_until
from tests.e2e.conftest import screenshot

pytestmark = pytest.mark.e2e


def _job_done(url: str, job_id: int) -> dict:
    def done():
        j = httpx.get(f"{url}/api/jobs/{job_id}").json()
        return j if j["state"] in ("succeeded", "failed", "cancelled") else None

    return wait_until(done, timeout=600, interval=0.5, what=f"job {job_id}")


def test_train_then_evaluate_from_the_forms(system, browser_page):
    url, page = system.url, browser_page
    gen = httpx.post(
        f"{url}/api/jobs",
        json={"kind": "generate_demos", "params": {"name": "pipe", "n_episodes": 2, "seed": 2}},
    ).json()
    assert _job_done(url, gen["id"])["state"] == "succeeded"

    page.goto(f"{url}/training")
    page.select_option("#train-dataset", value="1")
    page.select_option("#train-preset", "smoke")
    overrides = '{"train.num_steps": 120, "train.log_every": 5, "train.val_every": 40}'
    page.fill("#train-overrides", overrides)
    page.click("#train-submit")
    page.wait_for_url("**/training/*", timeout=120_000)
    # the loss curve grows while training runs, then the job finishes
    page.wait_for_function(
        "() => +document.getElementById('loss-plot').dataset.points >= 2", timeout=300_000
    )
    first = int(page.get_attribute("#loss-plot", "data-points"))
    page.wait_for_selector("#run-state:text('succeeded')", timeout=600_000)
    page.wait_for_function(
        f"() => +document.getElementById('loss-plot').dataset.points > {first}", timeout=30_000
    )
    assert page.locator("#ckpt-list li").count() >= 1
    screenshot(page, "training_run")

    page.goto(f"{url}/evaluation")
    page.select_option("#eval-policy", index=1)  # the trained policy (0 is the baseline)
    page.fill("#eval-trials", "2")
    page.fill("#eval-limit", "8")
    page.click("#eval-submit")
    page.wait_for_url("**/evaluation/*", timeout=600_000)
    page.wait_for_selector("#success-bar .barlayer .trace", state="attached", timeout=30_000)
    assert page.locator("#success-bar .barlayer .trace").count() == 4  # I, II, III, IV
    assert page.locator("#trials-table tr[data-trial]").count() == 2
    assert page.locator("#error-table tr[data-run-id]").count() == 1
    screenshot(page, "evaluation_run")
