"""Studies: the grid of dataset sizes x perturbation levels (x training seeds) as one unit.

A `StudyDefinition` (stored on the `studies` row, loadable from and savable to YAML) plans into
a graph of jobs (control/dag.py): the source (generated, or an existing dataset) -> one
perturbation per level -> one `study_subsets` job that draws the nested subsets -> per cell
`train_policy` -> `evaluate` -> `analyze_run`, and with an `execution` axis one `evaluate` ->
`analyze_run` per execution option on every cell's policy.

Semantics (docs/studies.md):
- each level perturbs the source once (eta = 0 regenerates it exactly), so every level holds
  regenerations of the same source episodes;
- sizes are nested subsets drawn with the study's seed from the source episodes that exist at
  every level (perturbation may drop some): one permutation, the first `size` of it, so two
  cells of one size differ only in noise and a bigger cell contains the smaller;
- a cell whose size exceeds the common episodes is reported short and its jobs blocked, never
  resized.

Every job carries a content key: a hash of its kind, its own params and the keys of the jobs
it depends on (names excluded). Submitting a study again (or resuming it) reuses each job
whose key already has a succeeded, queued or running job, and queues only what is missing.
"""

from __future__ import annotations

import hashlib
import json
from dataclasses import dataclass, field
from typing import Annotated, Any, Literal

import yaml
from pydantic import BaseModel, ConfigDict, Field, field_validator, model_validator
from sqlalchemy import select
from sqlalchemy.orm import Session

from control import dag
from control.job_kinds import JOB_KINDS, OU_SMOOTHING_S, DatasetName, Seed
from control.models import Dataset, Job, JobState, Study, utcnow
from control.policy_config import ConfigError, PresetName, make_config
from control.queue import dataset_name_taken, release_failed_datasets
from control.world import WorldName


class _Spec(BaseModel):
    model_config = ConfigDict(extra="forbid", allow_inf_nan=False)


class GenerateSource(_Spec):
    """Generate the source: scripted demonstrations in a named world."""

    kind: Literal["generate"] = "generate"
    n_episodes: int = Field(default=220, ge=1, le=10_000)
    seed: Seed = 0
    # the world where breaking the constraint costs the task in proportion (docs/WORLD.md)
    world: WorldName = "compliant-9N"
    processes: int = Field(default=1, ge=1, le=16)
    obs_mode: Literal["state", "image"] = "state"  # image: for image-mode presets (`paper`)
    image_size: int = Field(default=96, ge=16, le=512)  # image mode only


class DatasetSource(_Spec):
    """Use an existing dataset as the source."""

    kind: Literal["dataset"] = "dataset"
    dataset_id: int = Field(ge=1, le=2**31 - 1)


class Level(_Spec):
    name: str = Field(min_length=1, max_length=20, pattern=r"^[A-Za-z0-9_-]+$")  # no dots: paths
    eta: float = Field(ge=0.0, le=0.1)


class TrainSpec(_Spec):
    preset: PresetName = "cpu"
    overrides: dict[str, Any] = Field(default_factory=dict)
    seeds: list[Seed] = Field(default_factory=lambda: [0], min_length=1, max_length=20)

    @model_validator(mode="after")
    def _overrides_apply(self) -> TrainSpec:
        try:
            make_config(self.preset, self.overrides)
        except ConfigError as err:
            raise ValueError(f"train.overrides: {err}") from None
        return self


class EvalSpec(_Spec):
    n_trials: int = Field(default=200, ge=1, le=2000)
    seed: Seed = 0
    num_inference_steps: int | None = Field(default=None, ge=1, le=100)
    world: WorldName | None = None  # None: each policy's training world
    processes: int = Field(default=1, ge=1, le=16)
    max_duration_s: float = Field(default=40.0, gt=0, le=600)


