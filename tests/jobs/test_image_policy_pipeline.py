"""An image policy goes through the same jobs and pages as a state one, unchanged: four-camera
demonstrations -> a `cpu-image` policy (2 training steps: the plumbing, not the skill) ->
evaluate, with its cameras rendered -> curvature analysis -> the comparison view next to the
scripted baseline's run (which observes state); and a study definition with an image source
and the preset plans and queues."""

from __future__ import annotations

import httpx

from control.db import make_engine, make_session_factory, session_scope
from control.models import EvalRun, Policy
from control.studies import StudyDefinition, plan, submit
from control.vocab import CAMERA_NAMES
from control.world import WorldConfig
from worker.evaluation.policies import CheckpointPolicy
from worker.evaluation.rollout import policy_world

TRAIN = {"train.num_steps": 2, "train.val_fraction": 0.0, "train.checkpoint_every": 2}


def _done(queue, workers, job) -> dict:  # noqa: ANN001
    assert workers.start("--exit-when-idle").wait(timeout=900) == 0
    final = queue.get(job.id)
    assert final.state == "succeeded", final.error
    return final.result


def test_a_cpu_image_policy_is_evaluated_analysed_and_compared_like_a_state_one(
    settings, queue, workers, live_app
):
    gen = queue.enqueue("generate_demos", {"name": "img", "n_episodes": 2, "seed": 1,
                                           "obs_mode": "image", "world": "firm-16N"})  # fmt: skip
    dataset_id = _done(queue, workers, gen)["dataset_id"]
    tr = queue.enqueue("train_policy", {"dataset_id": dataset_id, "name": "img-pol",
                                        "preset": "cpu-image", "overrides": TRAIN})  # fmt: skip
    policy_id = _done(queue, workers, tr)["policy_id"]
    ev = queue.enqueue("evaluate", {"policy_id": policy_id, "n_trials": 1, "seed": 0,
                                    "max_duration_s": 3.0})  # fmt: skip
    image_run = _done(queue, workers, ev)["run_id"]
    base = queue.enqueue("evaluate", {"baseline": "scripted", "n_trials": 1, "seed": 0,
                                      "world": "firm-16N"})  # fmt: skip
    state_run = _done(queue, workers, base)["run_id"]
    for run_id in (image_run, state_run):
        an = queue.enqueue("analyze_run", {"run_id": run_id, "n_boot": 100, "n_perm": 99})
        _done(queue, workers, an)

    engine = make_engine(settings.db_url)
    with session_scope(make_session_factory(engine)) as s:
        policy = s.get(Policy, policy_id)
        obs = policy.config["obs"]
        run = s.get(EvalRun, image_run)
        summary, world = run.summary, run.world
        checkpoint = settings.data_dir / policy.checkpoint_path
    engine.dispose()
    assert obs["mode"] == "image" and tuple(obs["cameras"]) == CAMERA_NAMES
    assert world["name"] == "firm-16N"  # evaluated in its data's world
    assert summary["n"] == 1 and "analysis" in summary
    # the trial env renders exactly the four cameras the checkpoint consumes, at the data's size
    policy_obj = CheckpointPolicy(checkpoint)
    rendered = policy_world(policy_obj, WorldConfig.model_validate(world)).cameras
    assert rendered.names == CAMERA_NAMES and (rendered.width, rendered.height) == (96, 96)
    assert summary["timing"]["observe_s"] > 0 and summary["timing"]["infer_s"] > 0

    url = live_app.url
    runs = httpx.get(f"{url}/api/evals?runs={image_run},{state_run}", timeout=30).json()
    assert sorted(r["id"] for r in runs) == sorted([image_run, state_run])
    assert {r["id"]: r["policy_id"] for r in runs}[image_run] == policy_id
    page = httpx.get(f"{url}/evaluation/compare?runs={image_run},{state_run}", timeout=30)
    assert page.status_code == 200
    for run_id in (image_run, state_run):  # both analysed runs are rows of the comparison
        assert f'<tr data-run-id="{run_id}">' in page.text
    assert httpx.get(f"{url}/evaluation/{image_run}", timeout=30).status_code == 200


def test_a_study_with_image_demonstrations_and_the_image_preset_plans_and_queues(queue):
    defn = StudyDefinition.model_validate({
        "name": "img-study", "sizes": [2], "levels": [{"name": "L0", "eta": 0.0}],
        "source": {"kind": "generate", "n_episodes": 3, "obs_mode": "image"},
        "train": {"preset": "cpu-image", "overrides": TRAIN}, "evaluation": {"n_trials": 1},
    })  # fmt: skip
    jobs = {j.name: j for j in plan(defn)}
    assert jobs["source"].params["obs_mode"] == "image"
    assert jobs["train/2/L0/s0"].params["preset"] == "cpu-image"
    with session_scope(queue.sessions) as s:  # every planned job's params pass its schema
        assert submit(s, defn).created == len(jobs)
