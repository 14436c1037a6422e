"""ORM models: the DB is the source of truth for what exists (datasets, jobs, policies, runs).

Large arrays live in the data dir (zarr stores, safetensors, trial artifacts); rows point at them
with paths relative to the data dir.
"""

from __future__ import annotations

import datetime as dt
import enum
from typing import Any, TypeVar

from sqlalchemy import (
    JSON,
    BigInteger,
    Boolean,
    DateTime,
    Float,
    ForeignKey,
    Index,
    Integer,
    Select,
    String,
    Text,
    TypeDecorator,
    UniqueConstraint,
    select,
)
from sqlalchemy.orm import DeclarativeBase, Mapped, mapped_column, relationship


def utcnow() -> dt.datetime:
    return dt.datetime.now(dt.UTC)


class UTCDateTime(TypeDecorator):
    """Timezone-aware UTC datetimes on every backend (SQLite stores naive values)."""

    impl = DateTime
    cache_ok = True

    def process_bind_param(self, value: dt.datetime | None, dialect: Any) -> dt.datetime | None:
        if value is None:
            return None
        if value.tzinfo is None:
            raise ValueError("naive datetime: use timezone-aware UTC")
        return value.astimezone(dt.UTC).replace(tzinfo=None)

    def process_result_value(self, value: dt.datetime | None, dialect: Any) -> dt.datetime | None:
        return None if value is None else value.replace(tzinfo=dt.UTC)


class Base(DeclarativeBase):
    type_annotation_map = {dict[str, Any]: JSON, list[Any]: JSON, dt.datetime: UTCDateTime}


class Archivable:
    """A row a person can archive: kept (rows and files) but left out of lists and forms."""

    archived_at: Mapped[dt.datetime | None] = mapped_column(nullable=True, default=None)

    @property
    def archived(self) -> bool:
        return self.archived_at is not None


ArchivableT = TypeVar("ArchivableT", bound=Archivable)


class JobState(enum.StrEnum):
    queued = "queued"
    running = "running"
    succeeded = "succeeded"
    failed = "failed"
    cancelled = "cancelled"
    blocked = "blocked"  # a job it depends on failed or was cancelled: it will never run

    @property
    def finished(self) -> bool:
        return self in (JobState.succeeded, JobState.failed, JobState.cancelled, JobState.blocked)


class Job(Base):
    """A unit of worker work. Claimed under a lease; a dead worker's lease expires and the job
    is retried up to max_attempts."""

    __tablename__ = "jobs"

    id: Mapped[int] = mapped_column(primary_key=True)
    kind: Mapped[str] = mapped_column(String(64))
    params: Mapped[dict[str, Any]] = mapped_column(default=dict)
    state: Mapped[str] = mapped_column(String(16), default=JobState.queued.value)
    progress: Mapped[float] = mapped_column(Float, default=0.0)
    message: Mapped[str] = mapped_column(Text, default="")
    result: Mapped[dict[str, Any] | None] = mapped_column(nullable=True)
    # what a running job shows (e.g. a teleop session's viser URL and status line)
    live: Mapped[dict[str, Any] | None] = mapped_column(nullable=True)
    # study jobs: the study, a content hash of the job's inputs (a resubmitted study reuses a
    # succeeded job with the same key) and params filled from dependencies' results at claim
    study_id: Mapped[int | None] = mapped_column(
        ForeignKey("studies.id", ondelete="SET NULL"), nullable=True
    )
    key: Mapped[str | None] = mapped_column(String(64), nullable=True)
    inputs: Mapped[dict[str, Any] | None] = mapped_column(nullable=True)
    error: Mapped[str | None] = mapped_column(Text, nullable=True)
    attempts: Mapped[int] = mapped_column(Integer, default=0)
    max_attempts: Mapped[int] = mapped_column(Integer, default=3)
    lease_owner: Mapped[str | None] = mapped_column(String(128), nullable=True)
    last_worker: Mapped[str | None] = mapped_column(String(128), nullable=True)
    lease_expires_at: Mapped[dt.datetime | None] = mapped_column(nullable=True)
    cancel_requested: Mapped[bool] = mapped_column(Boolean, default=False)
    created_at: Mapped[dt.datetime] = mapped_column(default=utcnow)
    started_at: Mapped[dt.datetime | None] = mapped_column(nullable=True)
    finished_at: Mapped[dt.datetime | None] = mapped_column(nullable=True)
    updated_at: Mapped[dt.datetime] = mapped_column(default=utcnow, onupdate=utcnow)

    __table_args__ = (
        Index("ix_jobs_state_id", "state", "id"),
        Index("ix_jobs_kind", "kind"),
        Index("ix_jobs_key", "key"),
        Index("ix_jobs_study", "study_id"),
    )


