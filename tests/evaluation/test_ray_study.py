"""A 2 x 2 smoke study drained by a worker configured for Ray (`ray_address`): every training
and evaluation cell runs as Ray tasks, none in the worker's own process."""

from __future__ import annotations

import ray

from control.db import session_scope
from control.models import Study
from control.studies import StudyDefinition, submit
from control.study_report import study_status
from worker.loop import Worker

SMOKE = {
    "name": "ray-smoke",
    "source": {"kind": "generate", "n_episodes": 6, "seed": 1, "world": "firm-16N"},
    "sizes": [2, 3],
    "levels": [{"name": "L0", "eta": 0.0}, {"name": "L3", "eta": 0.005}],
    "train": {"preset": "smoke", "overrides": {"train.num_steps": 30,
                                               "train.checkpoint_every": 30}},
    "evaluation": {"n_trials": 2, "max_duration_s": 6.0},
    "analysis": False,
}  # fmt: skip


def test_smoke_study_cells_run_on_ray(settings, queue, monkeypatch):
    import worker.evaluation.evaluate as evaluate_mod
    import worker.evaluation.ray_trials as ray_trials
    import worker.jobs.ray_training as ray_training
    import worker.policy.train as train_mod

    calls = {"train": 0, "evaluate": 0}

    def counted(name, fn):  # noqa: ANN001, ANN202
        def wrapper(*args, **kwargs):  # noqa: ANN002, ANN003, ANN202
            calls[name] += 1
            return fn(*args, **kwargs)

        return wrapper

    def not_here(*args, **kwargs):  # noqa: ANN002, ANN003, ANN202
        raise AssertionError("this work must run on Ray, not in the worker's process")

    # Ray tasks run in other processes: these patches only bite if the handler ran it here
    monkeypatch.setattr(train_mod, "train_policy", not_here)
    monkeypatch.setattr(evaluate_mod, "run_trials", not_here)
    monkeypatch.setattr(ray_training, "train_on_ray", counted("train", ray_training.train_on_ray))
    monkeypatch.setattr(
        ray_trials, "run_trials_ray", counted("evaluate", ray_trials.run_trials_ray)
    )

    defn = StudyDefinition.model_validate(SMOKE)
    with session_scope(queue.sessions) as s:
        study_id = submit(s, defn).study.id
    ray.init(num_cpus=2, include_dashboard=False, log_to_driver=False)
    try:
        worker = Worker(settings.model_copy(update={"ray_address": "local"}), "ray-worker")
        worker.run_forever(exit_when_idle=True)
    finally:
        ray.shutdown()
    with session_scope(queue.sessions) as s:
        status = study_status(s, s.get(Study, study_id))
    assert status.state == "succeeded", status
    assert [(c.size, c.level) for c in status.cells] == [
        (2, "L0"), (2, "L3"), (3, "L0"), (3, "L3")]  # fmt: skip
    assert all(c.policy_id and c.run_id for c in status.cells)
    assert calls == {"train": 4, "evaluate": 4}
