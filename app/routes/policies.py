"""/api/policies: trained checkpoints, their live training metrics and checkpoint list, the
run summary the training run page shows (config, data, wall-clock) and the checkpoint download."""

from __future__ import annotations

import datetime as dt
import io
import json
import re
import zipfile
from collections.abc import Iterator
from pathlib import Path
from typing import Annotated, Any

from fastapi import APIRouter, Query
from fastapi import Path as PathParam
from fastapi.responses import FileResponse, StreamingResponse
from pydantic import BaseModel, ConfigDict
from sqlalchemy import func, select
from sqlalchemy.orm import Session

from app.deps import SessionDep, SettingsDep
from app.errors import problem, responses
from control.db import ROW_ID_MAX
from control.models import Dataset, Episode, Job, JobState, Policy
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
    job_state: str | None = None  # the training job's state (None: no job, e.g. imported)
    archived: bool = False  # kept, but out of the lists (app/routes/lifecycle.py)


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


def policy_public(policy: Policy, job_state: str | None) -> PolicyPublic:
    return PolicyPublic.model_validate(policy).model_copy(update={"job_state": job_state})


def check_trainable(session: Session, dataset_id: int) -> None:
    """A training job on a dataset with no included episode would fail in the worker; refuse
    it at submission (422 naming `dataset_id`). An unknown id is the queue's reference check."""
    ds = session.get(Dataset, dataset_id)
    if ds is None:
        return
    n = session.scalar(
        select(func.count(Episode.id)).where(Episode.dataset_id == ds.id, Episode.include)
    )
    if not n:
        msg = f"dataset {ds.id} {ds.name!r} has no included episodes to train on"
        raise problem(422, msg, ["body", "params", "dataset_id"])


@router.get("", response_model=list[PolicyPublic])
def list_policies(
    session: SessionDep,
    archived: Annotated[bool, Query(description="include archived policies")] = False,
) -> list[PolicyPublic]:
    stmt = select(Policy, Job.state).outerjoin(Job, Job.id == Policy.job_id)
    if not archived:
        stmt = stmt.where(Policy.archived_at.is_(None))
    rows = session.execute(stmt.order_by(Policy.id.desc()))
    return [policy_public(p, state) for p, state in rows]


@router.get("/{policy_id}", response_model=PolicyPublic, responses=responses(404))
def get_policy(policy_id: PolicyId, session: SessionDep) -> PolicyPublic:
    policy = policy_or_404(session, policy_id)
    job = session.get(Job, policy.job_id) if policy.job_id else None
    return policy_public(policy, job.state if job else None)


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


TERMINAL_STATES = frozenset({JobState.succeeded, JobState.failed, JobState.cancelled})


class RunField(BaseModel):
    """One row of the config panel: what a researcher reads, not a dotted key."""

    key: str  # the dotted config path ("train.lr"), for scripts and tests
    label: str
    value: str


class DatasetRef(BaseModel):
    id: int
    name: str
    kind: str
    n_episodes: int


class RunTiming(BaseModel):
    """Wall-clock of the training job, with the sentence the page shows."""

    created_at: dt.datetime | None
    started_at: dt.datetime | None
    finished_at: dt.datetime | None
    duration_s: float | None  # finished - started, or now - started while it runs
    text: str


class TrainingRun(BaseModel):
    """What the training run page shows beside the curves: names, not ids."""

    policy_id: int
    name: str
    preset: str
    job_id: int | None
    job_state: str | None
    terminal: bool  # the job can no longer be cancelled
    model: list[RunField]
    training: list[RunField]
    dataset: DatasetRef | None
    dataset_note: str  # why there is no dataset link
    world: str
    timing: RunTiming
    checkpoint_url: str | None
    checkpoint_note: str  # why there is nothing to download
    evaluate_url: str | None
    evaluate_note: str  # why this policy cannot be evaluated (yet)


def _dig(d: dict[str, Any], dotted: str) -> Any:
    for part in dotted.split("."):
        if not isinstance(d, dict) or part not in d:
            return None
        d = d[part]
    return d


