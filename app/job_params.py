"""Per-kind parameter schemas. The API validates here, so the web app never imports the heavy
worker stack; the worker re-validates with the same models before running a job."""

from __future__ import annotations

from pydantic import BaseModel, ConfigDict, Field


class JobParams(BaseModel):
    """Base: unknown fields are errors, so a typo in a form is reported, not ignored."""

    model_config = ConfigDict(extra="forbid")


class NoopParams(JobParams):
    """Sleep for `seconds`, reporting progress `steps` times; `fail` raises at the end."""

    seconds: float = Field(default=2.0, ge=0, le=3600)
    steps: int = Field(default=10, ge=1, le=10_000)
    fail: bool = False


class SelftestParams(JobParams):
    """Import the heavy stack (torch, pinocchio, pybullet, viser) and exercise each once."""


JOB_PARAMS: dict[str, type[JobParams]] = {
    "noop": NoopParams,
    "selftest": SelftestParams,
}
