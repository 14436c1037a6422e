"""Evaluation trials as Ray tasks, behind the local pool's interface (`parallel.TrialRunner`).

    summary = evaluate(factory, n, seed, processes, out_dir, runner=ray_trial_runner("auto"))

One task per trial, one CPU each, spread by Ray over the cluster; `processes` is ignored (the
cluster's CPUs are the pool). A trial depends only on (run seed, index) and writes its own
artifact (record.py, atomically) to `out_dir`, which must be the same path on every node (a
shared filesystem, docs/SCALE.md), so results are identical to the local pool's whichever node
ran them. Each task returns the small `TrialResult`; the driver hands results to `on_result`
in completion order, exactly like the pool, so progress and the run summary do not change.

Failure handling: a trial whose worker process or node died is resubmitted by the driver, up
to `max_restarts` times per trial, and `RunOutcome.restarts` counts those resubmissions (the
pool's count of restarts; Ray's own `max_retries` is 0 because Ray does not tell the owner how
often it retried). An exception raised by the trial itself and a cancelled task are never
retried. Cancellation: `should_cancel()` is polled every `poll_s`; when it fires, every
unfinished task is cancelled (`ray_cluster.cancel_and_wait`) and the run ends with the results
it has.

A Ray worker process keeps the policy and env of the run it last served (`_WORKERS`, keyed by
a per-run token), so consecutive trials of one run on one process build them once, as a pool
process does.
"""

from __future__ import annotations

import uuid
from collections.abc import Callable, Iterable
from pathlib import Path

import ray
from ray.exceptions import RayTaskError, TaskCancelledError

from control.world import WorldConfig
from worker.evaluation.interface import Policy
from worker.evaluation.parallel import RunOutcome, TrialResult, TrialRunner, TrialWorker
from worker.evaluation.ray_cluster import cancel_and_wait, connect
from worker.evaluation.rollout import RolloutConfig, TrialCancelled

# This Ray worker process's policy + env for the run with the given token (one entry at most;
# module state because a Ray task has no per-process initializer, like the pool's _WORKER).
_WORKERS: dict[str, TrialWorker] = {}


def _cached_worker(token: str, spec: tuple) -> TrialWorker:
    worker = _WORKERS.get(token)
    if worker is None:
        _drop_workers()
        factory, world, cfg, out_dir = spec
        worker = TrialWorker(factory, world, cfg, Path(out_dir))
        _WORKERS[token] = worker
    return worker


def _drop_workers() -> None:
    for worker in _WORKERS.values():
        worker.close()
    _WORKERS.clear()


@ray.remote(num_cpus=1)
def _trial_task(token: str, spec: tuple, index: int, run_seed: int) -> TrialResult:
    """Roll out and save trial `index` on whatever node Ray chose."""
    worker = _cached_worker(token, spec)
    try:
        return worker.run(index, run_seed)
    except BaseException:
        _drop_workers()  # interrupted mid-step (a cancel): never reuse that env
        raise


def run_trials_ray(
    factory: Callable[[], Policy],
    indices: Iterable[int],
    run_seed: int,
    world: WorldConfig,
    cfg: RolloutConfig,
    out_dir: Path,
    processes: int = 1,
    on_result: Callable[[TrialResult], None] | None = None,
    should_cancel: Callable[[], bool] | None = None,
    max_restarts: int = 3,
    poll_s: float = 0.2,
) -> RunOutcome:
    """`parallel.run_trials` on the connected Ray cluster; see the module docstring."""
    del processes  # the cluster's CPUs decide the parallelism
    todo = sorted(set(int(i) for i in indices))
    if not todo:
        return RunOutcome([], False, 0)
    spec = ray.put((factory, world, cfg, str(out_dir)))
    token = uuid.uuid4().hex
    task = _trial_task.options(max_retries=0, retry_exceptions=False)
    pending = {task.remote(token, spec, i, run_seed): i for i in todo}
    tries = dict.fromkeys(todo, 0)  # resubmissions per trial
    results: list[TrialResult] = []
    try:
        while pending:
            done, _ = ray.wait(list(pending), num_returns=len(pending), timeout=poll_s)
            if should_cancel is not None and should_cancel():
                cancel_and_wait(list(pending))
                return RunOutcome(results, True, sum(tries.values()))
            for ref in done:
                i = pending.pop(ref)
                try:
                    r = ray.get(ref)
                except (TaskCancelledError, TrialCancelled):
                    cancel_and_wait(list(pending))
                    return RunOutcome(results, True, sum(tries.values()))
                except RayTaskError as exc:
                    cause = exc.as_instanceof_cause()
                    cause.add_note(f"in evaluation trial {i} (on Ray)")
                    raise cause from None
                except ray.exceptions.RayError as exc:  # its worker process or node died
                    if tries[i] >= max_restarts:
                        raise RuntimeError(
                            f"evaluation trial {i} failed on Ray after {tries[i]} "
                            f"resubmissions: {exc}"
                        ) from exc
                    tries[i] += 1
                    pending[task.remote(token, spec, i, run_seed)] = i
                    continue
                results.append(r)
                if on_result is not None:
                    on_result(r)
    except BaseException:
        cancel_and_wait(list(pending))
        raise
    return RunOutcome(results, False, sum(tries.values()))


def ray_trial_runner(address: str) -> TrialRunner:
    """Connect to the cluster at `address` and return the runner `evaluate(runner=...)` takes."""
    connect(address)
    return run_trials_ray
