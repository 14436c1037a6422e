"""Delete and archive of policies and evaluation runs, and archive of datasets.

Deleting follows DELETE /api/datasets/{id} (app/routes/datasets.py): refused (409, naming
them) while anything depends on the item or its own job is still queued or running; an item
whose job failed goes without `confirm`, anything else needs `confirm=true`. The rows go first
(committed), then the files that belong only to it, each resolved inside the data dir: a row
whose path leaves it, or names one of its top folders, loses its row and keeps every file.

Archiving keeps everything (rows, files, dependants) and only drops the item out of the list
endpoints (`?archived=true` brings it back) and out of the pages' lists and dropdowns.
"""

from __future__ import annotations

import datetime as dt
import shutil
from collections.abc import Iterable
from pathlib import Path
from typing import Annotated, Literal

from fastapi import APIRouter, Query, Response
from pydantic import BaseModel
from sqlalchemy import select
from sqlalchemy.orm import Session

from app.deps import SessionDep, SettingsDep
from app.errors import problem, responses
from app.routes.datasets import DatasetId, _dataset_or_404
from app.routes.evals import RunId, run_or_404
from app.routes.policies import PolicyId, policy_or_404
from control.job_kinds import JOB_KINDS
from control.models import Archivable, EvalRun, EvalTrial, Job, Policy, Study, utcnow
from control.queue import ACTIVE_STATES
from control.settings import Settings

router = APIRouter(prefix="/api", tags=["lifecycle"])
Confirm = Annotated[bool, Query(description="required unless the item's job failed")]
Collection = Literal["datasets", "policies", "evals"]


class ArchiveState(BaseModel):
    """What an archive or unarchive left: the item and whether (since when) it is archived."""

    collection: Collection
    id: int
    archived: bool
    archived_at: dt.datetime | None


# -- what depends on an item ---------------------------------------------------------------------


def active_jobs_using(session: Session, refs: dict[str, set[int]]) -> list[str]:
    """Queued or running jobs whose params name one of `refs` (table -> ids) through a field
    their kind declares as a reference to that table (control/job_kinds.py `references`)."""
    out = []
    for job in session.scalars(select(Job).where(Job.state.in_(ACTIVE_STATES)).order_by(Job.id)):
        schema = JOB_KINDS.get(job.kind)
        params = job.params or {}
        fields = (schema.references if schema else {}).items()
        if any(params.get(f) in refs.get(table, ()) for f, table in fields):
            out.append(f"{job.state} job {job.id} ({job.kind})")
    return out


def owning_study(session: Session, job_id: int | None) -> list[str]:
    """The study whose job made the item: the study's plan still counts on it."""
    made_by = session.get(Job, job_id) if job_id else None
    if made_by is None or made_by.study_id is None:
        return []
    study = session.get(Study, made_by.study_id)
    return [f"study {made_by.study_id} {study.name if study else ''!r}"]


def policy_dependants(session: Session, policy: Policy) -> list[str]:
    """Its evaluation runs (archived ones too: they are hidden, not gone), jobs that would
    load it, the study that trained it."""
    runs = session.scalars(
        select(EvalRun).where(EvalRun.policy_id == policy.id).order_by(EvalRun.id)
    )
    out = [f"evaluation run {r.id}" + (" (archived)" if r.archived else "") for r in runs]
    out += active_jobs_using(session, {"policies": {policy.id}})
    return out + owning_study(session, policy.job_id)


def run_dependants(session: Session, run: EvalRun) -> list[str]:
    """Analysis jobs of the run, replays of its trials, the study that evaluated it."""
    trials = set(session.scalars(select(EvalTrial.id).where(EvalTrial.run_id == run.id)))
    out = active_jobs_using(session, {"eval_runs": {run.id}, "eval_trials": trials})
    return out + owning_study(session, run.job_id)


# -- deleting ------------------------------------------------------------------------------------


def owned_path(settings: Settings, rel: str | None) -> Path | None:
    """The file or folder `rel` names, resolved inside the data dir and at least two levels
    down (`policies/job_000003`); None for anything else, so no row can point a delete at the
    data dir, one of its top folders or outside it."""
    if not rel:
        return None
    root = settings.data_dir.resolve()
    path = (root / rel).resolve()
    if root not in path.parents or len(path.relative_to(root).parts) < 2:
        return None
    return path


def unshared(path: Path | None, others: Iterable[Path | None]) -> Path | None:
    """`path` unless another row's path is it, lies inside it or contains it."""
    if path is None:
        return None
    for other in others:
        if other is not None and (other == path or path in other.parents or other in path.parents):
            return None
    return path


def refuse_unless_free(
    session: Session, label: str, job_id: int | None, users: list[str], loc: list[str],
    confirm: bool, holds: str,
) -> None:  # fmt: skip
    """409 while its job is active or `users` depend on it; 409 on the confirm query unless
    its job failed (what a failed job left behind goes without asking)."""
    job = session.get(Job, job_id) if job_id else None
    if job is not None and job.state in ACTIVE_STATES:
        raise problem(409, f"{label}: its job {job.id} is still {job.state}", loc)
    if users:
        raise problem(409, f"{label} is used by " + ", ".join(users), loc)
    if not confirm and not (job is not None and job.state == "failed"):
        raise problem(
            409, f"{label} holds {holds}: delete it with confirm=true", ["query", "confirm"]
        )


