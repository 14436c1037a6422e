"""Job kinds, one schema each: the single source of the API's validation, the worker's
handler registry (`worker/runner.py` maps every kind here to its handler; a test checks the
two agree) and the CLI verbs (`worker/cli_jobs.py` builds its options from these fields, so
defaults and help live here once). The web app validates with these models and never imports
the worker; the worker re-validates with the same models before running a job."""

from __future__ import annotations

from typing import Annotated, Any, ClassVar, Literal

from pydantic import (
    BaseModel,
    ConfigDict,
    Field,
    StringConstraints,
    ValidationInfo,
    field_validator,
    model_validator,
)

from control.db import ROW_ID_MAX
from control.policy_config import ConfigError, PresetName, make_config
from control.world import DEFAULT_WORLD, WorldConfig, WorldName, resolve_world, set_fields


def cli(*flags: str) -> dict[str, Any]:
    """Extra short CLI spellings of a field (the long `--field-name` always exists)."""
    return {"cli": list(flags)}


class JobParams(BaseModel):
    """Base: unknown fields are errors, so a typo in a form is reported, not ignored.

    `references` maps a field to the table its id must exist in; the API checks them so that
    an unknown id is a 422 naming the field rather than a job that fails later.
    """

    model_config = ConfigDict(extra="forbid", allow_inf_nan=False)
    kind: ClassVar[str] = ""
    cli_verb: ClassVar[tuple[str, ...]] = ()  # e.g. ("datasets", "generate"); () = no CLI verb
    references: ClassVar[dict[str, str]] = {}
    creates_dataset: ClassVar[bool] = False
    # a person watches it live (teleop, replay, the cell): it runs on `app serve`'s session
    # slots, never behind a batch job (control/queue.py, app/serve.py)
    interactive: ClassVar[bool] = False


class NoopParams(JobParams):
    """Sleep for `seconds`, reporting progress `steps` times; `fail` raises at the end."""

    kind: ClassVar[str] = "noop"

    seconds: float = Field(default=2.0, ge=0, le=3600)
    steps: int = Field(default=10, ge=1, le=10_000)
    fail: bool = False


class SelftestParams(JobParams):
    """Import the heavy stack (torch, pinocchio, pybullet, viser) and exercise each once."""

    kind: ClassVar[str] = "selftest"


DatasetName = Annotated[
    str,
    StringConstraints(strip_whitespace=True),  # unique regardless of case (control/queue.py)
    Field(min_length=1, max_length=200, pattern=r"^[A-Za-z0-9][A-Za-z0-9_.\- ]*$"),
]
Seed = Annotated[int, Field(ge=0, le=2**31 - 1)]

GRIP_DOC = "finger force limit (N) per finger, set on top of the named world"
# Perturbation noise low-pass (s) that studies and the Datasets form use: keeps the drift,
# removes the 100 Hz jitter that drops a compliant 9 N grasp (docs/WORLD.md). A job row without
# `smoothing_s` ran unfiltered, so the job's own default stays 0.
OU_SMOOTHING_S = 0.25
WORLD_SET_DOC = 'world fields set on top of the named world, e.g. {"gripper.pad_friction": 0.8}'


class WorldChoice(BaseModel):
    """A named world (control/world.py) and fields set on top of it."""

    world: WorldName = Field(default=DEFAULT_WORLD, description="named world")
    grip_force_n: float | None = Field(
        default=None, ge=5.0, le=50.0, description=GRIP_DOC, json_schema_extra=cli("--grip-force")
    )
    world_set: dict[str, Any] = Field(default_factory=dict, description=WORLD_SET_DOC)

    @field_validator("world_set")
    @classmethod
    def _world_fields_apply(cls, value: dict[str, Any], info: ValidationInfo) -> dict[str, Any]:
        resolve_world(info.data.get("world", DEFAULT_WORLD), value)  # ValueError names the key
        return value

    def resolved_world(self, cameras: dict[str, Any] | None = None) -> WorldConfig:
        """The world these params choose; `cameras` (CameraWorld fields) adds images."""
        fields = dict(self.world_set)
        if self.grip_force_n is not None:
            fields["gripper.finger_force_n"] = self.grip_force_n
        for key, value in (cameras or {}).items():
            fields[f"cameras.{key}"] = value
        return resolve_world(self.world, fields)


