"""From the dataset page a user exports the dataset as LeRobot v3 (a zip link appears and holds
a valid layout), plays one episode's cameras as an MP4, and imports the export back from the
Datasets page; a state-only dataset says why it has no video."""

from __future__ import annotations

import io
import zipfile

import pytest

from control.settings import Settings
from tests.data.test_lerobot_jobs import add_dataset
from tests.data.test_lerobot_v3 import CAMS
from tests.e2e.conftest import screenshot
from worker.data.lerobot_check import validate_layout

pytestmark = pytest.mark.e2e


def test_export_download_video_and_import_back(system, browser_page, tmp_path):
    settings = Settings(data_dir=system.data_dir)
    ds_id = add_dataset(settings, "cam-demos", CAMS, include=(True, True))
    page = browser_page
    page.goto(f"{system.url}/datasets/{ds_id}")
    page.click("#lerobot-submit")
    link = page.locator("#export-list a.export-download").first
    link.wait_for(timeout=180_000)
    assert "LeRobot v3, 2 episodes" in page.locator("#export-list li").first.inner_text()
    href = link.get_attribute("href")
    assert href.endswith("/artifact?download=true")
    resp = page.request.get(f"{system.url}{href}")
    assert resp.status == 200 and resp.headers["content-type"] == "application/zip"
    with zipfile.ZipFile(io.BytesIO(resp.body())) as z:
        z.extractall(tmp_path / "unzipped")
    (root,) = list((tmp_path / "unzipped").iterdir())
    assert validate_layout(root) == []

    # one episode's cameras as a video the page plays
    page.locator("#episodes-table tr[data-episode-id] .export-mp4").nth(1).click()
    page.wait_for_selector("#episode-video:not([hidden])", timeout=120_000)
    assert "Episode 1: cam_front, cam_side" in page.locator("#episode-video-title").inner_text()
    page.wait_for_function(
        "() => { const v = document.getElementById('episode-video-player');"
        " return v.readyState >= 1 && v.videoWidth === 80 && v.duration > 0; }",
        timeout=30_000,
    )
    screenshot(page, "dataset_export")
    # the export lists itself after a reload too
    page.reload()
    page.locator("#export-list a.export-download").first.wait_for(timeout=10_000)
    job_id = int(href.split("/")[3])
    # the Jobs page links what each job produced, says when and how long, folds the JSON
    page.goto(f"{system.url}/jobs")
    row = page.locator(f"#jobs-table tr[data-job-id='{job_id}']")
    row.wait_for(timeout=10_000)
    links = row.locator(".job-produced a")
    assert links.first.inner_text() == "download cam-demos-lerobot-v3.zip"
    assert links.first.get_attribute("href") == href
    assert row.locator(f".job-produced a[href='/datasets/{ds_id}']").count() == 1
    assert row.locator(".job-created").inner_text() != ""
    assert row.locator(".job-duration").inner_text().endswith(" s")
    assert not row.locator(".job-details").evaluate("d => d.open")
    assert page.evaluate("() => document.documentElement.scrollWidth <= window.innerWidth + 1")
    # and the export imports back from the Datasets page
    artifact = page.request.get(f"{system.url}/api/jobs/{job_id}").json()["result"]["artifact"]
    page.goto(f"{system.url}/datasets")
    page.fill("#imp-source", artifact)
    page.fill("#imp-name", "cam-demos-back")
    page.click("#imp-submit")
    page.wait_for_selector("#datasets-table a:has-text('cam-demos-back')", timeout=180_000)
    row = page.locator(
        "#datasets-table tr[data-dataset-id]", has=page.locator("a:has-text('cam-demos-back')")
    )
    assert row.locator(".n-episodes").inner_text() == "2"
    assert row.locator("td").nth(2).inner_text() == "imported"
    assert row.locator(".world-label").inner_text() == "firm-16N (16 N, 2 cams 40px)"


def test_state_only_dataset_explains_why_there_is_no_video(system, browser_page):
    ds_id = add_dataset(Settings(data_dir=system.data_dir), "states", (), include=(True,))
    page = browser_page
    page.goto(f"{system.url}/datasets/{ds_id}")
    note = page.locator("#no-video-note")
    assert "records no camera images" in note.inner_text()
    assert page.locator(".export-mp4").count() == 0
    assert page.locator("#lerobot-codec").count() == 0  # no camera, no codec to choose
