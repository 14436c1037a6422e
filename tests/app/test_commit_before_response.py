"""A write is in the database before its response starts: a client that follows a 201 (the
Studies form opens the new study's page at once) must never read the database before the
write. Checked from a second connection at the instant the response's first message goes out."""

from __future__ import annotations

from collections.abc import Callable

import httpx
from sqlalchemy import func, select

from app.main import create_app
from control.db import make_engine, make_session_factory, session_scope
from control.models import Job, Study
from tests.conftest import ThreadedServer

STUDY = {
    "name": "commit-order", "sizes": [2], "levels": [{"name": "L0", "eta": 0.0}],
    "train": {"preset": "smoke"}, "evaluation": {"n_trials": 1}, "analysis": False,
}  # fmt: skip


class AtResponseStart:
    """ASGI middleware: when a response to (method, path) starts, run `probe` and keep what it
    returns (from another connection, as the next request's handler would see the DB)."""

    def __init__(self, app, method: str, path: str, probe: Callable[[], object]) -> None:  # noqa: ANN001
        self.app, self.method, self.path, self.probe = app, method, path, probe
        self.seen: list[object] = []

    async def __call__(self, scope, receive, send) -> None:  # noqa: ANN001
        watched = scope["type"] == "http" and (scope["method"], scope["path"]) == (
            self.method, self.path)  # fmt: skip

        async def spy(message) -> None:  # noqa: ANN001
            if watched and message["type"] == "http.response.start":
                self.seen.append(self.probe())
            await send(message)

        await self.app(scope, receive, spy)


def _counter(settings, model) -> Callable[[], int]:  # noqa: ANN001
    sessions = make_session_factory(make_engine(settings.db_url))

    def count() -> int:
        with session_scope(sessions) as s:
            return s.scalar(select(func.count()).select_from(model))

    return count


def test_a_submitted_study_and_its_jobs_are_committed_when_the_201_starts(settings) -> None:
    studies, jobs = _counter(settings, Study), _counter(settings, Job)
    app = AtResponseStart(create_app(settings), "POST", "/api/studies",
                          lambda: (studies(), jobs()))  # fmt: skip
    with ThreadedServer(app) as server:
        r = httpx.post(f"{server.url}/api/studies", json=STUDY, timeout=30)
        assert r.status_code == 201, r.text
        created = r.json()["created_jobs"]
        page = httpx.get(f"{server.url}/studies/{r.json()['id']}", timeout=30)
    assert created > 0
    assert app.seen == [(1, created)]
    assert page.status_code == 200 and 'data-cell="2/L0/s0"' in page.text


def test_a_cancel_is_committed_when_its_response_starts(settings) -> None:
    sessions = make_session_factory(make_engine(settings.db_url))

    def cancelled() -> bool:
        with session_scope(sessions) as s:
            return bool(s.scalar(select(Study.cancel_requested)))

    app = AtResponseStart(create_app(settings), "POST", "/api/studies/1/cancel", cancelled)
    with ThreadedServer(app) as server:
        assert httpx.post(f"{server.url}/api/studies", json=STUDY, timeout=30).status_code == 201
        r = httpx.post(f"{server.url}/api/studies/1/cancel", timeout=30)
    assert r.status_code == 200, r.text
    assert app.seen == [True]
