"""API schemas (XCreate / XPublic families)."""

from __future__ import annotations

import datetime as dt
from typing import Annotated, Any

from pydantic import BaseModel, ConfigDict, Field

from control.datasets import SubsetMode
from control.results import DatasetStats
from control.vocab import OutcomeLabel
from control.world import WorldConfig


class JobCreate(BaseModel):
    model_config = ConfigDict(extra="forbid")

    kind: str = Field(min_length=1, max_length=64)
    params: dict[str, Any] = Field(default_factory=dict)


class JobPublic(BaseModel):
    model_config = ConfigDict(from_attributes=True)

    id: int
    kind: str
    params: dict[str, Any]
    state: str
    progress: float
    message: str
    result: dict[str, Any] | None
    live: dict[str, Any] | None
    error: str | None
    attempts: int
    max_attempts: int
    cancel_requested: bool
    last_worker: str | None
    created_at: dt.datetime
    started_at: dt.datetime | None
    finished_at: dt.datetime | None


class JobList(BaseModel):
    jobs: list[JobPublic]
    total: int


class Health(BaseModel):
    status: str
    db: str
    queued: int
    running: int


class EpisodePublic(BaseModel):
    model_config = ConfigDict(from_attributes=True)

    id: int
    dataset_id: int
    index: int
    length: int
    seed: int | None
    outcome_auto: str | None
    outcome_manual: str | None
    outcome: str | None
    include: bool
    tags: list[str]
    note: str
    attrs: dict[str, Any]


class EpisodeLabels(BaseModel):
    """A label edit; absent fields are left as they are. outcome_manual=None clears it."""

    model_config = ConfigDict(extra="forbid")

    outcome_manual: OutcomeLabel | None = None
    include: bool | None = None
    tags: list[Annotated[str, Field(min_length=1, max_length=40)]] | None = Field(
        default=None, max_length=32
    )
    note: str | None = Field(default=None, max_length=5000)


class DatasetPublic(BaseModel):
    model_config = ConfigDict(from_attributes=True)

    id: int
    name: str
    kind: str
    parent_id: int | None
    job_id: int | None
    params: dict[str, Any]
    stats: DatasetStats
    world: WorldConfig | None
    created_at: dt.datetime
    n_episodes: int = 0


class DatasetDetail(DatasetPublic):
    episodes: list[EpisodePublic]


class SubsetCreate(BaseModel):
    """A subset view: the first or a random N of the parent's included episodes (no copy)."""

    model_config = ConfigDict(extra="forbid")

    name: str = Field(min_length=1, max_length=200, pattern=r"^[A-Za-z0-9][A-Za-z0-9_.\- ]*$")
    n: int = Field(ge=1)
    mode: SubsetMode = "first"
    seed: int = Field(default=0, ge=0)
