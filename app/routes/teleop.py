"""Teleop and replay sessions: worker jobs that serve a viser view; the pages embed it.

While a session runs, its job's `live` column holds `{"url", "status"}` and, for teleop,
`"clients"` (the worker writes it as soon as the server listens); a replay adds `"step"` and
`"t"`, the time on its slider, which the API shows as the session's `t`. A queued one says why it
waits ("waiting for a session slot: 1 of 2 in use"). The app never imports viser or pybullet.

The teleop and replay pages keep their session alive: `POST .../heartbeat` every few seconds
and, on `pagehide`, a beacon to `POST .../close`; both go to `JobQueue.page_seen`, and the
worker ends a session whose page went away (worker/jobs/teleop.py, `heartbeat_timeout_s`).
The Hardware page beats to the same two routes for its `hardware_session` job.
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
from control.queue import JobNotFound

router = APIRouter(tags=["teleop"])
KINDS = ("teleop_session", "teleop_replay")
SessionKind = Literal["teleop_session", "teleop_replay"]
PAGE_KINDS = (*KINDS, "hardware_session")  # the sessions whose page beats (heartbeat, close)


class SessionPublic(BaseModel):
    job: JobPublic
    url: str | None = Field(description="viser view, once the worker serves it")
    status: str = Field(description="the session's status line (with its viewer count)")
    t: float | None = Field(
        default=None, description="a running replay's current time (s) on its step slider, "
        "published a few times a second; the replay page's plots put their cursor there",
    )  # fmt: skip


class ReplayCreate(StrictBody):
    """Exactly one of episode_id, trial_id and session_job_id (a hardware session: its LCM
    log)."""

    episode_id: RowId | None = None
    trial_id: RowId | None = None
    session_job_id: RowId | None = None


def session_public(job: Job, full: bool, waiting: str | None = None) -> SessionPublic:
    """`waiting` (JobQueue.waiting) is the status of a queued session."""
    live = job.live or {}
    url = live.get("url") if job.state == "running" else None
    status = live.get("status", "")
    if "clients" in live:
        status = f"{status} | clients {live['clients']}"
    if job.state == "queued" and waiting:
        status = waiting
    t = live.get("t") if job.state == "running" else None
    return SessionPublic(job=job_public(job, full, waiting), url=url, status=status, t=t)


def with_waiting(request: Request, queue: QueueDep, jobs: list[Job]) -> list[SessionPublic]:
    """Sessions as the API shows them, a queued one with the reason it waits."""
    why = queue.waiting(jobs, getattr(request.app.state, "session_slots", None))
    full = authenticated(request)
    return [session_public(j, full, why.get(j.id)) for j in jobs]


@router.get("/api/teleop/sessions", response_model=list[SessionPublic])
def list_sessions(
    request: Request, queue: QueueDep, kind: SessionKind = "teleop_session"
) -> list[SessionPublic]:
    """Queued and running sessions of `kind`, newest first."""
    jobs = [j for st in ("running", "queued") for j in queue.list(state=st, kind=kind)]
    return with_waiting(request, queue, sorted(jobs, key=lambda j: -j.id))


def session_job(queue: QueueDep, job_id: int, kinds: tuple[str, ...] = KINDS) -> Job:
    """The job `job_id` if it is of one of `kinds` (teleop or replay); 404 for any other."""
    try:
        job = queue.get(job_id)
    except JobNotFound:
        job = None
    if job is None or job.kind not in kinds:
        raise problem(404, f"teleop session {job_id} not found", ["path", "job_id"])
    return job


@router.get("/api/teleop/sessions/{job_id}", response_model=SessionPublic, responses=responses(404))
def get_session(request: Request, job_id: PathId, queue: QueueDep) -> SessionPublic:
    return with_waiting(request, queue, [session_job(queue, job_id)])[0]


@router.post(
    "/api/teleop/sessions/{job_id}/heartbeat", response_model=SessionPublic,
    responses=responses(404),
)  # fmt: skip
def session_heartbeat(request: Request, job_id: PathId, queue: QueueDep) -> SessionPublic:
    """The session's page is still open: the worker ends a session whose page sent none for
    its `heartbeat_timeout_s` (and has no viser client). A finished job is shown as it is."""
    session_job(queue, job_id, PAGE_KINDS)
    return with_waiting(request, queue, [queue.page_seen(job_id)])[0]


@router.post(
    "/api/teleop/sessions/{job_id}/close", response_model=SessionPublic, responses=responses(404)
)
def session_close(request: Request, job_id: PathId, queue: QueueDep) -> SessionPublic:
    """The page goes away (`navigator.sendBeacon` on pagehide): unless another page of the
    session beats within a few seconds (a reload), the worker ends it."""
    session_job(queue, job_id, PAGE_KINDS)
    return with_waiting(request, queue, [queue.page_seen(job_id, closing=True)])[0]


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
    for st in ("running", "queued"):
        for j in queue.list(state=st, kind="teleop_replay"):
            if j.params.get(field) == value and not j.cancel_requested:
                return with_waiting(request, queue, [j])[0]
    return with_waiting(request, queue, [queue.enqueue("teleop_replay", {field: value})])[0]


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