class ExecutionSpec(_Spec):
    """One execution option of the study's `execution` axis (docs/specs/execution.md): how
    every cell's policy turns predicted chunks into commands while both grippers hold the box.
    Only the options of its mode reach the evaluate job, so a `plain` entry plans exactly the
    evaluation a study without the axis plans (same content key: it is reused)."""

    mode: Literal["plain", "project", "guide"] = "plain"
    leader: Literal["left", "right", "symmetric"] = "left"  # project
    project_interpolation: bool = False  # project
    guidance_scale: float = Field(default=0.01, ge=0.0, le=10.0)  # guide
    guidance_schedule: Literal["all", "late", "last"] = "all"  # guide
    name: str | None = Field(default=None, min_length=1, max_length=40,
                             pattern=r"^[A-Za-z0-9_+=.-]+$")  # fmt: skip

    def params(self) -> dict[str, Any]:
        """The evaluate job's params for this option ({} for plain: the defaults)."""
        if self.mode == "project":
            return {"execution": "project", "leader": self.leader,
                    "project_interpolation": self.project_interpolation}  # fmt: skip
        if self.mode == "guide":
            return {"execution": "guide", "guidance_scale": self.guidance_scale,
                    "guidance_schedule": self.guidance_schedule}  # fmt: skip
        return {}

    @property
    def label(self) -> str:
        """The option's name in node names, rows and charts (`name` when given)."""
        if self.name:
            return self.name
        if self.mode == "project":
            return f"project-{self.leader}" + ("+interp" if self.project_interpolation else "")
        if self.mode == "guide":
            return f"guide-{self.guidance_scale:g}-{self.guidance_schedule}"
        return "plain"


DEFAULT_LEVELS = [
    Level(name="L0", eta=0.0),
    Level(name="L1", eta=0.001),
    Level(name="L2", eta=0.0025),
    Level(name="L3", eta=0.005),
]


class StudyDefinition(_Spec):
    """Everything that defines a study; two equal definitions plan the same jobs."""

    name: DatasetName
    description: str = Field(default="", max_length=5000)
    source: Annotated[GenerateSource | DatasetSource, Field(discriminator="kind")] = Field(
        default_factory=GenerateSource
    )
    sizes: list[int] = Field(default_factory=lambda: [50, 100, 150, 200], min_length=1)
    levels: list[Level] = Field(default_factory=lambda: list(DEFAULT_LEVELS), min_length=1)
    alpha: float = Field(default=0.01, ge=0.0, le=10.0)
    smoothing_s: float = Field(default=OU_SMOOTHING_S, ge=0.0, le=5.0)  # noise low-pass
    seed: Seed = 0  # perturbation noise and the nested-subset draw
    max_retries: int = Field(default=5, ge=0, le=50)
    train: TrainSpec = Field(default_factory=TrainSpec)
    evaluation: EvalSpec = Field(default_factory=EvalSpec)
    analysis: bool = True
    # None: one plain evaluation per cell, planned exactly as before the axis existed
    execution: list[ExecutionSpec] | None = Field(default=None, min_length=1, max_length=12)

    @field_validator("sizes")
    @classmethod
    def _sizes(cls, v: list[int]) -> list[int]:
        if any(s < 1 or s > 10_000 for s in v) or len(set(v)) != len(v):
            raise ValueError("sizes: distinct values in [1, 10000]")
        return sorted(v)

    @field_validator("levels")
    @classmethod
    def _levels(cls, v: list[Level]) -> list[Level]:
        if len({lv.name for lv in v}) != len(v):
            raise ValueError("levels: names must be distinct")
        return v

    @field_validator("execution")
    @classmethod
    def _execution(cls, v: list[ExecutionSpec] | None) -> list[ExecutionSpec] | None:
        if v is not None:
            labels = [e.label for e in v]
            if len(set(labels)) != len(labels):
                raise ValueError(f"execution: option names must be distinct, got {labels}")
        return v

    def executions(self) -> list[tuple[str, ExecutionSpec]]:
        """(node suffix, option) per execution. The option labelled `plain` (and the one
        implicit plain option without the axis) keeps the node names a study without the axis
        has (`evaluate/50/L0/s0`): a node's name enters the keys of the jobs that take inputs
        from it, so its analysis keeps its key too and is reused. The others get "/<label>"."""
        if self.execution is None:
            return [("", ExecutionSpec())]
        return [("" if e.label == "plain" else f"/{e.label}", e) for e in self.execution]

    def to_yaml(self) -> str:
        data = self.model_dump(mode="json")
        if data.get("execution") is None:
            data.pop("execution", None)  # a file without the axis stays as it was written
        return yaml.safe_dump(data, sort_keys=False)

    @classmethod
    def from_yaml(cls, text: str) -> StudyDefinition:
        data = yaml.safe_load(text)
        if not isinstance(data, dict):
            raise ValueError("a study file is a YAML mapping")
        return cls.model_validate(data)

    @classmethod
    def stored(cls, config: dict[str, Any]) -> StudyDefinition:
        """The definition a `studies` row recorded. A row written before `smoothing_s` existed
        ran its levels unfiltered, so its absence there means 0 (not today's default), and the
        row plans the jobs, and content keys, it ran."""
        return cls.model_validate({"smoothing_s": 0.0, **config})


