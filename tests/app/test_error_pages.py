"""A browser following a stale link (a deleted study, a mistyped id) gets the error inside the
app's frame, with the navigation and a way back; the API and other clients keep the JSON body."""

from __future__ import annotations

import httpx

HTML = {"accept": "text/html,application/xhtml+xml,*/*;q=0.8"}  # what Chromium sends


def test_a_missing_page_is_a_page_for_a_browser_and_json_for_everyone_else(live_app) -> None:
    url = live_app.url
    page = httpx.get(f"{url}/studies/99", headers=HTML, timeout=30)
    assert page.status_code == 404
    assert page.headers["content-type"].startswith("text/html")
    assert "study 99 not found" in page.text
    assert 'href="/"' in page.text and 'data-nav="studies"' in page.text  # the app's frame

    plain = httpx.get(f"{url}/studies/99", timeout=30)  # no text/html in Accept
    assert plain.status_code == 404 and plain.json()["detail"][0]["msg"] == "study 99 not found"
    api = httpx.get(f"{url}/api/studies/99", headers=HTML, timeout=30)
    assert api.status_code == 404 and api.headers["content-type"] == "application/json"
    asset = httpx.get(f"{url}/static/js/nope.js", headers=HTML, timeout=30)
    assert asset.status_code == 404 and asset.headers["content-type"] == "application/json"

    unknown = httpx.get(f"{url}/no-such-page", headers=HTML, timeout=30)
    assert unknown.status_code == 404 and unknown.headers["content-type"].startswith("text/html")
    bad_id = httpx.get(f"{url}/datasets/0", headers=HTML, timeout=30)  # refused by the path type
    assert bad_id.status_code == 422 and bad_id.headers["content-type"].startswith("text/html")
    assert "greater than or equal to 1" in bad_id.text
    assert httpx.get(f"{url}/datasets/0", timeout=30).json()["detail"][0]["loc"][0] == "path"
