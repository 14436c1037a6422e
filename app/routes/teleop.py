"""Teleop and replay sessions: worker jobs that serve a viser view; the pages embed it.

While a session runs, its job's `live` column holds `{"url", "status"}` and, for teleop,
`"clients"` (the worker writes it as soon as the server listens). The app never imports viser
or pybullet.
"""

from __future__ import annotations

from typing import Literal

from fastapi import APIRouter, Request
from fastapi.responses import HTMLResponse
from pydantic import BaseModel, Field

from app.deps import QueueDep, SessionDep
from app.errors import problem, responses
from app.schemas import JobPublic, PathId, RowId, StrictBody, job_public
from app.security import authenticated
from control.models import Episode, EvalTrial, Job

router = APIRouter(tags=["teleop"])
KINDS = ("teleop_session", "teleop_replay")
SessionKind = Literal["teleop_session", "teleop_replay"]


class SessionPublic(BaseModel):
    job: JobPublic
    url: str | None = Field(description="viser view, once the worker serves it")
    status: str = Field(description="the session's status line (with its viewer count)")


class ReplayCreate(StrictBody):
    """Exactly one of episode_id, trial_id and session_job_id (a hardware session: its LCM
    log)."""

    episode_id: RowId | None = None
    trial_id: RowId | None = None
    session_job_id: RowId | None = None


def session_public(job: Job, full: bool) -> SessionPublic:
    live = job.live or {}
    url = live.get("url") if job.state == "running" else None
    status = live.get("status", "")
    if "clients" in live:
        status = f"{status} | clients {live['clients']}"
    return SessionPublic(job=job_public(job, full), url=url, status=status)


@router.get("/api/teleop/sessions", response_model=list[SessionPublic])
def list_sessions(
    request: Request, queue: QueueDep, kind: SessionKind = "teleop_session"
) -> list[SessionPublic]:
    """Queued and running sessions of `kind`, newest first."""
    jobs = [j for st in ("running", "queued") for j in queue.list(state=st, kind=kind)]
    full = authenticated(request)
    return [session_public(j, full) for j in sorted(jobs, key=lambda j: -j.id)]


@router.get("/api/teleop/sessions/{job_id}", response_model=SessionPublic, responses=responses(404))
def get_session(request: Request, job_id: PathId, session: SessionDep) -> SessionPublic:
    job = session.get(Job, job_id)
    if job is None or job.kind not in KINDS:
        raise problem(404, f"teleop session {job_id} not found", ["path", "job_id"])
    return session_public(job, authenticated(request))


@router.post("/api/teleop/replays", response_model=SessionPublic, status_code=201)
def open_replay(
    request: Request, body: ReplayCreate, queue: QueueDep, session: SessionDep
) -> SessionPublic:
    """Reuse a live replay job of this episode / trial, or enqueue one."""
    given = [f for f in ("episode_id", "trial_id", "session_job_id") if getattr(body, f)]
    if len(given) != 1:
        raise problem(422, "give exactly one of episode_id, trial_id and session_job_id",
                      ["body"])  # fmt: skip
    field = given[0]
    model = {"episode_id": Episode, "trial_id": EvalTrial, "session_job_id": Job}[field]
    value = getattr(body, field)
    row = session.get(model, value)
    if row is None or (field == "session_job_id" and row.kind != "hardware_session"):
        raise problem(422, f"{field} not found", ["body", field])
    full = authenticated(request)
    for st in ("running", "queued"):
        for j in queue.list(state=st, kind="teleop_replay"):
            if j.params.get(field) == value and not j.cancel_requested:
                return session_public(j, full)
    return session_public(queue.enqueue("teleop_replay", {field: value}), full)


@router.get("/replay/episodes/{episode_id}", response_class=HTMLResponse, include_in_schema=False)
def replay_page(request: Request, episode_id: PathId, session: SessionDep) -> HTMLResponse:
    ep = session.get(Episode, episode_id)
    if ep is None:
        raise problem(404, f"episode {episode_id} not found", ["path", "episode_id"])
    return request.app.state.templates.TemplateResponse(
        request, "replay.html", {"ep": ep, "ds": ep.dataset, "trial": None, "page": "datasets"}
    )


@router.get("/replay/trials/{trial_id}", response_class=HTMLResponse, include_in_schema=False)
def trial_replay_page(request: Request, trial_id: PathId, session: SessionDep) -> HTMLResponse:
    """The trial page: its replay and, for a hardware run, the hand label form."""
    trial = session.get(EvalTrial, trial_id)
    if trial is None:
        raise problem(404, f"trial {trial_id} not found", ["path", "trial_id"])
    by_hand = bool((trial.run.params or {}).get("labelled_by_hand"))
    return request.app.state.templates.TemplateResponse(
        request, "replay.html", {"trial": trial, "by_hand": by_hand, "page": "evaluation"}
    )


@router.get("/replay/sessions/{job_id}", response_class=HTMLResponse, include_in_schema=False)
def session_replay_page(request: Request, job_id: PathId, session: SessionDep) -> HTMLResponse:
    """A hardware session's LCM log in the viewer (the arms as measured)."""
    job = session.get(Job, job_id)
    if job is None or job.kind != "hardware_session":
        raise problem(404, f"hardware session {job_id} not found", ["path", "job_id"])
    return request.app.state.templates.TemplateResponse(
        request, "replay.html", {"trial": None, "session_job": job, "page": "hardware"}
    )
