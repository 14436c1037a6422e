"""/api/evals: evaluation runs (summary statistics) and their trials."""

from __future__ import annotations

import datetime as dt
from typing import Annotated, Any

from fastapi import APIRouter, Path, Query
from pydantic import BaseModel, ConfigDict
from sqlalchemy import select

from app.deps import SessionDep
from app.errors import problem, responses
from control.db import ROW_ID_MAX
from control.models import EvalRun, EvalTrial
from control.results import RunSummary
from control.world import WorldConfig

router = APIRouter(prefix="/api/evals", tags=["evaluation"])
RunId = Annotated[int, Path(ge=1, le=ROW_ID_MAX)]
TrialIndex = Annotated[int, Path(ge=0, le=ROW_ID_MAX)]
RUNS_PATTERN = r"^ *[0-9]{1,19} *(, *[0-9]{1,19} *)*,? *$"


class TrialPublic(BaseModel):
    model_config = ConfigDict(from_attributes=True)

    id: int
    run_id: int
    index: int
    seed: int
    outcome: str | None
    box_pose: list[Any]
    metrics: dict[str, Any]
    artifact_path: str | None


class EvalRunPublic(BaseModel):
    model_config = ConfigDict(from_attributes=True)

    id: int
    policy_id: int | None
    baseline: str | None
    job_id: int | None
    n_trials: int
    seed: int
    params: dict[str, Any]
    summary: RunSummary
    world: WorldConfig | None
    created_at: dt.datetime


class EvalRunDetail(EvalRunPublic):
    trials: list[TrialPublic]


def run_or_404(session: SessionDep, run_id: int) -> EvalRun:
    run = session.get(EvalRun, run_id)
    if run is None:
        raise problem(404, f"evaluation run {run_id} not found", ["path", "run_id"])
    return run


def parse_ids(text: str) -> list[int]:
    """Comma-separated run ids, each within the DB's integer range."""
    try:
        ids = [int(x) for x in text.split(",") if x.strip()]
    except ValueError as err:
        raise problem(422, "comma-separated run ids", ["query", "runs"]) from err
    if not ids or len(ids) > 50:
        raise problem(422, "1 to 50 run ids", ["query", "runs"])
    if not all(1 <= i <= ROW_ID_MAX for i in ids):
        raise problem(422, f"run ids are 1 to {ROW_ID_MAX}", ["query", "runs"])
    return ids


@router.get("", response_model=list[EvalRunPublic])
def list_runs(
    session: SessionDep,
    runs: str | None = Query(
        default=None, max_length=1000, pattern=RUNS_PATTERN, description="comma-separated ids"
    ),
) -> list[EvalRunPublic]:
    stmt = select(EvalRun).order_by(EvalRun.id.desc())
    if runs:
        ids = parse_ids(runs)
        stmt = stmt.where(EvalRun.id.in_(ids))
    return [EvalRunPublic.model_validate(r) for r in session.scalars(stmt)]


@router.get("/{run_id}", response_model=EvalRunDetail, responses=responses(404))
def get_run(run_id: RunId, session: SessionDep) -> EvalRunDetail:
    run = run_or_404(session, run_id)
    base = EvalRunPublic.model_validate(run)
    return EvalRunDetail(
        **base.model_dump(), trials=[TrialPublic.model_validate(t) for t in run.trials]
    )


@router.get("/{run_id}/trials/{index}", response_model=TrialPublic, responses=responses(404))
def get_trial(run_id: RunId, index: TrialIndex, session: SessionDep) -> TrialPublic:
    run_or_404(session, run_id)
    trial = session.scalar(
        select(EvalTrial).where(EvalTrial.run_id == run_id, EvalTrial.index == index)
    )
    if trial is None:
        raise problem(404, f"trial {index} of run {run_id} not found", ["path", "index"])
    return TrialPublic.model_validate(trial)
