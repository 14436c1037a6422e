"""Study definitions, planning, idempotent submission, nested subsets and short cells."""

from __future__ import annotations

import threading

import pytest
from pydantic import ValidationError

from control.db import session_scope
from control.job_kinds import JOB_KINDS, OU_SMOOTHING_S
from control.models import Dataset, Episode, Job, JobDependency, JobState, Study
from control.studies import Level, StudyDefinition, cancel, plan, submit

TWO_BY_TWO = {
    "name": "tiny", "sizes": [3, 2], "levels": [{"name": "L0", "eta": 0.0},
                                             {"name": "L3", "eta": 0.005}],
    "source": {"kind": "generate", "n_episodes": 6, "seed": 1},
    "train": {"preset": "smoke", "overrides": {"train.num_steps": 20}},
    "evaluation": {"n_trials": 2},
}  # fmt: skip


def test_definition_defaults_yaml_round_trip_and_errors():
    d = StudyDefinition(name="s")
    assert d.sizes == [50, 100, 150, 200] and [lv.eta for lv in d.levels] == [
        0,
        0.001,
        0.0025,
        0.005,
    ]
    assert d.train.seeds == [0] and d.evaluation.n_trials == 200 and d.analysis
    assert StudyDefinition.from_yaml(d.to_yaml()) == d
    with pytest.raises(ValidationError, match="sizes"):
        StudyDefinition(name="s", sizes=[50, 50])
    with pytest.raises(ValidationError, match="train.num_stepz"):
        StudyDefinition(name="s", train={"overrides": {"train.num_stepz": 3}})
    with pytest.raises(ValidationError):
        StudyDefinition(name="s", levels=[Level(name="a.b", eta=0.0)])


def test_plan_has_one_perturbation_per_level_one_subset_job_and_a_chain_per_cell():
    jobs = plan(StudyDefinition.model_validate(TWO_BY_TWO))
    kinds = [j.kind for j in jobs]
    assert kinds.count("generate_demos") == 1 and kinds.count("perturb_dataset") == 2
    assert kinds.count("study_subsets") == 1
    assert kinds.count("train_policy") == kinds.count("evaluate") == kinds.count("analyze_run") == 4
    assert len({j.key for j in jobs}) == len(jobs)
    by = {j.name: j for j in jobs}
    assert by["train/2/L3/s0"].inputs == {"dataset_id": {"node": "subsets", "path": "cells.2/L3"}}
    assert by["train/2/L3/s0"].params["overrides"]["train.seed"] == 0
    # a change upstream changes every key below it, and nothing beside it
    other = plan(StudyDefinition.model_validate({**TWO_BY_TWO, "seed": 9}))
    assert {j.name for j, o in zip(jobs, other, strict=True) if j.key == o.key} == {"source"}


def test_a_default_study_is_generated_in_compliant_9n_and_perturbed_with_smoothed_noise():
    # the world where the constraint error costs the task, and the noise its grasp survives
    jobs = {j.name: j for j in plan(StudyDefinition.model_validate(TWO_BY_TWO))}
    assert jobs["source"].params["world"] == "compliant-9N"
    for lv in ("L0", "L3"):
        assert jobs[f"level/{lv}"].params["smoothing_s"] == OU_SMOOTHING_S == 0.25
        assert JOB_KINDS["perturb_dataset"].model_validate(
            {**jobs[f"level/{lv}"].params, "source_dataset_id": 1}).smoothing_s == 0.25  # fmt: skip
    unfiltered = StudyDefinition.model_validate({**TWO_BY_TWO, "smoothing_s": 0})
    raw = {j.name: j for j in plan(unfiltered)}
    assert "smoothing_s" not in raw["level/L3"].params  # the job's default: unfiltered
    assert JOB_KINDS["perturb_dataset"].model_validate(
        {**raw["level/L3"].params, "source_dataset_id": 1}).smoothing_s == 0  # fmt: skip
    assert raw["level/L3"].key != jobs["level/L3"].key
    assert raw["source"].key == jobs["source"].key


