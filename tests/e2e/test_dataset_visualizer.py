"""The dataset page as a visualizer, in Chromium: camera frames on a scrubber synced to a time
cursor on every small-multiple plot (one per arm, constraint error, curvature), titles by the
episode's index, outcome counts with overrides, Table I commanded and measured, and sentences
instead of blank plots for an empty dataset, a state-only one and a missing series."""

from __future__ import annotations

import httpx
import pytest

from control.datasets import dataset_stats
from control.db import make_engine, make_session_factory, session_scope
from control.models import Dataset
from tests.data.test_lerobot_jobs import add_dataset
from tests.data.test_lerobot_v3 import CAMS
from tests.e2e.conftest import screenshot
from worker.data import artifacts
from worker.data.stats import episode_summary, episode_transport_error
from worker.data.store import EpisodeStore

pytestmark = pytest.mark.e2e
PANELS = ("plot-arm-left", "plot-arm-right", "plot-error", "plot-curvature")
HZ = 10.0


def _with_summaries(settings, ds_id: int, name: str) -> list[dict]:
    """What the worker writes beside an episode (summary.json) and on the row (Table I)."""
    store = EpisodeStore.open(settings.data_dir / f"datasets/{name}/store.zarr")
    errors, summaries = [], []
    for i in range(store.n_episodes):
        data, attrs = store.episode(i), store.episode_attrs(i)
        summaries.append(episode_summary(data, attrs, HZ))
        artifacts.save_summary(store.path, i, summaries[-1])
        errors.append(episode_transport_error(data))
    engine = make_engine(settings.db_url)
    with session_scope(make_session_factory(engine)) as s:
        ds = s.get(Dataset, ds_id)
        lengths = [e.length for e in ds.episodes]
        ds.stats = dataset_stats(lengths, ["I"] * len(lengths), errors).model_dump(mode="json")
        ds.episodes[1].tags = ["push"]
    engine.dispose()
    return summaries


def _cursor(page, plot_id: str) -> dict:
    """The time cursor of one plot: its x in the layout, and where it is drawn against where
    the plot's own time axis puts that x (pixels from the plot's left edge)."""
    return page.evaluate(
        """(id) => {
          const div = document.getElementById(id);
          const shapes = div.layout.shapes, cur = shapes[shapes.length - 1];
          const paths = div.querySelectorAll('.layer-above .shapelayer path');
          const box = paths[paths.length - 1].getBoundingClientRect();
          const ax = div._fullLayout.xaxis;
          return { x: cur.x0, name: cur.name, drawn: box.left + box.width / 2
                   - div.getBoundingClientRect().left, want: ax._offset + ax.l2p(cur.x0) };
        }""",
        plot_id,
    )


def _layout_boxes(page, plot_id: str) -> dict:
    """Screen boxes of a plot's legend, axis titles and y tick labels."""
    return page.evaluate(
        """(id) => {
          const div = document.getElementById(id);
          const box = (el) => { const r = el.getBoundingClientRect();
            return [r.left, r.top, r.right, r.bottom]; };
          return { legend: [...div.querySelectorAll('.legend')].map(box),
                   titles: [...div.querySelectorAll('.xtitle, .ytitle, .y2title')].map(box),
                   yticks: [...div.querySelectorAll('.yaxislayer-above .ytick text')].map(box) };
        }""",
        plot_id,
    )


def _error_traces(page) -> list[dict]:
    """Name, dash style and y values of the constraint-error plot's traces, as drawn."""
    return page.evaluate(
        "() => document.getElementById('plot-error').data.map(t =>"
        " ({ name: t.name, dash: t.line.dash, y: t.y }))"
    )


def _overlap(a: list[float], b: list[float]) -> bool:
    return a[0] < b[2] and b[0] < a[2] and a[1] < b[3] and b[1] < a[3]


def _frame_src(page) -> str:
    return page.locator("#frames img.frame[data-camera='cam_front']").get_attribute("src")


