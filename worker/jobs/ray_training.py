"""A training job's work as one Ray task: on a GPU when the cluster has one, else on CPUs.

    result = train_on_ray(address, cfg, view, run_dir, dataset_id, on_progress, should_cancel)

The task is a streaming generator: it yields `(step, total, metrics)` as training goes (at most
every `PROGRESS_S`) and finally the `TrainResult`, so the handler on the head reports progress
and loss to the DB job exactly as a local run does. (`train_policy` reports through a callback,
so the task runs it in a thread and yields from a queue.) The task reopens the dataset's store
from its path and writes checkpoints to `run_dir`: both must be the same path on every node
(the shared data dir, docs/SCALE.md). A task whose worker or node died is re-run by Ray
(`max_retries`); the re-run resumes from the last checkpoint in `run_dir`, as a retried job
does.

Cancel: when `should_cancel()` fires or `on_progress` raises (the job was cancelled, the worker
is stopping), the task is cancelled: Ray raises KeyboardInterrupt in it, the training loop is
told to stop, saves a checkpoint of its current step and ends; the handler then records it.
"""

from __future__ import annotations

import queue
import threading
import time
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import Any

import ray
from ray.exceptions import RayTaskError, TaskCancelledError

from control.policy_config import PolicyConfig
from worker.data.store import EpisodeStore
from worker.data.views import EpisodeView
from worker.evaluation.ray_cluster import cluster_gpus, connect
from worker.policy.train import TrainResult, train_policy

ProgressFn = Callable[[int, int, dict[str, Any]], None]
PROGRESS_S = 0.5  # the job layer writes progress at most every 0.2 s anyway
CANCEL_GRACE_S = 60.0  # time the loop gets to save its checkpoint before its process is killed
_END = object()


@ray.remote(max_retries=3)
def _train_task(
    cfg: PolicyConfig, store_path: str, indices: tuple[int, ...], run_dir: str, dataset_id: int
) -> Iterator[tuple[int, int, dict[str, Any]] | TrainResult]:
    view = EpisodeView(EpisodeStore.open(store_path, mode="r"), indices)
    updates: queue.Queue = queue.Queue()
    stop = threading.Event()
    box: dict[str, Any] = {}
    last = [0.0]

    def on_progress(step: int, total: int, metrics: dict[str, Any]) -> None:
        now = time.monotonic()
        if now - last[0] >= PROGRESS_S or step >= total:
            last[0] = now
            updates.put((step, total, metrics))

    def run() -> None:
        try:
            box["result"] = train_policy(
                cfg, view, run_dir, dataset_id=dataset_id, on_progress=on_progress,
                should_cancel=stop.is_set, resume=True,
            )  # fmt: skip
        except BaseException as exc:  # noqa: BLE001 - re-raised by the task below
            box["error"] = exc
        finally:
            updates.put(_END)

    thread = threading.Thread(target=run, name="train", daemon=True)
    thread.start()
    try:
        while (item := updates.get()) is not _END:
            yield item
    except BaseException:  # KeyboardInterrupt from ray.cancel: stop after a checkpoint
        stop.set()
        thread.join()
        raise
    thread.join()
    if "error" in box:
        raise box["error"]
    yield box["result"]


def train_resources(cfg: PolicyConfig) -> dict[str, float]:
    """One GPU when the cluster has GPUs and the config may use one, else its torch threads'
    worth of CPUs."""
    if cfg.train.device != "cpu" and cluster_gpus() > 0:
        return {"num_gpus": 1.0, "num_cpus": 1.0}
    return {"num_cpus": float(max(1, cfg.train.torch_threads or 1))}


def train_on_ray(
    address: str,
    cfg: PolicyConfig,
    view: EpisodeView,
    run_dir: Path,
    dataset_id: int,
    on_progress: ProgressFn,
    should_cancel: Callable[[], bool],
    poll_s: float = 0.2,
) -> TrainResult | None:
    """Run `train_policy` for the job as a Ray task; see the module docstring. Returns the
    task's `TrainResult`, or None when `should_cancel` fired (the task saved a checkpoint of
    its last step in `run_dir` and ended)."""
    connect(address)
    gen = _train_task.options(**train_resources(cfg), name=f"train {Path(run_dir).name}").remote(
        cfg, str(view.path), tuple(view.indices), str(run_dir), dataset_id
    )
    try:
        while True:
            if should_cancel():
                _cancel(gen)
                return None
            ready, _ = ray.wait([gen], timeout=poll_s)
            if not ready:
                continue
            try:
                item = ray.get(next(gen))
            except StopIteration:
                raise RuntimeError("the training task ended without a result") from None
            except RayTaskError as exc:
                cause = exc.as_instanceof_cause()
                cause.add_note(f"in training task {run_dir} (on Ray)")
                raise cause from None
            if isinstance(item, TrainResult):
                return item
            on_progress(*item)
    except BaseException:
        _cancel(gen)
        raise


def _cancel(gen) -> None:  # noqa: ANN001
    """Cancel the task and wait until it has ended (its loop saved a checkpoint); kill it
    after `CANCEL_GRACE_S`."""
    ray.cancel(gen, force=False)
    deadline = time.monotonic() + CANCEL_GRACE_S
    while time.monotonic() < deadline:
        ready, _ = ray.wait([gen], timeout=1.0)
        if not ready:
            continue
        try:
            ray.get(next(gen))
        except (StopIteration, TaskCancelledError, RayTaskError):
            return
    ray.cancel(gen, force=True)