def cell_name(size: int, level: str) -> str:
    return f"{size}/{level}"


# -- planning --------------------------------------------------------------------------------


@dataclass
class PlannedJob:
    """One node of a study's graph; `inputs` map params to (node name, result path)."""

    name: str  # unique within the study, e.g. "train/50/L0/s0"
    kind: str
    params: dict[str, Any]
    deps: list[str] = field(default_factory=list)
    inputs: dict[str, Any] = field(default_factory=dict)
    cell: dict[str, Any] | None = None  # size, level, eta, train_seed for cell jobs
    key: str = ""


def _key(job: PlannedJob, keys: dict[str, str]) -> str:
    params = {k: v for k, v in job.params.items() if k not in ("name", "dataset_name")}
    blob = json.dumps(
        {"kind": job.kind, "params": params, "inputs": job.inputs,
         "deps": sorted(keys[d] for d in job.deps)},
        sort_keys=True, default=str,
    )  # fmt: skip
    return hashlib.sha256(blob.encode()).hexdigest()[:40]


def _ref(node: str, path: str) -> dict[str, str]:
    return {"node": node, "path": path}


def plan(defn: StudyDefinition) -> list[PlannedJob]:
    """The study's jobs in dependency order, each with its content key."""
    n = defn.name
    jobs: list[PlannedJob] = []
    src = defn.source
    if isinstance(src, GenerateSource):
        # image fields only when recording images: a state-mode source keeps its content key
        images: dict[str, Any] = {}
        if src.obs_mode == "image":
            images = {"obs_mode": "image", "image_size": src.image_size}
        jobs.append(PlannedJob("source", "generate_demos", {
            "name": f"{n}-source", "n_episodes": src.n_episodes, "seed": src.seed,
            "world": src.world, "processes": src.processes, **images}))  # fmt: skip
        source_input: dict[str, Any] = {"source_dataset_id": _ref("source", "dataset_id")}
        source_deps = ["source"]
        source_const: dict[str, Any] = {}
    else:
        source_input, source_deps = {}, []
        source_const = {"source_dataset_id": src.dataset_id}
    # only when filtered: an unfiltered level plans the job (and content key) it did before
    smoothing = {"smoothing_s": defn.smoothing_s} if defn.smoothing_s > 0 else {}
    for lv in defn.levels:
        jobs.append(PlannedJob(
            f"level/{lv.name}", "perturb_dataset",
            {"name": f"{n}-{lv.name}", "eta": lv.eta, "alpha": defn.alpha, "seed": defn.seed,
             "max_retries": defn.max_retries, **smoothing, **source_const},
            deps=list(source_deps), inputs=dict(source_input),
        ))  # fmt: skip
    jobs.append(PlannedJob(
        "subsets", "study_subsets",
        {"name": n, "sizes": defn.sizes, "levels": [lv.name for lv in defn.levels],
         "seed": defn.seed},
        deps=[f"level/{lv.name}" for lv in defn.levels],
        inputs={"level_dataset_ids": [_ref(f"level/{lv.name}", "dataset_id")
                                      for lv in defn.levels]},
    ))  # fmt: skip
    ev = defn.evaluation
    for size in defn.sizes:
        for lv in defn.levels:
            for seed in defn.train.seeds:
                cell = {"size": size, "level": lv.name, "eta": lv.eta, "train_seed": seed}
                tag = f"{size}/{lv.name}/s{seed}"
                jobs.append(PlannedJob(
                    f"train/{tag}", "train_policy",
                    {"name": f"{n} {tag}", "preset": defn.train.preset,
                     "overrides": {**defn.train.overrides, "train.seed": seed}},
                    deps=["subsets"],
                    inputs={"dataset_id": _ref("subsets", f"cells.{cell_name(size, lv.name)}")},
                    cell=cell,
                ))  # fmt: skip
                eval_params: dict[str, Any] = {
                    "n_trials": ev.n_trials,
                    "seed": ev.seed,
                    "processes": ev.processes,
                }
                if ev.num_inference_steps is not None:
                    eval_params["num_inference_steps"] = ev.num_inference_steps
                if ev.world is not None:
                    eval_params["world"] = ev.world
                for suffix, ex in defn.executions():
                    ecell = {**cell, "execution": ex.label}
                    jobs.append(PlannedJob(
                        f"evaluate/{tag}{suffix}", "evaluate", {**eval_params, **ex.params()},
                        deps=[f"train/{tag}"],
                        inputs={"policy_id": _ref(f"train/{tag}", "policy_id")}, cell=ecell,
                    ))  # fmt: skip
                    if defn.analysis:
                        jobs.append(PlannedJob(
                            f"analyze/{tag}{suffix}", "analyze_run", {},
                            deps=[f"evaluate/{tag}{suffix}"],
                            inputs={"run_id": _ref(f"evaluate/{tag}{suffix}", "run_id")},
                            cell=ecell,
                        ))  # fmt: skip
    keys: dict[str, str] = {}
    for j in jobs:
        j.key = keys[j.name] = _key(j, keys)
    return jobs


