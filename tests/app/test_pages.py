"""Server-rendered pages: every dataset, policy and run page shows its world, the comparison
page's across-policy summary comes from control/comparison.py, and no template carries code
(scripts load from /static; page data travels in data attributes)."""

from __future__ import annotations

import re

import httpx
import pytest

from control.comparison import summarize_across_policies
from control.world import WORLDS
from tests.conftest import REPO

TEMPLATES = sorted((REPO / "frontend" / "templates").glob("*.html"))
SCRIPT_RE = re.compile(r"<script\b([^>]*)>(.*?)</script>", re.S | re.I)
HANDLER_RE = re.compile(r"<[a-z][^>]*\son[a-z]+\s*=", re.I)


@pytest.mark.parametrize("path", TEMPLATES, ids=lambda p: p.name)
def test_templates_have_no_inline_code(path):
    text = path.read_text()
    for attrs, body in SCRIPT_RE.findall(text):
        if "src=" in attrs:
            assert not body.strip(), f"{path.name}: a <script src> with a body"
        else:
            assert re.search(r'type="application/json"', attrs), f"{path.name}: inline <script>"
    assert not HANDLER_RE.search(text), f"{path.name}: inline event handler attribute"


def _add(settings, *rows):
    from control.db import make_engine, make_session_factory, session_scope

    with session_scope(make_session_factory(make_engine(settings.db_url))) as s:
        for row in rows:
            s.add(row)
            s.flush()
        return [row.id for row in rows]


def test_dataset_policy_and_run_pages_show_their_world(live_app, settings):
    from control.models import Dataset, EvalRun, Policy

    firm = WORLDS["firm-16N"].model_dump(mode="json")
    new, old = _add(
        settings,
        Dataset(name="firm", kind="scripted", world=firm),
        Dataset(name="old", kind="scripted"),
    )
    (policy,) = _add(settings, Policy(name="p", dataset_id=new, world=firm))
    (run,) = _add(settings, EvalRun(n_trials=0, policy_id=policy, world=firm))
    label = WORLDS["firm-16N"].label()
    assert label == "firm-16N (16 N)"
    for path in (f"/datasets/{new}", f"/training/{policy}", f"/evaluation/{run}"):
        page = httpx.get(f"{live_app.url}{path}").text
        assert f'<b class="world-label">{label}</b>' in page, path
        assert "finger_force_n" in page and "16.0" in page, path  # the full config, folded
    assert '<b class="world-label">unknown</b>' in httpx.get(f"{live_app.url}/datasets/{old}").text
    listing = httpx.get(f"{live_app.url}/datasets").text
    assert f'<td class="world-label">{label}</td>' in listing
    assert '<td class="world-label">unknown</td>' in listing
    for path in ("/training", "/evaluation"):
        assert f'<td class="world-label">{label}</td>' in httpx.get(f"{live_app.url}{path}").text


def _analysis(r: float, js: float) -> dict:
    coefs = {c: {"statistic": r} for c in ("pearson", "spearman", "pearson_log")}
    return {
        "correlation": {"pos_err": coefs, "rot_err": coefs},
        "divergence": {"K_mean": {"js": js}, "K_max": {"js": None}},
    }


def test_compare_page_renders_the_summary_across_policies(live_app, settings):
    from control.models import EvalRun

    analyses = [_analysis(-0.1, 0.02), _analysis(-0.3, 0.04)]
    ids = _add(
        settings,
        *[EvalRun(n_trials=1, baseline="scripted", summary={"analysis": a}) for a in analyses],
        EvalRun(n_trials=1, baseline="scripted"),  # not analysed: left out
    )
    page = httpx.get(f"{live_app.url}/evaluation/compare?runs={','.join(map(str, ids))}").text
    assert page.count('<tr data-run-id="') == 2
    for run_id, (r, js) in zip(ids, ((-0.1, 0.02), (-0.3, 0.04)), strict=False):
        row = page.split(f'<tr data-run-id="{run_id}">')[1].split("</tr>")[0]
        cells = [c.split("</td>")[0] for c in row.split("<td>")[2:]]
        assert cells == [f"{r:.3f}"] * 4 + [f"{js:.4f}", "—"], (run_id, cells)
    across = summarize_across_policies(analyses)
    s = across["pos_err.pearson"]
    assert f"{s['mean']:.3f} ± {s['std']:.3f} ({s['min']:.3f} to {s['max']:.3f})" in page
    assert "-0.200 ± 0.141 (-0.300 to -0.100)" in page
    assert "mean ± std (range), 2 policies" in page
    assert across["js.K_max"]["n"] == 0 and "<td>—</td>" in page
    bad = httpx.get(f"{live_app.url}/evaluation/compare?runs=x")
    assert bad.status_code == 200 and "summary-row" not in bad.text