class GenerateDemosParams(JobParams, WorldChoice):
    """Scripted demonstrations from the task distribution into a new `scripted` dataset."""

    kind: ClassVar[str] = "generate_demos"
    cli_verb: ClassVar[tuple[str, ...]] = ("datasets", "generate")
    creates_dataset: ClassVar[bool] = True

    name: DatasetName
    n_episodes: int = Field(default=20, ge=1, le=10_000, json_schema_extra=cli("--n"))
    seed: Seed = 0
    distribution: Literal["train", "eval"] = "train"
    image_size: int = Field(default=96, ge=16, le=512)
    obs_mode: Literal["state", "image"] = "state"
    processes: int = Field(default=1, ge=1, le=16)

    def dataset_world(self) -> WorldConfig:
        """The world stored on the dataset: cameras only when images are recorded."""
        cams = None
        if self.obs_mode == "image":
            cams = {"width": self.image_size, "height": self.image_size}
        return self.resolved_world(cams)


class PerturbDatasetParams(JobParams):
    """Ornstein-Uhlenbeck perturbation of a dataset's transport phase, regenerated in the
    source dataset's world (docs/ARCHITECTURE.md)."""

    kind: ClassVar[str] = "perturb_dataset"
    cli_verb: ClassVar[tuple[str, ...]] = ("datasets", "perturb")
    references: ClassVar[dict[str, str]] = {"source_dataset_id": "datasets"}
    creates_dataset: ClassVar[bool] = True

    source_dataset_id: int = Field(ge=1, le=ROW_ID_MAX, json_schema_extra=cli("--source"))
    name: DatasetName
    eta: float = Field(ge=0.0, le=0.1, description="OU diffusion coefficient")
    alpha: float = Field(default=0.01, ge=0.0, le=10.0, description="OU mean reversion")
    seed: Seed = 0
    max_retries: int = Field(default=5, ge=0, le=50)
    arm: Literal["both", "left", "right"] = "both"
    smoothing_s: float = Field(
        default=0.0, ge=0.0, le=5.0,
        description=f"s, time constant of the low-pass on the noise path (0: unfiltered; "
        f"studies and the Datasets form use {OU_SMOOTHING_S})",
    )  # fmt: skip


class TrainPolicyParams(JobParams):
    """Diffusion Policy training on a dataset's included episodes (control/policy_config.py
    documents the presets; `overrides` are dotted config paths, e.g. {"train.num_steps": 500})."""

    kind: ClassVar[str] = "train_policy"
    cli_verb: ClassVar[tuple[str, ...]] = ("train",)
    references: ClassVar[dict[str, str]] = {"dataset_id": "datasets"}

    dataset_id: int = Field(ge=1, le=ROW_ID_MAX, json_schema_extra=cli("--dataset"))
    name: str = Field(default="", max_length=200)
    preset: PresetName = "smoke"
    overrides: dict[str, Any] = Field(
        default_factory=dict,
        description="config overrides, e.g. train.num_steps=500",
        json_schema_extra=cli("--set"),
    )

    @field_validator("overrides")
    @classmethod
    def _overrides_apply(cls, value: dict[str, Any], info: ValidationInfo) -> dict[str, Any]:
        try:
            make_config(info.data.get("preset", "smoke"), value)
        except ConfigError as err:
            raise ValueError(str(err)) from err
        return value


PAGE_DOC = (
    "end the session once its page has sent no heartbeat for this long (and no viser client "
    "is connected); armed by the first heartbeat, so a session opened without a page keeps "
    "only its idle timeout"
)