def remove(path: Path | None) -> None:
    """Remove a file or folder after its rows are gone (a failure leaves only orphan files)."""
    if path is None or not path.exists():
        return
    if path.is_dir():
        shutil.rmtree(path, ignore_errors=True)
    else:
        path.unlink(missing_ok=True)


def policy_files(settings: Settings, policy: Policy) -> Path | None:
    """Its run folder (metrics, checkpoints), else its checkpoint."""
    return owned_path(settings, (policy.metrics or {}).get("run_dir") or policy.checkpoint_path)


def run_files(settings: Settings, run: EvalRun) -> Path | None:
    """Its output folder (trial records)."""
    return owned_path(settings, (run.params or {}).get("out_dir"))


@router.delete(
    "/policies/{policy_id}", status_code=204, responses=responses(404, 409), response_class=Response
)
def delete_policy(
    policy_id: PolicyId, session: SessionDep, settings: SettingsDep, confirm: Confirm = False
) -> Response:
    """Remove a policy's row and its run folder (checkpoints, metrics)."""
    policy = policy_or_404(session, policy_id)
    label = f"policy {policy.id} {policy.name!r}"
    users = policy_dependants(session, policy)
    loc = ["path", "policy_id"]
    refuse_unless_free(session, label, policy.job_id, users, loc, confirm, "its checkpoints")
    others = session.scalars(select(Policy).where(Policy.id != policy.id))
    files = unshared(policy_files(settings, policy), [policy_files(settings, p) for p in others])
    session.delete(policy)
    session.commit()
    remove(files)
    return Response(status_code=204)


@router.delete(
    "/evals/{run_id}", status_code=204, responses=responses(404, 409), response_class=Response
)
def delete_run(
    run_id: RunId, session: SessionDep, settings: SettingsDep, confirm: Confirm = False
) -> Response:
    """Remove an evaluation run's rows (the run and its trials) and its trial records."""
    run = run_or_404(session, run_id)
    label = f"evaluation run {run.id}"
    users = run_dependants(session, run)
    holds = f"{len(run.trials)} trials"
    refuse_unless_free(session, label, run.job_id, users, ["path", "run_id"], confirm, holds)
    others = session.scalars(select(EvalRun).where(EvalRun.id != run.id))
    files = unshared(run_files(settings, run), [run_files(settings, r) for r in others])
    session.delete(run)
    session.commit()
    remove(files)
    return Response(status_code=204)


# -- archiving -----------------------------------------------------------------------------------


def set_archived(
    session: Session, collection: Collection, row: Archivable, on: bool
) -> ArchiveState:
    """Archive (keeping the first time stamp) or unarchive; either twice is the same once."""
    if on and row.archived_at is None:
        row.archived_at = utcnow()
    elif not on:
        row.archived_at = None
    session.commit()
    return ArchiveState(
        collection=collection,
        id=row.id,
        archived=row.archived,
        archived_at=row.archived_at,  # type: ignore[attr-defined]
    )


ARCHIVE = {"response_model": ArchiveState, "responses": responses(404)}


# Explicit paths, one route each: a catch-all `/{id}/{action}` would also answer every other POST
# under an item (`.../episodes`, `.../checkpoint`) with a 422 instead of its 405.


@router.post("/datasets/{dataset_id}/archive", **ARCHIVE)
def archive_dataset(dataset_id: DatasetId, session: SessionDep) -> ArchiveState:
    """Keep the dataset, but leave it out of lists and forms."""
    return set_archived(session, "datasets", _dataset_or_404(session, dataset_id), True)


@router.post("/datasets/{dataset_id}/unarchive", **ARCHIVE)
def unarchive_dataset(dataset_id: DatasetId, session: SessionDep) -> ArchiveState:
    return set_archived(session, "datasets", _dataset_or_404(session, dataset_id), False)


@router.post("/policies/{policy_id}/archive", **ARCHIVE)
def archive_policy(policy_id: PolicyId, session: SessionDep) -> ArchiveState:
    return set_archived(session, "policies", policy_or_404(session, policy_id), True)


@router.post("/policies/{policy_id}/unarchive", **ARCHIVE)
def unarchive_policy(policy_id: PolicyId, session: SessionDep) -> ArchiveState:
    return set_archived(session, "policies", policy_or_404(session, policy_id), False)


@router.post("/evals/{run_id}/archive", **ARCHIVE)
def archive_run(run_id: RunId, session: SessionDep) -> ArchiveState:
    return set_archived(session, "evals", run_or_404(session, run_id), True)


@router.post("/evals/{run_id}/unarchive", **ARCHIVE)
def unarchive_run(run_id: RunId, session: SessionDep) -> ArchiveState:
    return set_archived(session, "evals", run_or_404(session, run_id), False)