class JobDependency(Base):
    """`job_id` may run only when `depends_on_id` has succeeded."""

    __tablename__ = "job_dependencies"

    job_id: Mapped[int] = mapped_column(ForeignKey("jobs.id", ondelete="CASCADE"), primary_key=True)
    depends_on_id: Mapped[int] = mapped_column(
        ForeignKey("jobs.id", ondelete="CASCADE"), primary_key=True
    )


class Dataset(Archivable, Base):
    """A set of episodes in one zarr store (or a view onto its parent's store)."""

    __tablename__ = "datasets"

    id: Mapped[int] = mapped_column(primary_key=True)
    name: Mapped[str] = mapped_column(String(200), unique=True)
    kind: Mapped[str] = mapped_column(String(32))  # scripted | teleop | subset | perturbed
    parent_id: Mapped[int | None] = mapped_column(
        ForeignKey("datasets.id", ondelete="RESTRICT"), nullable=True
    )
    job_id: Mapped[int | None] = mapped_column(
        ForeignKey("jobs.id", ondelete="SET NULL"), nullable=True
    )
    store_path: Mapped[str | None] = mapped_column(String(500), nullable=True)
    params: Mapped[dict[str, Any]] = mapped_column(default=dict)
    stats: Mapped[dict[str, Any]] = mapped_column(default=dict)
    # the WorldConfig (control/world.py) its episodes were recorded in
    world: Mapped[dict[str, Any] | None] = mapped_column(nullable=True)
    created_at: Mapped[dt.datetime] = mapped_column(default=utcnow)

    episodes: Mapped[list[Episode]] = relationship(
        back_populates="dataset", cascade="all, delete-orphan", order_by="Episode.index"
    )


class Episode(Base):
    """One demonstration. Labels: automatic outcome, a manual override kept separately,
    an include flag (excluded episodes drop out of training views), tags and a note."""

    __tablename__ = "episodes"

    id: Mapped[int] = mapped_column(primary_key=True)
    dataset_id: Mapped[int] = mapped_column(ForeignKey("datasets.id", ondelete="CASCADE"))
    index: Mapped[int] = mapped_column(Integer)
    length: Mapped[int] = mapped_column(Integer, default=0)
    seed: Mapped[int | None] = mapped_column(BigInteger, nullable=True)  # seeds are uint32
    outcome_auto: Mapped[str | None] = mapped_column(String(8), nullable=True)
    outcome_manual: Mapped[str | None] = mapped_column(String(8), nullable=True)
    include: Mapped[bool] = mapped_column(Boolean, default=True)
    tags: Mapped[list[Any]] = mapped_column(default=list)
    note: Mapped[str] = mapped_column(Text, default="")
    attrs: Mapped[dict[str, Any]] = mapped_column(default=dict)
    created_at: Mapped[dt.datetime] = mapped_column(default=utcnow)

    dataset: Mapped[Dataset] = relationship(back_populates="episodes")

    __table_args__ = (UniqueConstraint("dataset_id", "index", name="uq_episode_index"),)

    @property
    def outcome(self) -> str | None:
        return self.outcome_manual or self.outcome_auto