def test_submission_is_idempotent_and_resume_requeues_only_dead_jobs(queue):
    defn = StudyDefinition.model_validate(TWO_BY_TWO)
    with session_scope(queue.sessions) as s:
        first = submit(s, defn)
        assert (first.created, first.reused) == (len(plan(defn)), 0)
        again = submit(s, defn)
        assert (again.created, again.reused) == (0, len(plan(defn)))
        n_deps = s.query(JobDependency).count()
        source = s.query(Job).filter(Job.kind == "generate_demos").one()
        source.state, source.error = JobState.failed.value, "boom"
    queue.claim("w")  # the sweep blocks everything below the failed source
    with session_scope(queue.sessions) as s:
        states = {j.state for j in s.query(Job) if j.kind != "generate_demos"}
        assert states == {JobState.blocked.value}
        resumed = submit(s, defn)  # every job is dead now: all are queued afresh
        assert resumed.created == len(plan(defn)) and s.query(JobDependency).count() == 2 * n_deps


def test_cancel_cancels_the_studys_pending_jobs(queue):
    with session_scope(queue.sessions) as s:
        sub = submit(s, StudyDefinition.model_validate(TWO_BY_TWO))
        n = cancel(s, s.get(Study, sub.study.id))
        assert n == sub.created
        assert {j.state for j in s.query(Job)} == {JobState.cancelled.value}


def _perturbed(s, name: str, sources: list[int]) -> int:  # noqa: ANN001
    ds = Dataset(name=name, kind="perturbed", store_path=f"datasets/{name}/store.zarr",
                 params={}, world={"name": "firm-16N"})  # fmt: skip
    s.add(ds)
    s.flush()
    for i, src in enumerate(sources):
        s.add(Episode(dataset_id=ds.id, index=i, length=100 + src, outcome_auto="I",
                      attrs={"source_episode": src}))  # fmt: skip
    return ds.id


def test_nested_subsets_come_from_episodes_common_to_every_level_and_short_cells_say_so(queue):
    from control.job_kinds import StudySubsetsParams
    from worker.jobs.context import JobContext
    from worker.jobs.studies import run_study_subsets

    with session_scope(queue.sessions) as s:
        l0 = _perturbed(s, "L0", list(range(10)))
        l3 = _perturbed(s, "L3", [0, 1, 2, 4, 5, 7, 8, 9])  # 3 and 6 dropped by the noise
    params = StudySubsetsParams(name="st", sizes=[3, 6, 9], levels=["L0", "L3"],
                                level_dataset_ids=[l0, l3], seed=5)  # fmt: skip
    job = queue.enqueue("noop", {})
    queue.claim("test", job_id=job.id)
    ctx = JobContext(job.id, "test", queue, None, threading.Event())
    out = run_study_subsets(ctx, params)
    assert out["common"] == 8
    assert out["cells"]["9/L0"] is None and "short" in out["reasons"]["cells.9/L3"]
    with session_scope(queue.sessions) as s:

        def sources(cell: str) -> list[int]:
            ds = s.get(Dataset, out["cells"][cell])
            return [e.attrs["source_episode"] for e in ds.episodes]

        small, big = sources("3/L0"), sources("6/L0")
        assert set(small) < set(big) and len(big) == 6  # nested
        assert sources("3/L3") == small and sources("6/L3") == big  # same episodes, other noise
        assert not {3, 6} & set(big)  # only episodes that exist at every level
        sub = s.get(Dataset, out["cells"]["6/L3"])
        assert sub.parent_id == l3 and sub.world == {"name": "firm-16N"}
        assert sub.stats["episodes"] == 6
    again = run_study_subsets(ctx, params)  # a retried job reuses its subsets
    assert again["cells"] == out["cells"]


def test_resume_after_a_dataset_job_died_frees_its_partial_datasets_name(queue):
    defn = StudyDefinition.model_validate(TWO_BY_TWO)
    with session_scope(queue.sessions) as s:
        submit(s, defn)
        source = s.query(Job).filter(Job.kind == "generate_demos").one()
        s.add(Dataset(name="tiny-source", kind="scripted", job_id=source.id))  # half made
        source.state = JobState.cancelled.value
    with session_scope(queue.sessions) as s:
        again = submit(s, defn)
        assert again.created >= 1
        old = s.query(Dataset).filter(Dataset.job_id == source.id).one()
        assert old.name.startswith("tiny-source (failed job") and old.params["requested_name"]
