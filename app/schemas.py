"""API schemas (XCreate / XPublic families).

Request bodies are strict (`{"include": 0}` or `{"seed": false}` is a 422, not a coercion) as
far as JSON Schema is: an integer may be written 3.0. A job submission is a union discriminated
on `kind`, generated from control/job_kinds.py, so the OpenAPI shows every kind's params.
"""

from __future__ import annotations

import datetime as dt
import types
import typing
from typing import Annotated, Any, Literal, Union

from fastapi import Path
from pydantic import BaseModel, ConfigDict, Field, create_model, model_validator

from control.datasets import SubsetMode
from control.db import ROW_ID_MAX
from control.job_kinds import JOB_KINDS, DatasetName, JobParams
from control.results import DatasetStats
from control.vocab import OutcomeLabel
from control.world import WorldConfig

STRICT = ConfigDict(extra="forbid", strict=True)
RowId = Annotated[int, Field(ge=1, le=ROW_ID_MAX)]
PathId = Annotated[int, Path(ge=1, le=ROW_ID_MAX)]  # an id in a URL path


def _int_only(annotation: Any) -> bool:
    """`int` or `int | None`, not a type that also takes floats."""
    if typing.get_origin(annotation) is Annotated:
        return _int_only(typing.get_args(annotation)[0])
    if typing.get_origin(annotation) in (Union, types.UnionType):
        args = [a for a in typing.get_args(annotation) if a is not type(None)]
        return len(args) == 1 and _int_only(args[0])
    return annotation is int


def integral_floats_as_ints(cls: type[BaseModel], data: Any) -> Any:
    """JSON Schema's `integer` includes 3.0; strict pydantic does not: convert those only."""
    if not isinstance(data, dict):
        return data
    ints = {name for name, f in cls.model_fields.items() if _int_only(f.annotation)}
    return {
        k: int(v) if k in ints and isinstance(v, float) and v.is_integer() else v
        for k, v in data.items()
    }


class StrictBody(BaseModel):
    """A request body: no extra fields, no coercion beyond JSON Schema's own."""

    model_config = STRICT

    @model_validator(mode="before")
    @classmethod
    def _json_integers(cls, data: Any) -> Any:
        return integral_floats_as_ints(cls, data)


def strict_params(schema: type[JobParams]) -> type[JobParams]:
    """The kind's params model, strict: the API takes JSON types as they are."""
    return type(
        schema.__name__,
        (schema,),
        {
            "model_config": ConfigDict(strict=True),
            "__doc__": schema.__doc__,
            "__module__": __name__,
            "_json_integers": model_validator(mode="before")(classmethod(integral_floats_as_ints)),
        },
    )


def _needs_params(schema: type[JobParams]) -> bool:
    return any(f.is_required() for f in schema.model_fields.values())


def job_submission(kind: str, schema: type[JobParams]) -> type[BaseModel]:
    params = strict_params(schema)
    default = ... if _needs_params(schema) else Field(default_factory=params)
    return create_model(
        f"{schema.__name__.removesuffix('Params')}Job",
        __config__=STRICT,
        __doc__=schema.__doc__,
        kind=(Literal[kind], ...),
        params=(params, default),
    )


JOB_SUBMISSIONS = tuple(job_submission(k, s) for k, s in JOB_KINDS.items())
JobCreate = Annotated[Union[JOB_SUBMISSIONS], Field(discriminator="kind")]  # noqa: UP007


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
    waiting: str | None = Field(default=None, description="why a queued job has not started")


def job_public(job: Any, full: bool, waiting: str | None = None) -> JobPublic:
    """A job as the API shows it; a caller without the token sees only the last line of a
    failed job's traceback (no server paths). `waiting`: JobQueue.waiting's words for it."""
    out = JobPublic.model_validate(job)
    out.waiting = waiting
    if not full and out.error:
        out.error = out.error.strip().splitlines()[-1] if out.error.strip() else ""
    return out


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


def _absent_by_default(schema: dict[str, Any]) -> None:
    schema.pop("default", None)


def optional(**kwargs: Any) -> Any:
    """A field that may be left out but is never null (the DB column is NOT NULL): the model
    holds None when it is absent and the route looks at `model_fields_set` only."""
    return Field(default=None, json_schema_extra=_absent_by_default, **kwargs)


class EpisodeFramesPublic(BaseModel):
    """The camera frames an episode has (none: a state-only dataset), one per policy-rate knot,
    served one at a time by GET /api/episodes/{id}/frames/{camera}/{index}.png."""

    cameras: list[str]
    frames: int
    height: int | None
    width: int | None


class EpisodeLabels(StrictBody):
    """A label edit; absent fields are left as they are. outcome_manual=null clears the
    manual label; include, tags and note are never null."""

    outcome_manual: OutcomeLabel | None = None
    include: bool = optional()
    tags: list[Annotated[str, Field(min_length=1, max_length=40)]] = optional(max_length=32)
    note: str = optional(max_length=5000)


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
    archived: bool = False  # kept, but out of the lists (app/routes/lifecycle.py)


class DatasetDetail(DatasetPublic):
    episodes: list[EpisodePublic]


class SubsetCreate(StrictBody):
    """A subset view: the first or a random N of the parent's included episodes (no copy)."""

    name: DatasetName
    n: int = Field(ge=1, le=1_000_000)
    mode: SubsetMode = "first"
    seed: int = Field(default=0, ge=0, le=2**31 - 1)