class Policy(Archivable, Base):
    """A trained checkpoint (safetensors + JSON config under the data dir)."""

    __tablename__ = "policies"

    id: Mapped[int] = mapped_column(primary_key=True)
    name: Mapped[str] = mapped_column(String(200))
    dataset_id: Mapped[int | None] = mapped_column(
        ForeignKey("datasets.id", ondelete="SET NULL"), nullable=True
    )
    job_id: Mapped[int | None] = mapped_column(
        ForeignKey("jobs.id", ondelete="SET NULL"), nullable=True
    )
    preset: Mapped[str] = mapped_column(String(32), default="")
    config: Mapped[dict[str, Any]] = mapped_column(default=dict)
    checkpoint_path: Mapped[str | None] = mapped_column(String(500), nullable=True)
    step: Mapped[int] = mapped_column(Integer, default=0)
    metrics: Mapped[dict[str, Any]] = mapped_column(default=dict)
    # the WorldConfig of its training data: evaluations default to it
    world: Mapped[dict[str, Any] | None] = mapped_column(nullable=True)
    created_at: Mapped[dt.datetime] = mapped_column(default=utcnow)


class EvalRun(Archivable, Base):
    """An evaluation of one policy (or the scripted baseline) over seeded trials."""

    __tablename__ = "eval_runs"

    id: Mapped[int] = mapped_column(primary_key=True)
    policy_id: Mapped[int | None] = mapped_column(
        ForeignKey("policies.id", ondelete="SET NULL"), nullable=True
    )
    baseline: Mapped[str | None] = mapped_column(String(32), nullable=True)
    job_id: Mapped[int | None] = mapped_column(
        ForeignKey("jobs.id", ondelete="SET NULL"), nullable=True
    )
    n_trials: Mapped[int] = mapped_column(Integer)
    seed: Mapped[int] = mapped_column(Integer, default=0)
    params: Mapped[dict[str, Any]] = mapped_column(default=dict)
    summary: Mapped[dict[str, Any]] = mapped_column(default=dict)
    # the WorldConfig the trials ran in
    world: Mapped[dict[str, Any] | None] = mapped_column(nullable=True)
    created_at: Mapped[dt.datetime] = mapped_column(default=utcnow)

    trials: Mapped[list[EvalTrial]] = relationship(
        back_populates="run", cascade="all, delete-orphan", order_by="EvalTrial.index"
    )


class EvalTrial(Base):
    """One rollout; its full record (trajectory, predicted chunks) is an artifact file."""

    __tablename__ = "eval_trials"

    id: Mapped[int] = mapped_column(primary_key=True)
    run_id: Mapped[int] = mapped_column(ForeignKey("eval_runs.id", ondelete="CASCADE"))
    index: Mapped[int] = mapped_column(Integer)
    seed: Mapped[int] = mapped_column(BigInteger)  # SeedSequence's uint32: past int4
    outcome: Mapped[str | None] = mapped_column(String(8), nullable=True)
    box_pose: Mapped[list[Any]] = mapped_column(default=list)
    metrics: Mapped[dict[str, Any]] = mapped_column(default=dict)
    artifact_path: Mapped[str | None] = mapped_column(String(500), nullable=True)

    run: Mapped[EvalRun] = relationship(back_populates="trials")

    __table_args__ = (UniqueConstraint("run_id", "index", name="uq_trial_index"),)


class Study(Base):
    """A named grid of datasets x policies x evaluation runs, as in the paper's tables."""

    __tablename__ = "studies"

    id: Mapped[int] = mapped_column(primary_key=True)
    name: Mapped[str] = mapped_column(String(200), unique=True)
    description: Mapped[str] = mapped_column(Text, default="")
    config: Mapped[dict[str, Any]] = mapped_column(default=dict)  # the StudyDefinition
    cancel_requested: Mapped[bool] = mapped_column(Boolean, default=False)
    created_at: Mapped[dt.datetime] = mapped_column(default=utcnow)


def listed(model: type[ArchivableT], archived: bool = False) -> Select[tuple[ArchivableT]]:
    """`model`'s rows newest first, the archived ones only when `archived` asks for them."""
    stmt = select(model).order_by(model.id.desc())  # type: ignore[attr-defined]
    return stmt if archived else stmt.where(model.archived_at.is_(None))