def _frames_loaded(page) -> None:
    page.wait_for_function(
        "() => [...document.querySelectorAll('#frames img.frame')].every("
        "i => i.complete && i.naturalWidth === 40 && i.naturalHeight === 32)",
        timeout=10_000,
    )


def test_scrubber_moves_frames_and_every_cursor(settings, live_app, browser_page):
    ds_id = add_dataset(settings, "viz-cams", CAMS, include=(True, True))
    summaries = _with_summaries(settings, ds_id, "viz-cams")
    eps = httpx.get(f"{live_app.url}/api/datasets/{ds_id}/episodes", timeout=10).json()
    r = httpx.patch(f"{live_app.url}/api/episodes/{eps[1]['id']}", json={"outcome_manual": "IV"})
    assert r.status_code == 200
    page = browser_page
    page.goto(f"{live_app.url}/datasets/{ds_id}")
    page.wait_for_selector(f"#visualizer[data-episode-id='{eps[0]['id']}']", timeout=30_000)
    # the title is the index the table shows, not the database id
    assert page.locator("#episode-title").inner_text() == "Episode 0"
    assert page.locator("#episodes-table tr.selected td").first.inner_text() == "0"
    # small multiples: 7 joints per arm, position and orientation error, curvature on a log axis
    for pid, n in zip(PANELS, (7, 7, 4, 1), strict=True):
        assert page.locator(f"#{pid} .scatterlayer .trace").count() == n, pid
    # constraint error: measured solid, commanded dashed, each the summary's own series
    traces = _error_traces(page)
    s0 = summaries[0]
    assert [(t["name"], t["dash"]) for t in traces] == [
        ("measured pos", "solid"),
        ("measured rot", "solid"),
        ("cmd pos", "dash"),
        ("cmd rot", "dash"),
    ]
    assert [t["y"] for t in traces] == [
        s0["measured_pos_err_cm"],
        s0["measured_rot_err_deg"],
        s0["pos_err_cm"],
        s0["rot_err_deg"],
    ]
    assert page.locator(".series-missing[data-for='plot-error']").is_hidden()
    legend = page.evaluate(
        "() => [...document.querySelectorAll('#plot-arm-left .legendtext')].map(t => t.textContent)"
    )
    assert legend == [f"q{j}" for j in range(1, 8)]
    assert page.evaluate("() => document.getElementById('plot-curvature').layout.yaxis.type") == (
        "log"
    )
    # legends never cover an axis title; the log axis' labels do not collide
    for pid in PANELS:
        boxes = _layout_boxes(page, pid)
        assert len(boxes["titles"]) >= 2, pid
        assert not any(_overlap(g, t) for g in boxes["legend"] for t in boxes["titles"]), pid
    ticks = _layout_boxes(page, "plot-curvature")["yticks"]
    assert len(ticks) >= 2
    assert not any(_overlap(a, b) for i, a in enumerate(ticks) for b in ticks[i + 1 :])
    assert page.locator("#frames img.frame").count() == 2
    _frames_loaded(page)
    assert _frame_src(page).endswith("/frames/cam_front/0.png")
    n = len(summaries[0]["t"])
    assert page.get_attribute("#scrubber", "max") == str(n - 1)

    before = {pid: _cursor(page, pid) for pid in PANELS}
    for k in (12, 30):
        page.evaluate(
            "(k) => { const s = document.getElementById('scrubber'); s.value = k;"
            " s.dispatchEvent(new Event('input')); }",
            k,
        )
        assert _frame_src(page).endswith(f"/frames/cam_front/{k}.png")
        _frames_loaded(page)
        want = f"t = {k / HZ:.2f} s · frame {k} / {n - 1}"
        assert page.locator("#scrub-time").inner_text() == want
        for pid in PANELS:
            cur = _cursor(page, pid)
            assert cur["name"] == "cursor" and cur["x"] == pytest.approx(summaries[0]["t"][k])
            assert cur["drawn"] == pytest.approx(cur["want"], abs=2), pid
            assert cur["drawn"] > before[pid]["drawn"] + 10, pid
            before[pid] = cur
    # the keyboard steps one frame
    page.focus("#scrubber")
    page.keyboard.press("ArrowRight")
    assert _frame_src(page).endswith("/frames/cam_front/31.png")
    assert _cursor(page, "plot-error")["x"] == pytest.approx(summaries[0]["t"][31])
    # play advances frames and cursors by itself and stops at the last frame
    page.click("#play")
    assert page.locator("#play").inner_text() == "❚❚ pause"
    page.wait_for_function(
        "() => document.getElementById('play').textContent === '▶ play'", timeout=30_000
    )
    assert page.input_value("#scrubber") == str(n - 1)
    assert _frame_src(page).endswith(f"/frames/cam_front/{n - 1}.png")
    assert _cursor(page, "plot-arm-right")["x"] == pytest.approx(summaries[0]["t"][n - 1])
    # played again from the end it restarts at the first frame; pause stops it
    page.click("#play")
    page.click("#play")
    assert page.locator("#play").inner_text() == "▶ play"
    k = int(page.input_value("#scrubber"))
    assert k < n - 1 and _frame_src(page).endswith(f"/frames/cam_front/{k}.png")
    assert _cursor(page, "plot-curvature")["x"] == pytest.approx(summaries[0]["t"][k])

    # clicking a plot seeks to the sample under the pointer
    page.locator("#plot-error").scroll_into_view_if_needed()
    box = page.evaluate(
        """() => { const div = document.getElementById('plot-error');
          const r = div.getBoundingClientRect();
          const ax = div._fullLayout.xaxis, ya = div._fullLayout.yaxis;
          return { x: r.left + ax._offset + ax.l2p(2.0), y: r.top + ya._offset + ya._length / 2 };
        }"""
    )
    page.mouse.move(box["x"], box["y"])
    page.mouse.click(box["x"], box["y"])
    page.wait_for_function("() => document.getElementById('scrubber').value === '20'")
    assert _frame_src(page).endswith("/frames/cam_front/20.png")
    assert _cursor(page, "plot-arm-left")["x"] == pytest.approx(2.0)
    # zooming one plot's time axis zooms all of them
    page.evaluate("() => Plotly.relayout('plot-arm-left', {'xaxis.range': [1, 2]})")
    page.wait_for_function(
        "() => ['plot-arm-right', 'plot-error', 'plot-curvature'].every(id =>"
        " JSON.stringify(document.getElementById(id).layout.xaxis.range) === '[1,2]')"
    )

    # Table I: commanded and measured errors; counts follow the override (episode 1: IV)
    stats = httpx.get(f"{live_app.url}/api/datasets/{ds_id}", timeout=10).json()["stats"]
    m = stats["measured_transport_pos_err_cm_mean"]
    assert m is not None
    assert page.locator("#measured-pos").inner_text().startswith(f"{m:.3f} ±")
    assert page.locator("#outcome-counts").inner_text() == "1/0/0/1"
    assert page.locator("#outcome-overrides").inner_text() == "(1 overridden)"
    # the subset form's default N is valid for two episodes; "push" is explained
    assert page.input_value("#sub-n") == "2" and page.input_value("#sub-name") == "viz-cams-first2"
    assert "pushed it into place" in page.locator("#push-legend").inner_text()
    assert "pushed it" in page.locator(".lbl-tags").nth(1).get_attribute("title")
    screenshot(page, "dataset_visualizer")

    # the second episode: its index in the title, its own frames from frame 0
    row = page.locator("#episodes-table tr[data-episode-id]").nth(1)
    row.locator(".show-plot").click()
    page.wait_for_selector(f"#visualizer[data-episode-id='{eps[1]['id']}']", timeout=10_000)
    assert page.locator("#episode-title").inner_text() == "Episode 1"
    assert f"/episodes/{eps[1]['id']}/frames/cam_front/0.png" in _frame_src(page)
    assert page.get_attribute("#scrubber", "max") == str(len(summaries[1]["t"]) - 1)
    # relabelling on the page recounts
    row.locator(".lbl-outcome").select_option("")
    row.locator(".lbl-save").click()
    page.wait_for_selector("#notice.info")
    assert page.locator("#notice").inner_text() == "Episode 1 saved"
    assert page.locator("#outcome-counts").inner_text() == "2/0/0/0"


