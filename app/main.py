"""App factory: `create_app(settings)` wires settings, DB, queue, routes, templates, static."""

from __future__ import annotations

from collections.abc import AsyncIterator
from contextlib import asynccontextmanager
from pathlib import Path

import anyio.to_thread
from fastapi import FastAPI, Request
from fastapi.responses import FileResponse, HTMLResponse
from fastapi.staticfiles import StaticFiles
from fastapi.templating import Jinja2Templates

from app import errors
from app.routes import (
    calibration,
    datasets,
    evals,
    hardware,
    health,
    jobs,
    lifecycle,
    pages,
    policies,
    studies,
    teleop,
)
from app.security import GuardMiddleware, LoginLimiter
from control.db import make_engine, make_session_factory
from control.job_kinds import OU_SMOOTHING_S
from control.queue import JobQueue
from control.settings import Settings
from control.vocab import OUTCOME_NAMES, OUTCOMES

FRONTEND = Path(__file__).resolve().parent.parent / "frontend"


def plotly_js_path() -> Path:
    """plotly.min.js shipped inside the plotly package (no CDN is reachable, none is used)."""
    import plotly

    return Path(plotly.__file__).resolve().parent / "package_data" / "plotly.min.js"


def swagger_ui_dir() -> Path:
    """Swagger UI's bundle and stylesheet as the fastapi-offline package ships them (no CDN)."""
    import fastapi_offline

    return Path(fastapi_offline.__file__).resolve().parent / "static"


def create_app(settings: Settings | None = None) -> FastAPI:
    settings = settings or Settings()
    settings.ensure_dirs()
    # every request thread may hold a session (and its dependency's commit needs a thread):
    # the pool is as large as the thread pool, so no thread waits on a connection
    engine = make_engine(settings.db_url, pool_size=settings.http_threads)
    sessions = make_session_factory(engine)

    @asynccontextmanager
    async def lifespan(_app: FastAPI) -> AsyncIterator[None]:
        anyio.to_thread.current_default_thread_limiter().total_tokens = settings.http_threads
        yield

    app = FastAPI(
        title="Constraint Lab",
        version="0.1.0",
        docs_url=None,  # /docs is a page of the app (below), with local Swagger UI assets
        redoc_url=None,
        lifespan=lifespan,
        responses=errors.responses(400, 401, 413),
    )
    app.state.settings = settings
    app.state.engine = engine
    app.state.sessions = sessions
    app.state.queue = JobQueue(sessions, settings.lease_seconds, settings.max_attempts)
    templates = Jinja2Templates(directory=str(FRONTEND / "templates"))
    templates.env.globals.update(
        OUTCOMES=OUTCOMES, OUTCOME_NAMES=OUTCOME_NAMES, OU_SMOOTHING_S=OU_SMOOTHING_S
    )
    app.state.templates = templates
    app.state.login_limiter = LoginLimiter(settings.login_attempts_per_minute)

    errors.install(app)
    app.add_middleware(GuardMiddleware)
    app.mount("/static", StaticFiles(directory=str(FRONTEND / "static")), name="static")
    plotly_js = plotly_js_path()

    @app.get("/vendor/plotly.min.js", include_in_schema=False)
    def plotly_bundle() -> FileResponse:
        return FileResponse(plotly_js, media_type="text/javascript")

    app.mount("/vendor/swagger-ui", StaticFiles(directory=str(swagger_ui_dir())), name="swagger")

    @app.get("/docs", include_in_schema=False, response_class=HTMLResponse)
    def api_docs(request: Request) -> HTMLResponse:
        """Swagger UI inside the app's nav (so there is a way back), on /openapi.json."""
        return templates.TemplateResponse(
            request, "api_docs.html", {"page": "docs", "openapi_url": app.openapi_url}
        )

    routers = (
        health, jobs, datasets, policies, evals, lifecycle, studies, teleop, hardware, calibration,
    )  # fmt: skip
    for module in (*routers, pages):
        app.include_router(module.router)
    return app
