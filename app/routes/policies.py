"""/api/policies: trained checkpoints, their live training metrics and checkpoint list."""

from __future__ import annotations

import datetime as dt
import json
from pathlib import Path
from typing import Annotated, Any

from fastapi import APIRouter
from fastapi import Path as PathParam
from pydantic import BaseModel, ConfigDict
from sqlalchemy import select

from app.deps import SessionDep, SettingsDep
from app.errors import problem, responses
from control.db import ROW_ID_MAX
from control.models import Job, Policy
from control.world import WorldConfig

router = APIRouter(prefix="/api/policies", tags=["policies"])
PolicyId = Annotated[int, PathParam(ge=1, le=ROW_ID_MAX)]


class PolicyPublic(BaseModel):
    model_config = ConfigDict(from_attributes=True)

    id: int
    name: str
    dataset_id: int | None
    job_id: int | None
    preset: str
    config: dict[str, Any]
    checkpoint_path: str | None
    step: int
    metrics: dict[str, Any]
    world: WorldConfig | None
    created_at: dt.datetime


class TrainingCurves(BaseModel):
    policy_id: int
    job_state: str | None
    job_progress: float | None
    job_message: str | None
    rows: list[dict[str, Any]]
    checkpoints: list[str]


def policy_or_404(session: SessionDep, policy_id: int) -> Policy:
    p = session.get(Policy, policy_id)
    if p is None:
        raise problem(404, f"policy {policy_id} not found", ["path", "policy_id"])
    return p


def run_dir(settings: SettingsDep, policy: Policy) -> Path | None:
    rel = policy.metrics.get("run_dir")
    if not rel:
        return None
    path = (settings.data_dir / rel).resolve()
    return path if settings.data_dir.resolve() in path.parents else None


def read_metrics(path: Path, limit: int = 20_000) -> list[dict[str, Any]]:
    """metrics.jsonl rows; a half-written last line (training is live) is skipped."""
    if not path.is_file():
        return []
    rows = []
    for line in path.read_text().splitlines()[-limit:]:
        try:
            rows.append(json.loads(line))
        except json.JSONDecodeError:
            continue
    return rows


@router.get("", response_model=list[PolicyPublic])
def list_policies(session: SessionDep) -> list[PolicyPublic]:
    rows = session.scalars(select(Policy).order_by(Policy.id.desc()))
    return [PolicyPublic.model_validate(p) for p in rows]


@router.get("/{policy_id}", response_model=PolicyPublic, responses=responses(404))
def get_policy(policy_id: PolicyId, session: SessionDep) -> PolicyPublic:
    return PolicyPublic.model_validate(policy_or_404(session, policy_id))


@router.get("/{policy_id}/curves", response_model=TrainingCurves, responses=responses(404))
def training_curves(
    policy_id: PolicyId, session: SessionDep, settings: SettingsDep
) -> TrainingCurves:
    policy = policy_or_404(session, policy_id)
    job = session.get(Job, policy.job_id) if policy.job_id else None
    rd = run_dir(settings, policy)
    rows = read_metrics(rd / "metrics.jsonl") if rd else []
    root = rd / "checkpoints" if rd else None
    ckpts = (
        sorted(p.name for p in root.iterdir() if p.is_dir() and p.name[5:].isdigit())
        if root and root.exists()
        else []
    )
    return TrainingCurves(
        policy_id=policy.id,
        job_state=job.state if job else None,
        job_progress=job.progress if job else None,
        job_message=job.message if job else None,
        rows=rows,
        checkpoints=ckpts,
    )