def test_empty_and_state_only_datasets_say_so(settings, live_app, browser_page):
    warning = "0 episodes kept of 2 source episodes: 2 dropped after 3 tries each"
    engine = make_engine(settings.db_url)
    with session_scope(make_session_factory(engine)) as s:
        stats = {"perturbation": {"warning": warning}}
        empty = Dataset(name="viz-empty", kind="perturbed", stats=stats)
        s.add(empty)
        s.flush()
        empty_id = empty.id
    engine.dispose()
    page = browser_page
    page.goto(f"{live_app.url}/datasets/{empty_id}")
    assert page.locator("#no-episodes").inner_text() == f"This dataset has no episodes: {warning}."
    assert page.locator("#visualizer .js-plotly-plot").count() == 0
    assert page.locator("#sub-submit").is_disabled()

    # state-only, and no summary written: words where the frames and each plot would be
    state_id = add_dataset(settings, "viz-state", (), include=(True,))
    page.goto(f"{live_app.url}/datasets/{state_id}")
    page.wait_for_selector("#no-frames:not([hidden])", timeout=10_000)
    assert "records no camera images" in page.locator("#no-frames").inner_text()
    assert page.locator("#frames img").count() == 0
    note = page.locator("#no-plots")
    note.wait_for(timeout=10_000)
    assert note.inner_text() == (
        "No plots for episode 0: no plot summary was written for it"
        " (the worker writes one when it records an episode)."
    )
    assert page.locator("#episode-plot").is_hidden()
    screenshot(page, "dataset_visualizer_state_only")


