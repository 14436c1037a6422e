"""Process pool: same records as a serial run, a killed worker's trials are re-run, progress
and cancellation hooks."""

from __future__ import annotations

import functools

import numpy as np

from tests.evaluation.crashy import CrashOncePolicy
from worker.evaluation.evaluate import evaluate
from worker.evaluation.policies import policy_factory
from worker.evaluation.record import load_trial
from worker.evaluation.rollout import RolloutConfig, trial_seed

CFG = RolloutConfig(time_limit=1.6)  # two chunks per trial: this checks the plumbing
N, SEED = 5, 3


def test_dead_worker_trials_are_rerun(tmp_path):
    serial = evaluate(policy_factory("hold"), N, SEED, 1, tmp_path / "serial", config=CFG)
    crash = functools.partial(
        CrashOncePolicy, crash_seed=trial_seed(SEED, 2), marker=str(tmp_path / "crashed")
    )
    progress = []
    pooled = evaluate(crash, N, SEED, 2, tmp_path / "pool", config=CFG,
                      on_progress=lambda d, n, m: progress.append(d))  # fmt: skip
    assert (tmp_path / "crashed").exists()  # a worker really died
    assert pooled.restarts >= 1
    assert pooled.status == "completed" and pooled.n_done == N
    assert sorted(r["index"] for r in pooled.trials) == list(range(N))
    assert progress[-1] == N and progress == sorted(progress)
    for i in range(N):
        a, b = load_trial(tmp_path / "serial", i), load_trial(tmp_path / "pool", i)
        assert a.meta["outcome"] == b.meta["outcome"] == "IV"
        np.testing.assert_array_equal(a.arrays["joints"], b.arrays["joints"])
        np.testing.assert_array_equal(a.arrays["chunks"], b.arrays["chunks"])
    assert serial.outcomes["counts"]["IV"] == N


def test_cancel_stops_early_and_resume_finishes(tmp_path):
    calls = []
    s = evaluate(policy_factory("hold"), N, SEED, 2, tmp_path, config=CFG,
                 on_progress=lambda d, n, m: calls.append(d),
                 should_cancel=lambda: len(calls) >= 2)  # fmt: skip
    assert s.status == "cancelled" and 1 <= s.n_done < N
    done = s.n_done
    s2 = evaluate(policy_factory("hold"), N, SEED, 1, tmp_path, config=CFG)
    assert s2.status == "completed" and s2.n_done == N and s2.resumed >= done
