"""/api/jobs: create, list, get, cancel, and download what an export job wrote."""

from __future__ import annotations

from typing import Annotated

from fastapi import APIRouter, Body, HTTPException, Path, Query, Request
from fastapi.responses import FileResponse
from pydantic import ValidationError

from app.deps import QueueDep, SettingsDep
from app.errors import problem, responses
from app.routes.policies import check_trainable
from app.schemas import JobCreate, JobList, JobPublic, job_public
from app.security import authenticated
from control.db import ROW_ID_MAX, session_scope
from control.job_kinds import JOB_KINDS
from control.queue import InvalidReference, JobNotFound, NameTaken, format_validation_error

router = APIRouter(prefix="/api/jobs", tags=["jobs"])
STATE_PATTERN = "^(queued|running|succeeded|failed|cancelled|blocked)$"
JobId = Annotated[int, Path(ge=1, le=ROW_ID_MAX)]
ARTIFACT_DIR = "exports"  # the only folder (under the data dir) whose files jobs serve
MEDIA_TYPES = {".zip": "application/zip", ".mp4": "video/mp4"}


@router.post("", response_model=JobPublic, status_code=201, responses=responses(409))
def create_job(request: Request, body: Annotated[JobCreate, Body()], queue: QueueDep) -> JobPublic:
    """Validate `params` against the kind's schema and its references, then enqueue. A
    dataset name that exists or that a pending job reserved is a 409."""
    params = body.params.model_dump(mode="json", exclude_unset=True)
    if body.kind == "train_policy":  # an empty dataset would only fail in the worker
        with session_scope(queue.sessions) as s:
            check_trainable(s, params["dataset_id"])
    try:
        job = queue.enqueue(body.kind, params)
    except NameTaken as err:
        raise problem(409, str(err), ["body", "params", err.field]) from err
    except InvalidReference as err:
        raise problem(422, str(err), ["body", "params", err.field]) from err
    except ValidationError as err:  # the worker's (lax) re-validation: stricter never passes it
        raise HTTPException(422, format_validation_error(err)) from err
    return job_public(job, authenticated(request))


@router.get("", response_model=JobList)
def list_jobs(
    request: Request,
    queue: QueueDep,
    state: str | None = Query(default=None, pattern=STATE_PATTERN),
    kind: str | None = Query(default=None, pattern="^(" + "|".join(JOB_KINDS) + ")$"),
    limit: int = Query(default=50, ge=1, le=1000),
    offset: int = Query(default=0, ge=0, le=ROW_ID_MAX),
) -> JobList:
    """Newest first; `total` counts the jobs matching `state` and `kind`."""
    jobs = queue.list(state=state, kind=kind, limit=limit, offset=offset)
    full = authenticated(request)
    why = queue.waiting(jobs, getattr(request.app.state, "session_slots", None))
    return JobList(
        jobs=[job_public(j, full, why.get(j.id)) for j in jobs],
        total=queue.count(state=state, kind=kind),
    )


@router.get("/{job_id}", response_model=JobPublic, responses=responses(404))
def get_job(request: Request, job_id: JobId, queue: QueueDep) -> JobPublic:
    try:
        job = queue.get(job_id)
    except JobNotFound as err:
        raise problem(404, str(err), ["path", "job_id"]) from err
    why = queue.waiting([job], getattr(request.app.state, "session_slots", None))
    return job_public(job, authenticated(request), why.get(job.id))


@router.post("/{job_id}/cancel", response_model=JobPublic, responses=responses(404))
def cancel_job(request: Request, job_id: JobId, queue: QueueDep) -> JobPublic:
    try:
        return job_public(queue.cancel(job_id), authenticated(request))
    except JobNotFound as err:
        raise problem(404, str(err), ["path", "job_id"]) from err


@router.get(
    "/{job_id}/artifact",
    response_class=FileResponse,
    responses={**responses(404, 409), 200: {"content": {t: {} for t in MEDIA_TYPES.values()}}},
)
def job_artifact(job_id: JobId, queue: QueueDep, settings: SettingsDep, download: bool = False):  # noqa: ANN201
    """The file a succeeded export job wrote (its result's `artifact`, a path under
    <data dir>/exports/): a LeRobot zip, an episode MP4. `download=true` asks the browser to
    save it rather than show it."""
    try:
        job = queue.get(job_id)
    except JobNotFound as err:
        raise problem(404, str(err), ["path", "job_id"]) from err
    rel = (job.result or {}).get("artifact")
    if job.state != "succeeded" or not isinstance(rel, str):
        msg = f"job {job_id} ({job.state}) has no file to download"
        raise problem(409, msg, ["path", "job_id"])
    base = (settings.data_dir / ARTIFACT_DIR).resolve()
    path = (settings.data_dir / rel).resolve()
    if base not in path.parents or not path.is_file():
        raise problem(404, f"job {job_id}'s file is gone", ["path", "job_id"])
    media = MEDIA_TYPES.get(path.suffix, "application/octet-stream")
    disposition = "attachment" if download or path.suffix == ".zip" else "inline"
    return FileResponse(
        path, media_type=media, filename=path.name, content_disposition_type=disposition
    )
