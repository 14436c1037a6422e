"""Runs labelled by hand (hardware rollouts) are marked where runs are compared, in a real
browser over real HTTP: the comparison page and the study page give such a run the badge
"hand-labelled (n of m labelled)" (the words of control.comparison.hand_label_mark, from the
labels given through the API), and, while some of its trials await a label, say that its
success counts only the labelled ones; runs judged in simulation get neither."""

from __future__ import annotations

import httpx
import pytest

from control.comparison import hand_label_mark
from control.db import make_engine, make_session_factory, session_scope
from control.hand_labels import relabel
from control.models import EvalRun, EvalTrial
from control.studies import StudyDefinition, submit
from tests.e2e.conftest import browser_page, screenshot  # noqa: F401  (the browser fixture)
from tests.studies.test_study_pages import STUDY, finish

pytestmark = pytest.mark.e2e
METRICS = {"n_knots": 10, "pos_cm_mean": 0.5, "pos_cm_std": 0.1, "rot_deg_mean": 1.0,
           "rot_deg_std": 0.2}  # fmt: skip


def _hardware_run(s, n_trials: int, run: EvalRun | None = None) -> int:  # noqa: ANN001
    """A hand-labelled run (as worker/jobs/hardware.py writes it) with unlabelled trials."""
    if run is None:
        run = EvalRun(n_trials=n_trials, seed=0, baseline="scripted")
        s.add(run)
    run.params = {"labelled_by_hand": True, "policy": "scripted"}
    s.flush()
    for i in range(n_trials):
        s.add(EvalTrial(run_id=run.id, index=i, seed=i, outcome=None, metrics=dict(METRICS)))
    run.summary = relabel({}, [(None, METRICS)] * n_trials)
    s.flush()
    return run.id


def _label(url: str, run_id: int, outcomes: list[str]) -> None:
    for i, o in enumerate(outcomes):
        r = httpx.post(f"{url}/api/evals/{run_id}/trials/{i}/label", json={"outcome": o},
                       timeout=10)  # fmt: skip
        assert r.status_code == 200, r.text


def _mark(sessions, run_id: int) -> dict:  # noqa: ANN001
    with session_scope(sessions) as s:
        run = s.get(EvalRun, run_id)
        return hand_label_mark(run.params, run.summary, run.n_trials)


@pytest.fixture
def sessions(settings):
    engine = make_engine(settings.db_url)
    yield make_session_factory(engine)
    engine.dispose()


def test_the_comparison_marks_hand_labelled_runs(live_app, sessions, browser_page):  # noqa: F811
    url, page = live_app.url, browser_page
    with session_scope(sessions) as s:
        sim = EvalRun(n_trials=2, seed=0, baseline="scripted", params={},
                      summary={"n": 2, "counts": {"I": 2, "II": 0, "III": 0, "IV": 0},
                               "binary_success_rate": 1.0})  # fmt: skip
        s.add(sim)
        s.flush()
        sim_id, partial, full = sim.id, _hardware_run(s, 3), _hardware_run(s, 1)
    _label(url, partial, ["I", "III"])  # one trial left unlabelled
    _label(url, full, ["II"])
    assert _mark(sessions, partial)["badge"] == "hand-labelled (2 of 3 labelled)"

    page.goto(f"{url}/evaluation/compare?runs={sim_id},{partial},{full}")
    rows = page.locator("#compare-table tbody tr")
    rows.first.wait_for(timeout=15_000)
    assert rows.count() == 3
    badge = "#compare-table tr[data-run-id='{}'] .hand-label-badge"
    assert page.locator(badge.format(partial)).text_content() == _mark(sessions, partial)["badge"]
    assert page.locator(badge.format(full)).text_content() == "hand-labelled (1 of 1 labelled)"
    assert page.locator(badge.format(sim_id)).count() == 0
    # the shown success is over the labelled trials (I, III: 50 %), and the page says so
    cells = page.locator(f"#compare-table tr[data-run-id='{partial}'] td").all_text_contents()
    assert cells[1] == "2" and cells[3] == "50.0%"
    notes = page.locator("#hand-label-notes li")
    assert page.locator("#hand-label-notes").is_visible() and notes.count() == 1
    assert notes.first.get_attribute("data-run-id") == str(partial)
    text = notes.first.text_content()
    assert "success counts only the 2 labelled of its 3 trials (1 awaits a label)" in text
    assert text.endswith(_mark(sessions, partial)["note"])
    screenshot(page, "compare_hand_labelled")

    # labelling the last trial drops the note, and the badge follows
    _label(url, partial, ["I", "III", "I"])
    page.reload()
    page.locator(badge.format(partial)).wait_for(timeout=15_000)
    assert page.locator(badge.format(partial)).text_content() == "hand-labelled (3 of 3 labelled)"
    assert page.locator("#hand-label-notes").is_hidden()


def test_the_study_page_marks_a_hand_labelled_cell(live_app, sessions, browser_page):  # noqa: F811
    url, page = live_app.url, browser_page
    defn = StudyDefinition.model_validate(STUDY)
    with session_scope(sessions) as s:
        sid = submit(s, defn).study.id
        ids = finish(s, defn)
        hw = _hardware_run(s, 4, s.get(EvalRun, ids["evaluate/2/L3/s0"]))
    _label(url, hw, ["I", "II", "IV"])  # 3 of 4 labelled

    report = httpx.get(f"{url}/api/studies/{sid}/report.json", timeout=10).json()
    by = {c["key"]: c for c in report["cells"]}
    assert "hand_labelled" not in by["2/L0/s0"]
    assert by["2/L3/s0"]["hand_labelled"] == _mark(sessions, hw)
    assert by["2/L3/s0"]["n_trials"] == 3 and by["2/L3/s0"]["binary_success_rate"] == 2 / 3

    page.goto(f"{url}/studies/{sid}")
    page.locator("#outcomes-table tbody tr").nth(1).wait_for(timeout=15_000)
    rows = page.locator("#outcomes-table tbody tr")
    texts = [rows.nth(i).locator("td").all_text_contents() for i in range(rows.count())]
    assert [t[1] for t in texts] == ["L0", "L3"]
    assert texts[0][4] == "4"  # the simulated cell: no badge
    assert texts[1][4] == "3 hand-labelled (3 of 4 labelled)"
    assert texts[1][5] == "1/1/0/1"
    assert page.locator("#table2 .hand-label-badge").all_text_contents() == [
        "hand-labelled (3 of 4 labelled)"
    ]
    note = page.locator("#hand-label-notes li")
    assert page.locator("#hand-label-notes").is_visible() and note.count() == 1
    assert note.first.text_content() == (
        f"2/L3/s0 (run {hw}): success counts only the 3 labelled of its 4 trials (1 awaits a label)"
    )
    screenshot(page, "study_hand_labelled")
