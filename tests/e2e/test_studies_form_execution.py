"""The Studies form's execution axis in a real browser (app without workers, so nothing runs):
with every option unticked the form posts a definition without `execution`, and the study's
jobs are the ones (same content keys) a study without the axis always planned; a bad
combination is refused by the server with a notice and an error next to the field it names;
ticking the four options posts the same definition the YAML file with the axis gives, and
resubmitting adds only their evaluations, reusing the plain ones."""

from __future__ import annotations

import json
import typing
from collections.abc import Iterator
from pathlib import Path

import httpx
import pytest
import yaml
from sqlalchemy import select

from control.db import make_engine, make_session_factory, session_scope
from control.models import Job, Study
from control.settings import Settings
from control.studies import ExecutionSpec, StudyDefinition, plan
from tests.e2e.conftest import RunningSystem, screenshot
from tests.studies.test_execution_axis import KEYS_BEFORE
from tests.studies.test_studies import TWO_BY_TWO

pytestmark = pytest.mark.e2e
SHOT = Path("/work/notes/shots/studies_form.png")
AXIS_YAML = """
execution:
  - {mode: plain}
  - {mode: project, leader: right}
  - {mode: project, leader: left, project_interpolation: true}
  - {mode: guide, guidance_scale: 0.05, guidance_schedule: late}
"""


@pytest.fixture
def app_only(data_dir: Path) -> Iterator[RunningSystem]:
    """The app with no worker: submitted studies stay queued."""
    sysm = RunningSystem(data_dir, workers=0)
    try:
        sysm.wait_ready()
        yield sysm
    finally:
        sysm.stop()


def _fill_two_by_two(page) -> None:  # noqa: ANN001
    """The form filled with tests/studies/test_studies.py's TWO_BY_TWO (defaults elsewhere)."""
    page.fill("#study-name", "tiny")
    page.fill("#src-n", "6")
    page.fill("#src-seed", "1")
    page.fill("#study-sizes", "3, 2")
    page.fill("#study-levels", "L0=0, L3=0.005")
    page.select_option("#train-preset", "smoke")
    page.fill("#train-overrides", '{"train.num_steps": 20}')
    page.fill("#eval-trials", "2")


def _submit(page) -> dict:  # noqa: ANN001
    """Click submit; the JSON body the form posted."""
    with page.expect_request(lambda r: r.url.endswith("/api/studies") and r.method == "POST") as rq:
        page.click("#study-submit")
    return json.loads(rq.value.post_data)


def _job_keys(data_dir: Path) -> list[str]:
    engine = make_engine(Settings(data_dir=data_dir).db_url)
    try:
        with session_scope(make_session_factory(engine)) as s:
            study = s.scalar(select(Study).where(Study.name == "tiny"))
            return [j.key for j in s.scalars(select(Job).where(Job.study_id == study.id))]
    finally:
        engine.dispose()


def test_the_execution_axis_from_the_studies_form(app_only, browser_page, data_dir):
    url, page = app_only.url, browser_page
    page.goto(f"{url}/studies")
    # the rows offer exactly the choices the definition accepts
    for sel, fld in [("#exec-project-leader", "leader"), ("#exec-guide-schedule",
                                                          "guidance_schedule")]:  # fmt: skip
        shown = page.locator(f"{sel} option").all_text_contents()
        assert shown == list(typing.get_args(ExecutionSpec.model_fields[fld].annotation))
    assert page.locator("#exec-guide-scale").is_disabled()  # unticked: not sent

    # 1. nothing ticked: no `execution` key, and the plan and keys of a study without the axis
    _fill_two_by_two(page)
    body = _submit(page)
    page.wait_for_url("**/studies/*", timeout=30_000)
    assert "execution" not in body
    assert StudyDefinition.model_validate(body) == StudyDefinition.model_validate(TWO_BY_TWO)
    plain_keys = sorted(j.key for j in plan(StudyDefinition.model_validate(TWO_BY_TWO)))
    assert sorted(_job_keys(data_dir)) == plain_keys
    sid = int(page.url.rsplit("/", 1)[1])
    stored = httpx.get(f"{url}/api/studies/{sid}/study.yaml", timeout=10).text
    assert "execution" not in stored  # what was stored has no axis either

    # 2. bad combinations: the server's 422, in the notice and next to the field it names
    page.goto(f"{url}/studies")
    _fill_two_by_two(page)
    page.check("#exec-plain")
    page.check("#exec-project")
    page.fill("#exec-project-name", "plain")  # two options named "plain"
    _submit(page)
    error = page.locator("#exec-axis-errors + .field-error")
    error.wait_for(timeout=10_000)
    assert "distinct" in error.text_content()
    notice = page.locator("#notice")
    assert notice.is_visible() and "execution" in notice.text_content()
    page.fill("#exec-project-name", "")
    page.check("#exec-guide")
    page.fill("#exec-guide-scale", "20")  # beyond the definition's [0, 10]
    _submit(page)
    error = page.locator("#exec-guide-scale + .field-error")
    error.wait_for(timeout=10_000)
    assert "less than or equal to 10" in error.text_content()
    assert "execution.2.guidance_scale" in page.locator("#notice").text_content()
    SHOT.parent.mkdir(parents=True, exist_ok=True)
    page.screenshot(path=str(SHOT), full_page=True)
    screenshot(page, "studies_form_execution_refused")
    assert sorted(_job_keys(data_dir)) == plain_keys  # nothing queued

    # 3. all four options: the definition the YAML file gives; only their jobs are added
    page.select_option("#exec-project-leader", "right")
    page.check("#exec-project-interp")
    page.fill("#exec-guide-scale", "0.05")
    page.select_option("#exec-guide-schedule", "late")
    body = _submit(page)
    page.wait_for_url("**/studies/*", timeout=30_000)
    from_yaml = StudyDefinition.model_validate({**TWO_BY_TWO, **yaml.safe_load(AXIS_YAML)})
    assert body["execution"] == [
        {"mode": "plain"},
        {"mode": "project", "project_interpolation": False, "leader": "right"},
        {"mode": "project", "project_interpolation": True, "leader": "left"},
        {"mode": "guide", "guidance_scale": 0.05, "guidance_schedule": "late"},
    ]
    assert StudyDefinition.model_validate(body) == from_yaml
    keys = _job_keys(data_dir)
    assert sorted(keys) == sorted(j.key for j in plan(from_yaml))
    assert len(keys) == len(KEYS_BEFORE) + 4 * 3 * 2  # evaluate + analyze per cell, 3 options
    assert int(page.url.rsplit("/", 1)[1]) == sid  # the same study, resubmitted
    cell = page.locator('#grid tr[data-cell="2/L3/s0/guide-0.05-late"]')
    assert cell.locator("td.execution").text_content() == "guide-0.05-late"
