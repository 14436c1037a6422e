"""Teleop and replay sessions: worker jobs that serve a viser view; the pages embed it.

While a session runs, its job's `live` column holds `{"url", "status"}` and, for teleop,
`"clients"` (the worker writes it as soon as the server listens). The app never imports viser
or pybullet.
"""

from __future__ import annotations

from fastapi import APIRouter, HTTPException, Request
from fastapi.responses import HTMLResponse
from pydantic import BaseModel, Field

from app.deps import QueueDep, SessionDep
from app.schemas import JobPublic
from control.models import Episode, EvalTrial, Job

router = APIRouter(tags=["teleop"])
KINDS = ("teleop_session", "teleop_replay")


class SessionPublic(BaseModel):
    job: JobPublic
    url: str | None = Field(description="viser view, once the worker serves it")
    status: str = Field(description="the session's status line (with its viewer count)")


class ReplayCreate(BaseModel):
    """Exactly one of episode_id and trial_id."""

    episode_id: int | None = Field(default=None, ge=1)
    trial_id: int | None = Field(default=None, ge=1)


def session_public(job: Job) -> SessionPublic:
    live = job.live or {}
    url = live.get("url") if job.state == "running" else None
    status = live.get("status", "")
    if "clients" in live:
        status = f"{status} | clients {live['clients']}"
    return SessionPublic(job=JobPublic.model_validate(job), url=url, status=status)


@router.get("/api/teleop/sessions", response_model=list[SessionPublic])
def list_sessions(queue: QueueDep, kind: str = "teleop_session") -> list[SessionPublic]:
    """Queued and running sessions of `kind` (teleop_session or teleop_replay), newest first."""
    if kind not in KINDS:
        raise HTTPException(422, f"kind must be one of {KINDS}")
    jobs = [j for st in ("running", "queued") for j in queue.list(state=st, kind=kind)]
    return [session_public(j) for j in sorted(jobs, key=lambda j: -j.id)]


@router.get("/api/teleop/sessions/{job_id}", response_model=SessionPublic)
def get_session(job_id: int, session: SessionDep) -> SessionPublic:
    job = session.get(Job, job_id)
    if job is None or job.kind not in KINDS:
        raise HTTPException(404, f"teleop session {job_id} not found")
    return session_public(job)


@router.post("/api/teleop/replays", response_model=SessionPublic, status_code=201)
def open_replay(body: ReplayCreate, queue: QueueDep, session: SessionDep) -> SessionPublic:
    """Reuse a live replay job of this episode / trial, or enqueue one."""
    if (body.episode_id is None) == (body.trial_id is None):
        raise HTTPException(422, [{"loc": ["body"], "msg": "give exactly one of episode_id and "
                                   "trial_id", "type": "value_error"}])  # fmt: skip
    field, model = ("episode_id", Episode) if body.episode_id else ("trial_id", EvalTrial)
    value = getattr(body, field)
    if session.get(model, value) is None:
        detail = [{"loc": ["body", field], "msg": f"{field} not found", "type": "value_error"}]
        raise HTTPException(422, detail)
    for st in ("running", "queued"):
        for j in queue.list(state=st, kind="teleop_replay"):
            if j.params.get(field) == value and not j.cancel_requested:
                return session_public(j)
    return session_public(queue.enqueue("teleop_replay", {field: value}))


@router.get("/replay/episodes/{episode_id}", response_class=HTMLResponse, include_in_schema=False)
def replay_page(request: Request, episode_id: int, session: SessionDep) -> HTMLResponse:
    ep = session.get(Episode, episode_id)
    if ep is None:
        raise HTTPException(404, f"episode {episode_id} not found")
    return request.app.state.templates.TemplateResponse(
        request, "replay.html", {"ep": ep, "ds": ep.dataset, "trial": None, "page": "datasets"}
    )


@router.get("/replay/trials/{trial_id}", response_class=HTMLResponse, include_in_schema=False)
def trial_replay_page(request: Request, trial_id: int, session: SessionDep) -> HTMLResponse:
    trial = session.get(EvalTrial, trial_id)
    if trial is None:
        raise HTTPException(404, f"trial {trial_id} not found")
    return request.app.state.templates.TemplateResponse(
        request, "replay.html", {"trial": trial, "page": "evaluation"}
    )
