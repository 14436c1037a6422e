"""The Hardware page and its API: sessions with the cell over Drake's LCM drivers.

A session is a `hardware_session` worker job (docs/HARDWARE.md); while it runs its `live` column
holds the connector's state (devices, rates, status ages, watchdog, e-stop, log path), written
ten times a second. The e-stop here cancels the job: the worker e-stops the robot at its next
beat. It is a convenience, not a safety function: the cell's own emergency stops come first.
"""

from __future__ import annotations

from fastapi import APIRouter, Request
from fastapi.responses import HTMLResponse
from pydantic import BaseModel, Field

from app.deps import QueueDep, SessionDep
from app.errors import problem, responses
from app.routes.pages import render
from app.schemas import JobPublic, PathId, job_public
from app.security import authenticated
from control.job_kinds import HardwareSessionParams
from control.models import Job

router = APIRouter(tags=["hardware"])
KIND = HardwareSessionParams.kind


class HardwareSessionPublic(BaseModel):
    job: JobPublic
    live: dict | None = Field(description="the connector's state while the job runs")
    log: str = Field(description="the session's LCM log, relative to the data directory")


def session_public(job: Job, full: bool) -> HardwareSessionPublic:
    return HardwareSessionPublic(
        job=job_public(job, full),
        live=job.live if job.state == "running" else None,
        log=f"hardware/session_{job.id:06d}.lcmlog",
    )


@router.get("/api/hardware/sessions", response_model=list[HardwareSessionPublic])
def list_sessions(request: Request, queue: QueueDep) -> list[HardwareSessionPublic]:
    """Queued and running hardware sessions, newest first."""
    jobs = [j for st in ("running", "queued") for j in queue.list(state=st, kind=KIND)]
    full = authenticated(request)
    return [session_public(j, full) for j in sorted(jobs, key=lambda j: -j.id)]


def _session_job(session: SessionDep, job_id: int) -> Job:
    job = session.get(Job, job_id)
    if job is None or job.kind != KIND:
        raise problem(404, f"hardware session {job_id} not found", ["path", "job_id"])
    return job


@router.get(
    "/api/hardware/sessions/{job_id}",
    response_model=HardwareSessionPublic,
    responses=responses(404),
)
def get_session(request: Request, job_id: PathId, session: SessionDep) -> HardwareSessionPublic:
    return session_public(_session_job(session, job_id), authenticated(request))


@router.post(
    "/api/hardware/sessions/{job_id}/estop",
    response_model=HardwareSessionPublic,
    responses=responses(404),
)
def estop(
    request: Request, job_id: PathId, queue: QueueDep, session: SessionDep
) -> HardwareSessionPublic:
    """E-stop the session: the worker stops commanding, holds the measured pose, and ends it."""
    _session_job(session, job_id)
    return session_public(queue.cancel(job_id), authenticated(request))


@router.get("/hardware", response_class=HTMLResponse, include_in_schema=False)
def hardware_page(request: Request) -> HTMLResponse:
    return render(request, "hardware.html", page="hardware")