class TeleopSessionParams(JobParams, WorldChoice):
    """A live teleop session: a viser server on a free port of CLAB_TELEOP_PORT_RANGE."""

    kind: ClassVar[str] = "teleop_session"
    interactive: ClassVar[bool] = True

    distribution: Literal["train", "eval"] = "train"
    seed: Seed = 0
    idle_timeout_s: float = Field(default=900.0, ge=2.0, le=86_400.0)
    heartbeat_timeout_s: float = Field(default=15.0, ge=2.0, le=3600.0, description=PAGE_DOC)
    cameras: bool = True
    camera_hz: float = Field(default=5.0, ge=0.0, le=30.0)
    image_size: int = Field(default=96, ge=16, le=256)
    dataset_name: DatasetName = "teleop"


class TeleopReplayParams(JobParams):
    """Replay one stored episode or evaluation trial in a viser view (slider, play, speed)."""

    kind: ClassVar[str] = "teleop_replay"
    interactive: ClassVar[bool] = True
    references: ClassVar[dict[str, str]] = {
        "episode_id": "episodes", "trial_id": "eval_trials", "session_job_id": "jobs",
    }  # fmt: skip

    episode_id: int | None = Field(default=None, ge=1, le=ROW_ID_MAX)
    trial_id: int | None = Field(default=None, ge=1, le=ROW_ID_MAX)
    session_job_id: int | None = Field(
        default=None, ge=1, le=ROW_ID_MAX, description="a hardware_session job: its LCM log"
    )
    idle_timeout_s: float = Field(default=600.0, ge=2.0, le=86_400.0)
    heartbeat_timeout_s: float = Field(default=15.0, ge=2.0, le=3600.0, description=PAGE_DOC)

    @model_validator(mode="after")
    def _exactly_one(self) -> TeleopReplayParams:
        given = [self.episode_id, self.trial_id, self.session_job_id]
        if sum(v is not None for v in given) != 1:
            raise ValueError("give exactly one of episode_id, trial_id and session_job_id")
        return self


class EvaluateParams(JobParams):
    """Seeded rollouts of a trained policy (policy_id) or the scripted baseline, in the
    policy's training world unless a world is named."""

    kind: ClassVar[str] = "evaluate"
    cli_verb: ClassVar[tuple[str, ...]] = ("evaluate",)
    references: ClassVar[dict[str, str]] = {"policy_id": "policies"}

    policy_id: int | None = Field(
        default=None, ge=1, le=ROW_ID_MAX, json_schema_extra=cli("--policy")
    )
    baseline: Literal["scripted"] | None = None
    n_trials: int = Field(default=20, ge=1, le=2000, json_schema_extra=cli("--trials"))
    seed: Seed = 0
    processes: int = Field(default=1, ge=1, le=16)
    distribution: Literal["eval", "train"] = "eval"
    max_duration_s: float = Field(default=40.0, gt=0, le=600, json_schema_extra=cli("--time-limit"))
    num_inference_steps: int | None = Field(
        default=None, ge=1, le=100, description="DDIM steps (default: the checkpoint's)",
        json_schema_extra=cli("--inference-steps"),
    )  # fmt: skip
    world: WorldName | None = Field(
        default=None, description="named world; empty: the policy's training world"
    )
    grip_force_n: float | None = Field(
        default=None, ge=5.0, le=50.0, description=GRIP_DOC,
        json_schema_extra=cli("--grip-force"),
    )  # fmt: skip
    world_set: dict[str, Any] = Field(default_factory=dict, description=WORLD_SET_DOC)
    execution: Literal["plain", "project", "guide"] = Field(
        default="plain",
        description="how predicted chunks become commands while both grippers hold the box: "
        "as predicted, projected onto the grasp constraint (analytic IK), or sampled with "
        "constraint guidance",
    )
    leader: Literal["left", "right", "symmetric"] = Field(
        default="left",
        description="project: the arm that keeps its prediction (symmetric: both move half-way)",
    )
    project_interpolation: bool = Field(
        default=False,
        description="project: also project the physics-rate first-order-hold commands "
        "between knots",
    )
    guidance_scale: float = Field(
        default=0.01, ge=0.0, le=10.0,
        description="guide: gradient step on the normalized predicted clean actions",
    )  # fmt: skip
    guidance_schedule: Literal["all", "late", "last"] = Field(
        default="all", description="guide: denoising steps guided (late: the second half)"
    )

    @model_validator(mode="after")
    def _one_policy(self) -> EvaluateParams:
        if (self.policy_id is None) == (self.baseline is None):
            raise ValueError("policy_id: give exactly one of policy_id or baseline")
        if self.execution == "guide" and self.baseline is not None:
            raise ValueError("execution: guidance needs a trained policy (policy_id)")
        resolve_world(self.world or DEFAULT_WORLD, self.world_set)
        return self

    def evaluation_world(self, training_world: WorldConfig | None) -> WorldConfig:
        """The world to evaluate in: the named one, else the policy's training world (else
        the default), with `grip_force_n` and `world_set` on top; no cameras (the rollout
        adds the ones its policy consumes)."""
        fields = dict(self.world_set)
        if self.grip_force_n is not None:
            fields["gripper.finger_force_n"] = self.grip_force_n
        if self.world is not None or training_world is None:
            base = resolve_world(self.world or DEFAULT_WORLD)
        else:
            base = training_world
        if fields:
            base = set_fields(base, fields)
        return base.with_cameras(None)


