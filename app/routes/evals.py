"""/api/evals: evaluation runs (summary statistics, named as the pages name them), their
trials, and a trial's time series (the knot-rate arrays of its record, for the trial plots)."""

from __future__ import annotations

import datetime as dt
from typing import Annotated, Any

import numpy as np
from fastapi import APIRouter, Path, Query
from pydantic import BaseModel, ConfigDict
from sqlalchemy import select

from app.deps import SessionDep, SettingsDep
from app.errors import problem, responses
from control.comparison import run_label
from control.db import ROW_ID_MAX
from control.models import EvalRun, EvalTrial, Policy, listed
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
    policy_name: str | None = None  # None: the baseline, or a deleted policy
    label: str = ""  # e.g. "cpu16 · project (left) · run 4" (control.comparison.run_label)
    archived: bool = False  # kept, but out of the lists (app/routes/lifecycle.py)


class EvalRunDetail(EvalRunPublic):
    trials: list[TrialPublic]


def run_public(session: SessionDep, run: EvalRun) -> EvalRunPublic:
    """The run with its policy's name and its label."""
    policy = session.get(Policy, run.policy_id) if run.policy_id else None
    name = policy.name if policy is not None else None
    label = run_label(run.id, name, run.baseline, (run.summary or {}).get("execution"))
    return EvalRunPublic.model_validate(run).model_copy(
        update={"policy_name": name, "label": label}
    )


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
    archived: bool = Query(default=False, description="include archived runs (named ones: always)"),
) -> list[EvalRunPublic]:
    stmt = listed(EvalRun, archived or bool(runs))
    if runs:
        ids = parse_ids(runs)
        stmt = stmt.where(EvalRun.id.in_(ids))
    return [run_public(session, r) for r in session.scalars(stmt)]


@router.get("/{run_id}", response_model=EvalRunDetail, responses=responses(404))
def get_run(run_id: RunId, session: SessionDep) -> EvalRunDetail:
    run = run_or_404(session, run_id)
    base = run_public(session, run)
    return EvalRunDetail(
        **base.model_dump(), trials=[TrialPublic.model_validate(t) for t in run.trials]
    )


@router.get("/{run_id}/trials/{index}", response_model=TrialPublic, responses=responses(404))
def get_trial(run_id: RunId, index: TrialIndex, session: SessionDep) -> TrialPublic:
    return TrialPublic.model_validate(_trial_or_404(session, run_id, index))


# Knot-rate arrays of a trial record (worker/evaluation/record.py) the trial plots draw, and the
# columns of `internal_force` they take (internal_force.COLUMNS).
FORCE_COLUMNS = ("f_mean", "f_max", "tension_max", "squeeze_max", "tau_mean", "tau_max")


class TrialSeries(BaseModel):
    """A trial's time series: per knot (t, s) whether both grippers held the box, the
    internal force of the segment ending there (N; None where the grippers did not carry the
    box alone) and the executed-command error (cm); per prediction (chunk_t) the largest knot
    error of held chunks (cm). Lists are empty for a record that predates a quantity."""

    run_id: int
    index: int
    outcome: str | None
    reason: str | None
    t_end: float | None
    t: list[float]
    held: list[bool]
    force: dict[str, list[float | None]]
    cmd_pos_cm: list[float | None]
    chunk_t: list[float]
    chunk_pos_cm_max: list[float | None]


def _floats(a: np.ndarray) -> list[float | None]:
    a = np.asarray(a, dtype=np.float64)
    return [float(x) if np.isfinite(x) else None for x in a]


def _trial_or_404(session: SessionDep, run_id: int, index: int) -> EvalTrial:
    run_or_404(session, run_id)
    trial = session.scalar(
        select(EvalTrial).where(EvalTrial.run_id == run_id, EvalTrial.index == index)
    )
    if trial is None:
        raise problem(404, f"trial {index} of run {run_id} not found", ["path", "index"])
    return trial


@router.get("/{run_id}/trials/{index}/series", response_model=TrialSeries, responses=responses(404))
def get_trial_series(
    run_id: RunId, index: TrialIndex, session: SessionDep, settings: SettingsDep
) -> TrialSeries:
    """The trial's record read from its artifact (ids only reach the filesystem; the path is
    the row's, confined to the data dir)."""
    trial = _trial_or_404(session, run_id, index)
    root = settings.data_dir.resolve()
    path = (root / trial.artifact_path).resolve() if trial.artifact_path else None
    if path is None or root not in path.parents or not path.is_file():
        raise problem(404, f"trial {index} of run {run_id} has no record", ["path", "index"])
    with np.load(path, allow_pickle=False) as z:
        arrays = {k: z[k] for k in z.files}
    t = np.asarray(arrays.get("t", np.zeros(0)), dtype=np.float64)
    f = arrays.get("internal_force")
    force = {} if f is None else {k: _floats(f[:, i]) for i, k in enumerate(FORCE_COLUMNS)}
    chunk_err = arrays.get("chunk_pos_cm")
    held_chunks = arrays.get("chunk_held")
    worst: list[float | None] = []
    if chunk_err is not None and len(chunk_err):
        e = np.where(np.isfinite(chunk_err), chunk_err, -np.inf).max(axis=1)
        if held_chunks is not None:
            e = np.where(held_chunks, e, -np.inf)
        worst = _floats(np.where(np.isfinite(e), e, np.nan))
    m = trial.metrics or {}
    return TrialSeries(
        run_id=run_id, index=index, outcome=trial.outcome, reason=m.get("reason"),
        t_end=m.get("t_end"), t=[float(x) for x in t],
        held=[bool(x) for x in arrays.get("knot_held", np.zeros(0, dtype=bool))],
        force=force, cmd_pos_cm=_floats(arrays.get("cmd_pos_cm", np.zeros(0))),
        chunk_t=[float(x) for x in arrays.get("chunk_t", np.zeros(0))],
        chunk_pos_cm_max=worst,
    )  # fmt: skip
