"""The Hardware page and its API: sessions with the cell over Drake's LCM drivers.

A session is a `hardware_session` worker job (docs/HARDWARE.md); while it runs its `live` column
holds the connector's state (devices, rates, status ages, watchdog, e-stop, log path), written
ten times a second. The e-stop here cancels the job: the worker e-stops the robot at its next
beat. It is a convenience, not a safety function: the cell's own emergency stops come first.

A rollout session records an evaluation run whose trials nobody classified: a person labels
each trial's outcome (I-IV, with a note) on its page, `POST /api/evals/{run}/trials/{i}/label`,
and the run's summary and hardware table are recomputed from the labels (control/hand_labels).
"""

from __future__ import annotations

import datetime as dt
from typing import Annotated

from fastapi import APIRouter, Path, Request
from fastapi.responses import FileResponse, HTMLResponse
from pydantic import BaseModel, Field
from sqlalchemy import select

from app.deps import QueueDep, SessionDep, SettingsDep
from app.errors import problem, responses
from app.routes.pages import render
from app.schemas import JobPublic, PathId, StrictBody, job_public
from app.security import authenticated
from control.db import ROW_ID_MAX
from control.hand_labels import relabel
from control.job_kinds import HardwareSessionParams, hardware_log_name, hardware_series_name
from control.models import EvalRun, EvalTrial, Job
from control.vocab import OutcomeLabel

router = APIRouter(tags=["hardware"])
KIND = HardwareSessionParams.kind


TrialIndex = Annotated[int, Path(ge=0, le=ROW_ID_MAX)]


class TrialLabel(StrictBody):
    """A person's verdict on one hardware trial."""

    outcome: OutcomeLabel = Field(description="I full success, II single-gripper success, "
                                              "III dropped, IV not lifted")  # fmt: skip
    note: str = Field(default="", max_length=2000, description="what the labeller saw")


class TrialLabelPublic(BaseModel):
    run_id: int
    index: int
    outcome: str
    label: dict = Field(description="note, labelled_at")
    hardware: dict = Field(description="the run's hardware table after this label")


class HardwareSessionPublic(BaseModel):
    job: JobPublic
    live: dict | None = Field(description="the connector's state while the job runs")
    log: str = Field(description="the session's LCM log, relative to the data directory")


def session_public(job: Job, full: bool) -> HardwareSessionPublic:
    return HardwareSessionPublic(
        job=job_public(job, full),
        live=job.live if job.state == "running" else None,
        log=hardware_log_name(job.id),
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


@router.get(
    "/api/hardware/sessions/{job_id}/series.json",
    response_class=FileResponse,
    responses=responses(404),
)
def session_series(job_id: PathId, session: SessionDep, settings: SettingsDep):  # noqa: ANN201
    """The session's time series for the replay page's plots (joints, tracking, torques,
    fingers, status ages), decoded from its LCM log by the worker when the session ends or its
    replay opens; 404 until then."""
    _session_job(session, job_id)
    path = settings.data_dir / hardware_series_name(job_id)
    if not path.is_file():
        raise problem(
            404,
            f"no series written yet for hardware session {job_id} (the worker "
            "writes it when the session ends or its replay opens)",
            ["path", "job_id"],
        )
    return FileResponse(path, media_type="application/json")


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


@router.post(
    "/api/evals/{run_id}/trials/{index}/label",
    response_model=TrialLabelPublic,
    responses=responses(404, 409),
    tags=["evaluation"],
)
def label_trial(
    run_id: PathId, index: TrialIndex, body: TrialLabel, session: SessionDep
) -> TrialLabelPublic:
    """Label a hardware trial's outcome by hand (again to correct it); the run's counts,
    binary success with its Wilson interval and the hardware table follow the labels."""
    run = session.get(EvalRun, run_id)
    if run is None:
        raise problem(404, f"evaluation run {run_id} not found", ["path", "run_id"])
    if not (run.params or {}).get("labelled_by_hand"):
        raise problem(409, f"run {run_id} was judged in simulation; only hardware runs are "
                      "labelled by hand", ["path", "run_id"])  # fmt: skip
    trial = session.scalar(
        select(EvalTrial).where(EvalTrial.run_id == run_id, EvalTrial.index == index)
    )
    if trial is None:
        raise problem(404, f"trial {index} of run {run_id} not found", ["path", "index"])
    label = {"note": body.note, "labelled_at": dt.datetime.now(dt.UTC).isoformat()}
    trial.outcome = body.outcome
    trial.metrics = {**(trial.metrics or {}), "label": label}
    session.flush()
    run.summary = relabel(run.summary, [(t.outcome, t.metrics) for t in run.trials])
    session.commit()
    return TrialLabelPublic(run_id=run_id, index=index, outcome=body.outcome, label=label,
                            hardware=run.summary["hardware"])  # fmt: skip


@router.get("/hardware", response_class=HTMLResponse, include_in_schema=False)
def hardware_page(request: Request) -> HTMLResponse:
    return render(request, "hardware.html", page="hardware")
