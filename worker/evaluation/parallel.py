"""Run trials in this process or across a spawn-context process pool, surviving dead workers.

Each pool process builds its own policy (from the picklable factory) and its own env, i.e. one
PyBullet client, once, and reuses them for every trial it gets; a trial writes its artifact
from the worker and returns a small `TrialResult`. Because a trial depends only on (run seed,
index), which process ran it does not matter.

Failure handling: a worker that dies (killed, segfault, os._exit) breaks a
`ProcessPoolExecutor`; every trial without a result is then re-submitted to a fresh pool, up to
`max_restarts` times. Cancellation: `should_cancel()` is polled every `poll_s`; when it fires,
a shared event makes running trials stop at their next chunk and queued ones are dropped.
"""

from __future__ import annotations

import multiprocessing as mp
from collections.abc import Callable, Iterable
from concurrent.futures import FIRST_COMPLETED, ProcessPoolExecutor, wait
from concurrent.futures.process import BrokenProcessPool
from dataclasses import dataclass
from pathlib import Path
from typing import Protocol

import numpy as np

from control.world import WorldConfig
from worker.evaluation.interface import Policy
from worker.evaluation.record import save_trial
from worker.evaluation.rollout import RolloutConfig, TrialCancelled, policy_env, run_trial


@dataclass
class TrialResult:
    """The saved meta (with `artifact`, `bytes`), the trial's held-knot prediction errors and
    its executed-command errors (held segments), flat."""

    meta: dict
    pos_cm: np.ndarray
    rot_deg: np.ndarray
    cmd_pos_cm: np.ndarray
    cmd_rot_deg: np.ndarray

    @classmethod
    def from_arrays(cls, meta: dict, arrays: dict[str, np.ndarray]) -> TrialResult:
        held = np.asarray(arrays["chunk_held"], dtype=bool)
        pos = np.asarray(arrays["chunk_pos_cm"], dtype=np.float64)[held].ravel()
        rot = np.asarray(arrays["chunk_rot_deg"], dtype=np.float64)[held].ravel()
        cmd = [np.asarray(arrays[k], dtype=np.float64) for k in ("cmd_pos_cm", "cmd_rot_deg")]
        ok = np.isfinite(cmd[0])
        return cls(meta, pos, rot, cmd[0][ok], cmd[1][ok])


class TrialWorker:
    """One process's policy + env; `run` rolls out a trial and saves its artifact."""

    def __init__(
        self,
        factory: Callable[[], Policy],
        world: WorldConfig,
        cfg: RolloutConfig,
        out_dir: Path,
        should_stop: Callable[[], bool] | None = None,
    ) -> None:
        self.policy = factory()
        self.env = policy_env(self.policy, world)
        self.cfg = cfg
        self.out_dir = Path(out_dir)
        self.should_stop = should_stop

    def run(self, index: int, run_seed: int) -> TrialResult:
        rec = run_trial(self.env, self.policy, index, run_seed, self.cfg, self.should_stop)
        meta = save_trial(self.out_dir, rec)
        return TrialResult.from_arrays(meta, rec.arrays)

    def close(self) -> None:
        for obj in (self.policy, self.env):
            close = getattr(obj, "close", None)
            if close is not None:
                close()


# The pool process's own worker (set by the initializer; one per process, never shared).
_WORKER: TrialWorker | None = None


def _init_worker(factory, world, cfg, out_dir, cancel_event) -> None:  # noqa: ANN001
    global _WORKER
    _WORKER = TrialWorker(factory, world, cfg, out_dir, cancel_event.is_set)


def _run_in_worker(index: int, run_seed: int) -> TrialResult:
    assert _WORKER is not None, "pool initializer did not run"
    return _WORKER.run(index, run_seed)


@dataclass
class RunOutcome:
    results: list[TrialResult]
    cancelled: bool
    restarts: int


class TrialRunner(Protocol):
    """How a run's trials are executed: `run_trials` (this process or a local pool) or
    `ray_trials.run_trials_ray` (a Ray cluster); `evaluate(runner=...)` takes either."""

    def __call__(
        self,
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
    ) -> RunOutcome: ...


def run_trials(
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
    """Run `indices` and call `on_result` as each finishes (completion order)."""
    todo = sorted(set(int(i) for i in indices))
    if not todo:
        return RunOutcome([], False, 0)
    if processes <= 1:
        return _run_serial(factory, todo, run_seed, world, cfg, out_dir, on_result, should_cancel)
    return _run_pool(factory, todo, run_seed, world, cfg, out_dir, processes, on_result,
                     should_cancel, max_restarts, poll_s)  # fmt: skip


def _run_serial(
    factory, todo, run_seed, world, cfg, out_dir, on_result, should_cancel
) -> RunOutcome:  # noqa: ANN001, E501
    worker = TrialWorker(factory, world, cfg, out_dir, should_cancel)
    results: list[TrialResult] = []
    try:
        for i in todo:
            if should_cancel is not None and should_cancel():
                return RunOutcome(results, True, 0)
            try:
                r = worker.run(i, run_seed)
            except TrialCancelled:
                return RunOutcome(results, True, 0)
            results.append(r)
            if on_result is not None:
                on_result(r)
    finally:
        worker.close()
    return RunOutcome(results, False, 0)


def _run_pool(
    factory, todo, run_seed, world, cfg, out_dir, processes, on_result, should_cancel,  # noqa: ANN001
    max_restarts, poll_s,  # noqa: ANN001
) -> RunOutcome:  # fmt: skip
    ctx = mp.get_context("spawn")
    cancel_event = ctx.Event()
    pending = set(todo)
    results: list[TrialResult] = []
    restarts = 0
    while pending:
        n = min(processes, len(pending))
        ex = ProcessPoolExecutor(
            n, mp_context=ctx, initializer=_init_worker,
            initargs=(factory, world, cfg, Path(out_dir), cancel_event),
        )  # fmt: skip
        broken = False
        try:
            futs = {ex.submit(_run_in_worker, i, run_seed): i for i in sorted(pending)}
            while futs:
                done, _ = wait(futs, timeout=poll_s, return_when=FIRST_COMPLETED)
                if should_cancel is not None and should_cancel():
                    cancel_event.set()
                    return RunOutcome(results, True, restarts)
                for f in done:
                    i = futs.pop(f)
                    try:
                        r = f.result()
                    except BrokenProcessPool:
                        broken = True
                        continue
                    except Exception as exc:
                        exc.add_note(f"in evaluation trial {i}")
                        raise
                    pending.discard(i)
                    results.append(r)
                    if on_result is not None:
                        on_result(r)
                if broken:
                    break
        except BaseException:
            cancel_event.set()
            raise
        finally:
            ex.shutdown(wait=True, cancel_futures=True)
        if broken:
            restarts += 1
            if restarts > max_restarts:
                raise RuntimeError(
                    f"worker processes died {restarts} times; trials {sorted(pending)} never "
                    "finished"
                )
    return RunOutcome(results, False, restarts)