class AnalyzeRunParams(JobParams):
    """Curvature of the constraint manifold at every held knot of a run, and its statistics."""

    kind: ClassVar[str] = "analyze_run"
    cli_verb: ClassVar[tuple[str, ...]] = ("analyze",)
    references: ClassVar[dict[str, str]] = {"run_id": "eval_runs"}

    run_id: int = Field(ge=1, le=ROW_ID_MAX, json_schema_extra=cli("--run"))
    n_boot: int = Field(default=1000, ge=100, le=100_000)
    n_perm: int = Field(default=999, ge=99, le=100_000)
    seed: Seed = 0
    kde_scale: Literal["linear", "log"] = "linear"


LcmSuffix = Annotated[str, Field(min_length=1, max_length=40, pattern=r"^[A-Za-z0-9_]+$")]


class HardwareSessionParams(JobParams):
    """A session with the cell over Drake's LCM drivers (docs/HARDWARE.md): connect, hold the
    measured pose, report status live, log the bus; cancelling it is the dashboard's e-stop."""

    kind: ClassVar[str] = "hardware_session"
    interactive: ClassVar[bool] = True  # every mode has a person at the cell
    references: ClassVar[dict[str, str]] = {"policy_id": "policies"}

    mode: Literal["hold", "teleop", "rollout"] = Field(
        default="hold",
        description="hold the measured pose; browser teleop (viser, dead-man enable) recording "
        "into a hardware dataset; or policy rollouts as a hand-labelled evaluation run",
    )
    lcm_url: str = Field(default="", max_length=300, description="the drivers' LCM URL")
    suffix_left: LcmSuffix = "_LEFT"
    suffix_right: LcmSuffix = "_RIGHT"
    simulated: bool = Field(
        default=False, description="simulated drivers inside the worker (memq://, no network)"
    )
    world: WorldName = Field(default=DEFAULT_WORLD, description="world of the simulated cell")
    status_timeout_ms: float = Field(default=50.0, ge=10.0, le=100.0)
    velocity_scale: float = Field(default=1.0, gt=0.0, le=1.0)
    realtime_priority: int | None = Field(default=None, ge=1, le=99)
    max_duration_s: float = Field(default=3600.0, ge=1.0, le=86_400.0)
    # longer than teleop's: hold and rollout have no viser client to cover a background tab,
    # whose timers Chrome slows to one a minute; a closed page still ends it in seconds
    heartbeat_timeout_s: float = Field(default=90.0, ge=2.0, le=3600.0, description=PAGE_DOC)
    # teleop
    dataset_name: DatasetName = "hardware-teleop"
    teleop_hz: float = Field(default=200.0, ge=50.0, le=200.0, description="control ticks/s")
    deadman_ms: float = Field(
        default=500.0, ge=100.0, le=2000.0, description="hold this long after the last refresh"
    )
    # rollout
    policy_id: int | None = Field(default=None, ge=1, le=ROW_ID_MAX)
    baseline: Literal["scripted"] | None = None
    n_trials: int = Field(default=10, ge=1, le=500)
    seed: Seed = 0
    trial_time_s: float = Field(default=30.0, gt=0.0, le=600.0)
    trial_pause_s: float = Field(
        default=10.0, ge=0.0, le=600.0, description="between trials: time to place the box"
    )

    @model_validator(mode="after")
    def _consistent(self) -> HardwareSessionParams:
        if self.suffix_left == self.suffix_right:
            raise ValueError("suffix_right: the two arms need different channel suffixes")
        if self.simulated and self.lcm_url:
            raise ValueError("lcm_url: the simulated cell runs in-process (memq://); leave empty")
        if self.mode == "rollout" and (self.policy_id is None) == (self.baseline is None):
            raise ValueError("policy_id: a rollout needs exactly one of policy_id and baseline")
        return self