def test_an_episode_without_transport_or_curvature_says_which(settings, live_app, browser_page):
    ds_id = add_dataset(settings, "viz-partial", CAMS, include=(True,))
    store = EpisodeStore.open(settings.data_dir / "datasets/viz-partial/store.zarr")
    summary = episode_summary(store.episode(0), store.episode_attrs(0), HZ)
    summary.update(lock_intervals=[], K=None)
    artifacts.save_summary(store.path, 0, summary)
    page = browser_page
    page.goto(f"{live_app.url}/datasets/{ds_id}")
    page.wait_for_selector("#plot-arm-right .main-svg", timeout=30_000)
    assert (
        page.locator(".series-missing[data-for='plot-error']")
        .inner_text()
        .startswith("No transport in episode 0")
    )
    assert (
        page.locator(".series-missing[data-for='plot-curvature']")
        .inner_text()
        .startswith("Episode 0 has no curvature")
    )
    assert page.locator(".series-missing[data-for='plot-arm-left']").is_hidden()


def test_an_old_summary_shows_the_commanded_error_and_says_why(settings, live_app, browser_page):
    ds_id = add_dataset(settings, "viz-old", CAMS, include=(True,))
    store = EpisodeStore.open(settings.data_dir / "datasets/viz-old/store.zarr")
    summary = episode_summary(store.episode(0), store.episode_attrs(0), HZ)
    del summary["measured_pos_err_cm"], summary["measured_rot_err_deg"]
    artifacts.save_summary(store.path, 0, summary)
    page = browser_page
    page.goto(f"{live_app.url}/datasets/{ds_id}")
    page.wait_for_selector("#plot-error .main-svg", timeout=30_000)
    assert page.locator("#plot-error .scatterlayer .trace").count() == 2
    traces = _error_traces(page)
    assert [(t["name"], t["dash"]) for t in traces] == [
        ("cmd pos", "dash"),
        ("cmd rot", "dash"),
    ]
    assert traces[0]["y"] == summary["pos_err_cm"]
    note = page.locator(".series-missing[data-for='plot-error']")
    assert note.inner_text().startswith(
        "Episode 0's summary was written before the measured error was added to it"
    )