# -- submission ------------------------------------------------------------------------------

PLACEHOLDER_ID = 1  # stands in for an input id while the params are validated at submission


def _validate(job: PlannedJob) -> None:
    """The params as the kind's schema will see them once the inputs are filled."""
    schema = JOB_KINDS[job.kind]
    filled = dict(job.params)
    for fld, ref in job.inputs.items():
        filled[fld] = [PLACEHOLDER_ID] * len(ref) if isinstance(ref, list) else PLACEHOLDER_ID
    schema.model_validate(filled)


def _reusable(s: Session, key: str) -> Job | None:
    live = (JobState.succeeded.value, JobState.queued.value, JobState.running.value)
    return s.scalar(
        select(Job).where(Job.key == key, Job.state.in_(live)).order_by(Job.id.desc()).limit(1)
    )


@dataclass
class Submission:
    study: Study
    created: int
    reused: int


class NameConflict(ValueError):
    """A dataset the study would create is named like one that exists."""


def submit(s: Session, defn: StudyDefinition, max_attempts: int = 3) -> Submission:
    """Create (or find) the study row and queue whatever its graph lacks; idempotent."""
    jobs = plan(defn)
    for j in jobs:
        _validate(j)
    if isinstance(defn.source, DatasetSource) and s.get(Dataset, defn.source.dataset_id) is None:
        raise LookupError(
            f"source.dataset_id: datasets has no row with id {defn.source.dataset_id}"
        )
    study = s.scalar(select(Study).where(Study.name == defn.name))
    if study is None:
        study = Study(name=defn.name, description=defn.description)
        s.add(study)
    study.config = defn.model_dump(mode="json")
    study.cancel_requested = False
    s.flush()
    ids: dict[str, int] = {}
    created = reused = 0
    for j in jobs:
        existing = _reusable(s, j.key)
        if existing is not None:
            ids[j.name] = existing.id
            reused += 1
            continue
        inputs = {
            fld: ([{"job": ids[r["node"]], "path": r["path"]} for r in ref]
                  if isinstance(ref, list) else {"job": ids[ref["node"]], "path": ref["path"]})
            for fld, ref in j.inputs.items()
        }  # fmt: skip
        row = Job(kind=j.kind, params=j.params, inputs=inputs or None, key=j.key,
                  study_id=study.id, max_attempts=max_attempts)  # fmt: skip
        s.add(row)
        s.flush()
        name = j.params.get("name")
        for dead in s.scalars(select(Job.id).where(Job.key == j.key, Job.state.in_(dag.DEAD))):
            release_failed_datasets(s, dead)  # an earlier attempt's partial dataset
        if JOB_KINDS[j.kind].creates_dataset and dataset_name_taken(s, name, except_job=row.id):
            raise NameConflict(f"a dataset named {name!r} exists: rename the study")
        dag.add_dependencies(s, row.id, [ids[d] for d in j.deps])
        ids[j.name] = row.id
        created += 1
    s.flush()
    return Submission(study, created, reused)


def job_ids(s: Session, defn: StudyDefinition) -> dict[str, Job | None]:
    """The newest job per planned node (by content key), whatever its state."""
    out: dict[str, Job | None] = {}
    for j in plan(defn):
        out[j.name] = s.scalar(select(Job).where(Job.key == j.key).order_by(Job.id.desc()).limit(1))
    return out


def cancel(s: Session, study: Study) -> int:
    """Cancel the study's unfinished jobs (running ones stop at their next heartbeat)."""
    study.cancel_requested = True
    n = 0
    for job in s.scalars(select(Job).where(Job.study_id == study.id)):
        if job.state == JobState.queued.value:
            job.state, job.message = JobState.cancelled.value, "study cancelled"
            job.finished_at = utcnow()
            n += 1
        elif job.state == JobState.running.value:
            job.cancel_requested = True
            n += 1
    s.flush()
    return n