def hardware_log_name(job_id: int) -> str:
    """Where a hardware session's LCM log lives, relative to the data dir."""
    return f"hardware/session_{job_id:06d}.lcmlog"


def hardware_series_name(job_id: int) -> str:
    """Where the worker writes a hardware session's time series (decoded from its log) for the
    replay page's plots, relative to the data dir."""
    return f"hardware/session_{job_id:06d}.series.json"


class StudySubsetsParams(JobParams):
    """A study's nested subsets: from the source episodes that survived at every level, one
    seeded permutation; each size takes its first `size` episodes at every level
    (control/studies.py)."""

    kind: ClassVar[str] = "study_subsets"

    name: DatasetName  # the study's name: subsets are "<name>-<size>-<level>"
    sizes: list[Annotated[int, Field(ge=1, le=10_000)]] = Field(min_length=1)
    levels: list[str] = Field(min_length=1)
    level_dataset_ids: list[Annotated[int, Field(ge=1, le=2**31 - 1)]] = Field(min_length=1)
    seed: Seed = 0

    @model_validator(mode="after")
    def _one_dataset_per_level(self) -> StudySubsetsParams:
        if len(self.levels) != len(self.level_dataset_ids):
            raise ValueError("level_dataset_ids: one dataset per level")
        return self


OFFSET_FAMILIES = ("stretch", "squeeze", "sideways", "twist")
OFFSET_MODES = ("abrupt", "drift")


def _names(value: str, allowed: tuple[str, ...], field: str) -> str:
    """A comma-separated subset of `allowed` (the CLI's spelling of a list), normalised."""
    names = [v.strip() for v in value.split(",") if v.strip()]
    bad = [v for v in names if v not in allowed]
    if bad or not names:
        raise ValueError(f"{field}: choose from {list(allowed)}, comma-separated; got {value!r}")
    return ",".join(dict.fromkeys(names))


class CalibrateGraspParams(JobParams, WorldChoice):
    """Grasp calibration: seeded scripted carries with a mid-air relative-pose offset of the
    right gripper (families x modes x magnitudes), with failure rates, Wilson intervals and
    the internal force per offset (worker/evaluation/calibration.py, docs/WORLD.md)."""

    kind: ClassVar[str] = "calibrate_grasp"
    cli_verb: ClassVar[tuple[str, ...]] = ("calibrate",)

    families: str = Field(default="stretch", description=f"comma-separated: {OFFSET_FAMILIES}")
    modes: str = Field(default="abrupt", description=f"comma-separated: {OFFSET_MODES}")
    max_offset_cm: float = Field(default=4.0, gt=0.0, le=10.0, description="largest offset, cm")
    n_magnitudes: int = Field(default=5, ge=2, le=11, description="0 .. max, evenly, zero included")
    deg_per_cm: float = Field(default=2.0, ge=0.0, le=10.0, description="rotation per cm of offset")
    n_seeds: int = Field(default=10, ge=1, le=500, json_schema_extra=cli("--seeds"))
    seed_start: Seed = 2000
    distribution: Literal["eval", "train"] = "eval"

    @field_validator("families")
    @classmethod
    def _families(cls, value: str) -> str:
        return _names(value, OFFSET_FAMILIES, "families")

    @field_validator("modes")
    @classmethod
    def _modes(cls, value: str) -> str:
        return _names(value, OFFSET_MODES, "modes")

    def magnitudes(self) -> list[tuple[float, float]]:
        """(offset m, rotation deg) per magnitude, from zero to the largest."""
        step = self.max_offset_cm / (self.n_magnitudes - 1)
        cm = [round(i * step, 6) for i in range(self.n_magnitudes)]
        return [(c / 100.0, c * self.deg_per_cm) for c in cm]


