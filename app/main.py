"""App factory: `create_app(settings)` wires settings, DB, queue, routes, templates, static."""

from __future__ import annotations

from pathlib import Path

from fastapi import FastAPI
from fastapi.responses import FileResponse
from fastapi.staticfiles import StaticFiles
from fastapi.templating import Jinja2Templates

from app.routes import datasets, evals, health, jobs, pages, policies, teleop
from app.security import TokenMiddleware
from control.db import make_engine, make_session_factory
from control.queue import JobQueue
from control.settings import Settings
from control.vocab import OUTCOME_NAMES, OUTCOMES

FRONTEND = Path(__file__).resolve().parent.parent / "frontend"


def plotly_js_path() -> Path:
    """plotly.min.js shipped inside the plotly package (no CDN is reachable, none is used)."""
    import plotly

    return Path(plotly.__file__).resolve().parent / "package_data" / "plotly.min.js"


def create_app(settings: Settings | None = None) -> FastAPI:
    settings = settings or Settings()
    settings.ensure_dirs()
    engine = make_engine(settings.db_url)
    sessions = make_session_factory(engine)

    app = FastAPI(title="Constraint Lab", version="0.1.0", docs_url="/docs")
    app.state.settings = settings
    app.state.engine = engine
    app.state.sessions = sessions
    app.state.queue = JobQueue(sessions, settings.lease_seconds, settings.max_attempts)
    templates = Jinja2Templates(directory=str(FRONTEND / "templates"))
    templates.env.globals.update(OUTCOMES=OUTCOMES, OUTCOME_NAMES=OUTCOME_NAMES)
    app.state.templates = templates

    app.add_middleware(TokenMiddleware)
    app.mount("/static", StaticFiles(directory=str(FRONTEND / "static")), name="static")
    plotly_js = plotly_js_path()

    @app.get("/vendor/plotly.min.js", include_in_schema=False)
    def plotly_bundle() -> FileResponse:
        return FileResponse(plotly_js, media_type="text/javascript")

    for module in (health, jobs, datasets, policies, evals, teleop, pages):
        app.include_router(module.router)
    return app
