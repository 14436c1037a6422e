"""Evaluation trials on a local Ray cluster (`ray.init(num_cpus=2)`): the same trials as the
local pool, every trial exactly once after a Ray worker process is killed (and that
resubmission counted in `restarts`, as the pool counts its restarts), and cancel stops the
tasks."""

from __future__ import annotations

import functools
import os
import signal
import threading
from pathlib import Path

import numpy as np
import pytest
import ray

from tests.conftest import wait_until
from tests.evaluation.stalling import StallOncePolicy, StallPolicy
from worker.evaluation.evaluate import evaluate
from worker.evaluation.parallel import run_trials
from worker.evaluation.policies import policy_factory
from worker.evaluation.ray_trials import ray_trial_runner, run_trials_ray
from worker.evaluation.record import load_trial
from worker.evaluation.rollout import RolloutConfig, trial_seed

CFG = RolloutConfig(time_limit=1.6)  # two chunks per trial: this checks the plumbing


@pytest.fixture(scope="module")
def local_ray():
    ray.init(num_cpus=2, include_dashboard=False, log_to_driver=False)
    yield
    ray.shutdown()


def _world():
    from control.world import DEFAULT_WORLD, WORLDS

    return WORLDS[DEFAULT_WORLD]


def _same_trials(a_dir: Path, b_dir: Path, n: int) -> None:
    for i in range(n):
        a, b = load_trial(a_dir, i), load_trial(b_dir, i)
        assert a.meta["outcome"] == b.meta["outcome"] and a.meta["seed"] == b.meta["seed"]
        assert a.meta["box_start"] == b.meta["box_start"]
        for key in ("joints", "chunks", "box_pose", "command"):
            np.testing.assert_array_equal(a.arrays[key], b.arrays[key], err_msg=f"{i} {key}")


def test_scripted_baseline_on_ray_equals_the_local_pool(local_ray, tmp_path):
    """Trial for trial: the same outcomes, box starts and recorded trajectories."""
    n, seed = 3, 11
    cfg = RolloutConfig(time_limit=20.0)  # long enough for the demonstrator to finish
    progress: list[int] = []
    pool = evaluate(policy_factory("scripted"), n, seed, 2, tmp_path / "pool", config=cfg)
    on_ray = evaluate(policy_factory("scripted"), n, seed, 2, tmp_path / "ray", config=cfg,
                      runner=ray_trial_runner("local"),
                      on_progress=lambda d, t, m: progress.append(d))  # fmt: skip
    assert on_ray.status == pool.status == "completed" and on_ray.n_done == n
    assert [t["outcome"] for t in on_ray.trials] == [t["outcome"] for t in pool.trials]
    assert on_ray.outcomes["counts"] == pool.outcomes["counts"]
    assert on_ray.outcomes["counts"]["I"] >= 1  # the demonstrator really succeeded somewhere
    assert on_ray.error_table == pool.error_table
    assert progress == list(range(n + 1))  # resume check, then one call per trial
    _same_trials(tmp_path / "pool", tmp_path / "ray", n)


def _kill_when_stalled(marker: Path, killed: list, errors: list) -> threading.Thread:
    def kill() -> None:
        try:
            wait_until(marker.exists, timeout=120, interval=0.05, what="the stalled trial")
            pid = int(marker.read_text().split()[0])
            os.kill(pid, signal.SIGKILL)
            killed.append(pid)
        except BaseException as exc:  # noqa: BLE001 - ends the run below instead of a stall
            errors.append(exc)

    t = threading.Thread(target=kill, daemon=True)
    t.start()
    return t


def test_killed_ray_worker_process_still_yields_every_trial_once(local_ray, tmp_path):
    n, seed, victim = 5, 3, 2
    marker = tmp_path / "stalled"
    factory = functools.partial(StallOncePolicy, trial_seed(seed, victim), str(marker))
    killed: list[int] = []
    errors: list[BaseException] = []
    killer = _kill_when_stalled(marker, killed, errors)
    seen: list[int] = []
    (tmp_path / "ray" / "trials").mkdir(parents=True)
    out = run_trials_ray(factory, range(n), seed, _world(), CFG, tmp_path / "ray",
                         on_result=lambda r: seen.append(r.meta["index"]),
                         should_cancel=lambda: bool(errors))  # fmt: skip
    killer.join(timeout=5)
    assert not errors and killed and killed[0] != os.getpid()  # a Ray worker process really died
    with pytest.raises(ProcessLookupError):
        os.kill(killed[0], 0)
    assert not out.cancelled
    assert out.restarts == 1  # the killed trial was resubmitted once, the others never
    assert sorted(seen) == list(range(n))  # every trial, exactly once
    assert sorted(r.meta["index"] for r in out.results) == list(range(n))
    (tmp_path / "local" / "trials").mkdir(parents=True)
    run_trials(policy_factory("hold"), range(n), seed, _world(), CFG, tmp_path / "local")
    _same_trials(tmp_path / "local", tmp_path / "ray", n)


def test_cancel_stops_running_and_queued_tasks(local_ray, tmp_path):
    """Every trial stalls: once both CPUs run one, cancel; the two running tasks end (their
    CPUs come back) and the two queued ones never start."""
    n, seed = 4, 5
    started = tmp_path / "started"
    started.mkdir()
    (tmp_path / "trials").mkdir()
    factory = functools.partial(StallPolicy, str(started))
    out = run_trials_ray(factory, range(n), seed, _world(), CFG, tmp_path,
                         should_cancel=lambda: len(list(started.iterdir())) >= 2)  # fmt: skip
    assert out.cancelled and out.results == [] and out.restarts == 0
    # a stalled trial would hold its CPU for 10 minutes: both are free again
    wait_until(lambda: ray.available_resources().get("CPU") == 2.0, timeout=60,
               what="the cancelled tasks to free their CPUs")  # fmt: skip
    ran = {int(p.name) for p in started.iterdir()}
    assert len(ran) == 2 and ran < {trial_seed(seed, i) for i in range(n)}
    assert list((tmp_path / "trials").iterdir()) == []  # no trial was saved
