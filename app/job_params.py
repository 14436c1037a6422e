"""Per-kind parameter schemas. The API validates here, so the web app never imports the heavy
worker stack; the worker re-validates with the same models before running a job."""

from __future__ import annotations

from typing import Annotated, Any, ClassVar, Literal

from pydantic import (
    BaseModel,
    ConfigDict,
    Field,
    ValidationInfo,
    field_validator,
    model_validator,
)


class JobParams(BaseModel):
    """Base: unknown fields are errors, so a typo in a form is reported, not ignored.

    `references` maps a field to the table its id must exist in; the API checks them so that
    an unknown id is a 422 naming the field rather than a job that fails later.
    """

    model_config = ConfigDict(extra="forbid")
    references: ClassVar[dict[str, str]] = {}
    creates_dataset: ClassVar[bool] = False


class NoopParams(JobParams):
    """Sleep for `seconds`, reporting progress `steps` times; `fail` raises at the end."""

    seconds: float = Field(default=2.0, ge=0, le=3600)
    steps: int = Field(default=10, ge=1, le=10_000)
    fail: bool = False


class SelftestParams(JobParams):
    """Import the heavy stack (torch, pinocchio, pybullet, viser) and exercise each once."""


DatasetName = Annotated[
    str, Field(min_length=1, max_length=200, pattern=r"^[A-Za-z0-9][A-Za-z0-9_.\- ]*$")
]


GRIP_DOC = "finger force limit (N) of the simulated grippers (worker/sim/gripper.py)"


class GenerateDemosParams(JobParams):
    """Scripted demonstrations from the task distribution into a new `scripted` dataset."""

    creates_dataset: ClassVar[bool] = True

    name: DatasetName
    n_episodes: int = Field(default=20, ge=1, le=10_000)
    seed: int = Field(default=0, ge=0, le=2**31 - 1)
    distribution: Literal["train", "eval"] = "train"
    image_size: int = Field(default=96, ge=16, le=512)
    obs_mode: Literal["state", "image"] = "state"
    processes: int = Field(default=1, ge=1, le=16)
    grip_force_n: float = Field(default=9.0, ge=5.0, le=50.0, description=GRIP_DOC)


class PerturbDatasetParams(JobParams):
    """Ornstein-Uhlenbeck perturbation of a dataset's transport phase (DESIGN.md)."""

    references: ClassVar[dict[str, str]] = {"source_dataset_id": "datasets"}
    creates_dataset: ClassVar[bool] = True

    source_dataset_id: int = Field(ge=1)
    name: DatasetName
    eta: float = Field(ge=0.0, le=0.1, description="OU diffusion coefficient")
    alpha: float = Field(default=0.01, ge=0.0, le=10.0, description="OU mean reversion")
    seed: int = Field(default=0, ge=0, le=2**31 - 1)
    max_retries: int = Field(default=5, ge=0, le=50)
    arm: Literal["both", "left", "right"] = "both"


class TrainPolicyParams(JobParams):
    """Diffusion Policy training on a dataset's included episodes (worker/policy/config.py
    documents the presets; `overrides` are dotted config paths, e.g. {"train.num_steps": 500})."""

    references: ClassVar[dict[str, str]] = {"dataset_id": "datasets"}

    dataset_id: int = Field(ge=1)
    name: str = Field(default="", max_length=200)
    preset: Literal["smoke", "cpu", "paper"] = "smoke"
    overrides: dict[str, Any] = Field(default_factory=dict)

    @field_validator("overrides")
    @classmethod
    def _overrides_apply(cls, value: dict[str, Any], info: ValidationInfo) -> dict[str, Any]:
        # The config module is plain dataclasses (no torch): safe to import in the app.
        from worker.policy.config import ConfigError, make_config

        try:
            make_config(info.data.get("preset", "smoke"), value)
        except ConfigError as err:
            raise ValueError(str(err)) from err
        return value


class TeleopSessionParams(JobParams):
    """A live teleop session: a viser server on a free port of CLAB_TELEOP_PORT_RANGE."""

    distribution: Literal["train", "eval"] = "train"
    seed: int = Field(default=0, ge=0, le=2**31 - 1)
    idle_timeout_s: float = Field(default=900.0, ge=2.0, le=86_400.0)
    cameras: bool = True
    camera_hz: float = Field(default=5.0, ge=0.0, le=30.0)
    image_size: int = Field(default=96, ge=16, le=256)
    dataset_name: DatasetName = "teleop"


class TeleopReplayParams(JobParams):
    """Replay one stored episode or evaluation trial in a viser view (slider, play, speed)."""

    episode_id: int | None = Field(default=None, ge=1)
    trial_id: int | None = Field(default=None, ge=1)
    idle_timeout_s: float = Field(default=600.0, ge=2.0, le=86_400.0)

    @model_validator(mode="after")
    def _exactly_one(self) -> TeleopReplayParams:
        if (self.trial_id is None) == (self.episode_id is None):
            raise ValueError("give exactly one of episode_id and trial_id")
        return self


class EvaluateParams(JobParams):
    """Seeded rollouts of a trained policy (policy_id) or the scripted baseline."""

    references: ClassVar[dict[str, str]] = {"policy_id": "policies"}

    policy_id: int | None = Field(default=None, ge=1)
    baseline: Literal["scripted"] | None = None
    n_trials: int = Field(default=20, ge=1, le=2000)
    seed: int = Field(default=0, ge=0, le=2**31 - 1)
    processes: int = Field(default=1, ge=1, le=16)
    distribution: Literal["eval", "train"] = "eval"
    max_duration_s: float = Field(default=40.0, gt=0, le=600)
    num_inference_steps: int | None = Field(default=None, ge=1, le=100)
    grip_force_n: float | None = Field(
        default=None,
        ge=5.0,
        le=50.0,
        description=GRIP_DOC + "; empty: the world the policy's training data was recorded in",
    )

    @model_validator(mode="after")
    def _one_policy(self) -> EvaluateParams:
        if (self.policy_id is None) == (self.baseline is None):
            raise ValueError("policy_id: give exactly one of policy_id or baseline")
        return self


class AnalyzeRunParams(JobParams):
    """Curvature of the constraint manifold at every held knot of a run, and its statistics."""

    references: ClassVar[dict[str, str]] = {"run_id": "eval_runs"}

    run_id: int = Field(ge=1)
    n_boot: int = Field(default=1000, ge=100, le=100_000)
    n_perm: int = Field(default=999, ge=99, le=100_000)
    seed: int = Field(default=0, ge=0, le=2**31 - 1)
    kde_scale: Literal["linear", "log"] = "linear"


JOB_PARAMS: dict[str, type[JobParams]] = {
    "noop": NoopParams,
    "selftest": SelftestParams,
    "generate_demos": GenerateDemosParams,
    "perturb_dataset": PerturbDatasetParams,
    "train_policy": TrainPolicyParams,
    "teleop_session": TeleopSessionParams,
    "teleop_replay": TeleopReplayParams,
    "evaluate": EvaluateParams,
    "analyze_run": AnalyzeRunParams,
}