def _show(value: Any) -> str:
    if value is None:
        return "—"
    if isinstance(value, bool):
        return "yes" if value else "no"
    if isinstance(value, list | tuple):
        return " · ".join(_show(v) for v in value) if value else "none"
    if isinstance(value, float):
        return f"{value:g}"
    return str(value)


MODEL_FIELDS = (
    ("obs.mode", "observation"),
    ("obs.cameras", "cameras"),
    ("horizon", "horizon (actions per chunk)"),
    ("n_obs_steps", "n_obs_steps"),
    ("n_action_steps", "n_action_steps (executed)"),
    ("unet.down_dims", "U-Net widths"),
    ("unet.kernel_size", "kernel size"),
    ("diffusion.sampler", "sampler"),
    ("diffusion.num_train_timesteps", "diffusion steps (train)"),
    ("diffusion.num_inference_steps", "diffusion steps (inference)"),
)
TRAIN_FIELDS = (
    ("train.num_steps", "steps"),
    ("train.batch_size", "batch size"),
    ("train.lr", "learning rate (peak)"),
    ("train.warmup_steps", "warmup steps"),
    ("train.weight_decay", "weight decay"),
    ("train.seed", "seed"),
    ("train.use_ema", "EMA weights"),
    ("train.val_fraction", "held-out episodes (fraction)"),
    ("train.device", "device"),
)


def config_fields(config: dict[str, Any], fields: tuple[tuple[str, str], ...]) -> list[RunField]:
    """The panel's rows; keys a stored config lacks (older runs) are left out."""
    out = []
    for key, label in fields:
        value = _dig(config, key)
        if value is None:
            continue
        out.append(RunField(key=key, label=label, value=_show(value)))
    return out


def duration_words(seconds: float) -> str:
    """ "42.0 s", "3 min 5 s", "2 h 10 min": the jobs page's wording."""
    if seconds < 60:
        return f"{seconds:.1f} s"
    if seconds < 3600:
        return f"{int(seconds // 60)} min {round(seconds % 60)} s"
    return f"{int(seconds // 3600)} h {round((seconds % 3600) / 60)} min"


def _when(t: dt.datetime) -> str:
    return t.astimezone(dt.UTC).strftime("%Y-%m-%d %H:%M:%S UTC")


def run_timing(job: Job | None, now: dt.datetime) -> RunTiming:
    if job is None:
        return RunTiming(
            created_at=None, started_at=None, finished_at=None, duration_s=None,
            text="No training job is recorded for this policy.",
        )  # fmt: skip
    start, end = job.started_at, job.finished_at
    duration = (end or now) - start if start else None
    secs = max(0.0, duration.total_seconds()) if duration is not None else None
    if start is None and end is None:
        text = f"Queued since {_when(job.created_at)}; not started yet."
    elif start is None:
        text = f"Ended ({job.state}) at {_when(end)} without starting."
    elif end is None:
        text = f"Started {_when(start)}; running for {duration_words(secs)} so far."
    else:
        took = duration_words(secs)
        text = f"Started {_when(start)}, finished {_when(end)} ({job.state}): took {took}."
    return RunTiming(
        created_at=job.created_at, started_at=start, finished_at=end, duration_s=secs, text=text
    )


def checkpoint_dir(settings: SettingsDep, policy: Policy) -> tuple[Path | None, str]:
    """The policy's checkpoint on disk, or None and why (the reason names the field)."""
    if not policy.checkpoint_path:
        return None, f"policy {policy.id} has no checkpoint_path: its run saved no checkpoint"
    root = settings.data_dir.resolve()
    path = (root / policy.checkpoint_path).resolve()
    if root not in path.parents:
        return None, f"policy {policy.id} checkpoint_path is outside the data dir"
    if not path.exists():
        return None, f"policy {policy.id} checkpoint_path names files that are not on disk"
    return path, ""