LEROBOT_TASK = "Lift the box with both arms and place it on the shelf."
DataDirPath = Annotated[
    str, Field(min_length=1, max_length=500, pattern=r"^[A-Za-z0-9_.][A-Za-z0-9_.\-/ ]*$")
]


class ExportLerobotParams(JobParams):
    """A dataset's included episodes as a LeRobot v3 dataset (docs/specs/lerobot_v3.md), a
    folder and a zip of it under <data dir>/exports/ (the dataset page links the zip)."""

    kind: ClassVar[str] = "export_lerobot"
    cli_verb: ClassVar[tuple[str, ...]] = ("datasets", "export-lerobot")
    references: ClassVar[dict[str, str]] = {"dataset_id": "datasets"}

    dataset_id: int = Field(ge=1, le=ROW_ID_MAX, json_schema_extra=cli("--dataset"))
    video_codec: Literal["lossless", "h264"] = Field(
        default="lossless",
        description="camera MP4s: lossless H.264 RGB (exact round trip) or H.264 yuv420p "
        "(plays in browsers, lossy)",
    )
    task: str = Field(default=LEROBOT_TASK, min_length=1, max_length=500)


class ImportLerobotParams(JobParams):
    """A LeRobot v3 dataset (a folder or .zip under the data dir) into a new `imported`
    dataset; the layout is checked first and every problem named."""

    kind: ClassVar[str] = "import_lerobot"
    cli_verb: ClassVar[tuple[str, ...]] = ("datasets", "import-lerobot")
    creates_dataset: ClassVar[bool] = True

    name: DatasetName
    source: DataDirPath = Field(description="path relative to the data dir: folder or .zip")
    world: WorldName = Field(
        default=DEFAULT_WORLD, description="world stored on the dataset when the export has none"
    )

    @field_validator("source")
    @classmethod
    def _inside_data_dir(cls, value: str) -> str:
        if ".." in value.split("/"):
            raise ValueError("source: a path inside the data dir, without '..'")
        return value


class ExportEpisodeVideoParams(JobParams):
    """One episode's camera frames as an MP4 (cameras side by side, H.264, plays in browsers)."""

    kind: ClassVar[str] = "export_episode_video"
    references: ClassVar[dict[str, str]] = {"episode_id": "episodes"}

    episode_id: int = Field(ge=1, le=ROW_ID_MAX)


JOB_KINDS: dict[str, type[JobParams]] = {
    p.kind: p
    for p in (
        NoopParams,
        SelftestParams,
        GenerateDemosParams,
        PerturbDatasetParams,
        TrainPolicyParams,
        TeleopSessionParams,
        TeleopReplayParams,
        EvaluateParams,
        AnalyzeRunParams,
        HardwareSessionParams,
        StudySubsetsParams,
        ExportLerobotParams,
        ImportLerobotParams,
        ExportEpisodeVideoParams,
        CalibrateGraspParams,
    )
}

# the kinds `app serve` runs on its session slots (JobParams.interactive)
INTERACTIVE_KINDS: frozenset[str] = frozenset(k for k, p in JOB_KINDS.items() if p.interactive)