@router.get("/{policy_id}/run", response_model=TrainingRun, responses=responses(404))
def training_run(policy_id: PolicyId, session: SessionDep, settings: SettingsDep) -> TrainingRun:
    """Everything the run page shows beside the curves, computed here once."""
    policy = policy_or_404(session, policy_id)
    job = session.get(Job, policy.job_id) if policy.job_id else None
    ds = session.get(Dataset, policy.dataset_id) if policy.dataset_id else None
    dataset = None
    if ds is not None:
        n = session.scalar(select(func.count(Episode.id)).where(Episode.dataset_id == ds.id))
        dataset = DatasetRef(id=ds.id, name=ds.name, kind=ds.kind, n_episodes=int(n or 0))
    world = WorldConfig.model_validate(policy.world).label() if policy.world else "unknown"
    terminal = job is None or job.state in TERMINAL_STATES
    ckpt, ckpt_note = checkpoint_dir(settings, policy)
    succeeded = job is None or job.state == JobState.succeeded
    if not terminal:
        eval_note = f"Evaluation is offered once training has succeeded (the job is {job.state})."
        ckpt_note = ckpt_note and "No checkpoint saved yet."
    elif ckpt is None:
        eval_note = "Nothing to evaluate: this policy has no checkpoint."
    elif not succeeded:
        eval_note = f"Evaluation is offered for succeeded runs only; this one is {job.state}."
    else:
        eval_note = ""
    return TrainingRun(
        policy_id=policy.id,
        name=policy.name,
        preset=policy.preset,
        job_id=policy.job_id,
        job_state=job.state if job else None,
        terminal=terminal,
        model=config_fields(policy.config, MODEL_FIELDS),
        training=config_fields(policy.config, TRAIN_FIELDS),
        dataset=dataset,
        dataset_note="" if ds else "The dataset this policy was trained on no longer exists.",
        world=world,
        timing=run_timing(job, dt.datetime.now(dt.UTC)),
        checkpoint_url=f"/api/policies/{policy.id}/checkpoint" if ckpt else None,
        checkpoint_note=ckpt_note,
        evaluate_url=f"/evaluation?policy_id={policy.id}" if ckpt and succeeded else None,
        evaluate_note=eval_note,
    )


class _Sink(io.RawIOBase):
    """An unseekable sink zipfile writes into; `take` hands over what it has so far."""

    def __init__(self) -> None:
        self.buf = bytearray()

    def writable(self) -> bool:
        return True

    def write(self, b: bytes) -> int:  # type: ignore[override]
        self.buf += b
        return len(b)

    def take(self) -> bytes:
        out = bytes(self.buf)
        self.buf.clear()
        return out


def zip_stream(root: Path, prefix: str, chunk: int = 1 << 20) -> Iterator[bytes]:
    """The regular files under `root` as a stored (uncompressed: safetensors do not shrink)
    zip, produced piece by piece so a large checkpoint is never held in memory."""
    sink = _Sink()
    with zipfile.ZipFile(sink, "w", zipfile.ZIP_STORED) as zf:
        for f in sorted(root.rglob("*")):
            if f.is_symlink() or not f.is_file():
                continue  # a link could point outside the data dir
            name = f"{prefix}/{f.relative_to(root).as_posix()}"
            with f.open("rb") as src, zf.open(name, "w", force_zip64=True) as dst:
                while piece := src.read(chunk):
                    dst.write(piece)
                    yield sink.take()
    yield sink.take()


def _file_stem(name: str) -> str:
    return re.sub(r"[^A-Za-z0-9._-]+", "_", name).strip("._") or "policy"


@router.get(
    "/{policy_id}/checkpoint",
    response_class=StreamingResponse,
    responses={**responses(404), 200: {"content": {"application/zip": {}}}},
)
def download_checkpoint(policy_id: PolicyId, session: SessionDep, settings: SettingsDep):  # noqa: ANN201
    """The policy's checkpoint: its directory (checkpoint.json + safetensors) as a zip, or the
    file itself. Only paths inside the data dir are served."""
    policy = policy_or_404(session, policy_id)
    path, why = checkpoint_dir(settings, policy)
    if path is None:
        raise problem(404, why, ["path", "policy_id"])
    stem = f"{_file_stem(policy.name)}-{path.stem}"
    if path.is_file():
        return FileResponse(path, filename=f"{stem}{path.suffix}")
    return StreamingResponse(
        zip_stream(path, stem),
        media_type="application/zip",
        headers={"Content-Disposition": f'attachment; filename="{stem}.zip"'},
    )
