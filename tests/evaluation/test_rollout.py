"""The harness driven by the scripted demonstrator: success, window alignment against the
demonstrator's own recorded commands, the hold rule against the recorded contacts, and exact
re-runs from a trial's seed."""

from __future__ import annotations

import numpy as np
import pytest

from worker.demos.expert import Demonstrator, ExpertConfig
from worker.evaluation.evaluate import evaluate
from worker.evaluation.parallel import TrialWorker
from worker.evaluation.policies import policy_factory
from worker.evaluation.record import load_trial
from worker.evaluation.rollout import Decider, RolloutConfig, trial_seed
from worker.sim import layout
from worker.sim.env import BimanualBoxEnv, EnvConfig, sample_box_pose

RUN_SEED = 11
N = 3


@pytest.fixture(scope="module")
def scripted_run(tmp_path_factory):
    out = tmp_path_factory.mktemp("eval_scripted")
    progress = []
    s = evaluate(policy_factory("scripted"), N, RUN_SEED, 1, out,
                 on_progress=lambda d, n, m: progress.append((d, n)))  # fmt: skip
    return out, s, progress


def test_scripted_baseline_succeeds(scripted_run):
    out, s, progress = scripted_run
    d = s.to_dict()
    assert d["status"] == "completed" and d["n_done"] == N
    assert d["outcomes"]["binary_success"]["count"] == N
    assert progress[0] == (0, N) and progress[-1] == (N, N)
    assert (out / "summary.json").exists()
    for row in d["trials"]:
        assert row["stop_reason"] == "placed and released"
        assert row["n_held_chunks"] > 0


def test_trial_seeds_and_box_from_eval_distribution(scripted_run):
    out, _, _ = scripted_run
    for i in range(N):
        meta = load_trial(out, i).meta
        seed = int(np.random.SeedSequence([RUN_SEED, i]).generate_state(1)[0])
        assert meta["seed"] == seed == trial_seed(RUN_SEED, i)
        box = sample_box_pose(np.random.default_rng(seed), "eval")
        assert meta["box_start"] == {"x": box.x, "y": box.y, "theta": box.theta}
        r = layout.EVAL_RANGE
        assert r["x"][0] <= box.x < r["x"][1] and r["theta"][0] <= box.theta < r["theta"][1]


def test_executed_commands_are_the_demonstrators_actions(scripted_run):
    """Window [To-1 : To-1+Ta] executed at the right knots: the command in force at t_k
    must be the demonstration's action a_{k-1}, recorded by the demonstrator itself."""
    out, _, _ = scripted_run
    rec = load_trial(out, 0)
    env = BimanualBoxEnv(EnvConfig(cameras=None))
    try:
        ep = Demonstrator(env, ExpertConfig(images=False)).run(
            seed=rec.meta["seed"], distribution="eval"
        )
    finally:
        env.close()
    A = ep.data["actions"]
    cmd = rec.arrays["command"]
    n = min(len(A), len(cmd) - 1)
    np.testing.assert_allclose(cmd[1 : n + 1], A[:n], atol=1e-9)
    # each chunk is observed at a multiple of Ta / 10 Hz and starts at a_{k-1}
    t = rec.arrays["chunk_t"]
    np.testing.assert_allclose(t, 0.8 * np.arange(len(t)), atol=1e-9)
    k = np.round(t * 10).astype(int)
    np.testing.assert_allclose(rec.arrays["chunks"][1:, 0], A[k[1:] - 1], atol=1e-6)


def test_hold_rule_matches_recorded_contacts(scripted_run):
    out, _, _ = scripted_run
    rec = load_trial(out, 1)
    a = rec.arrays
    k = np.round(a["chunk_t"] * 10).astype(int)
    want = a["holds"][k].all(axis=1) & (a["command"][k, 14:] >= 0.5).all(axis=1)
    np.testing.assert_array_equal(a["chunk_held"], want)
    assert np.all(np.isfinite(a["chunk_pos_cm"][want])) and np.all(
        np.isnan(a["chunk_pos_cm"][~want])
    )
    # the held predictions cover the carry: from before the lift to before the placement
    v = rec.meta["verdict"]
    assert a["chunk_t"][want].min() < v["t_lift"] < v["t_placed"]


def test_rerun_from_seed_reproduces_trial(scripted_run, tmp_path):
    out, _, _ = scripted_run
    saved = load_trial(out, 1)
    w = TrialWorker(policy_factory("scripted"), RolloutConfig(), tmp_path)
    try:
        again = w.run(1, RUN_SEED)  # fresh env and policy, trial 1 only
    finally:
        w.close()
    rerun = load_trial(tmp_path, 1)
    assert again.meta["outcome"] == saved.meta["outcome"]
    assert rerun.meta["verdict"] == saved.meta["verdict"]
    for key in ("t", "joints", "command", "holds", "box_pose", "chunks", "chunk_held"):
        np.testing.assert_array_equal(rerun.arrays[key], saved.arrays[key], err_msg=key)


def test_decider_rules():
    cfg = RolloutConfig(settle_s=1.0)
    on_table = np.array([0.0, 0.6, layout.BOX_HALF_Z, 0, 0, 0, 1.0])
    lifted = on_table.copy()
    lifted[2] += 0.1
    shelf = np.array([0.0, layout.SHELF_Y, layout.target_top() + layout.BOX_HALF_Z, 0, 0, 0, 1])
    both, none = np.array([True, True]), np.array([False, False])
    d = Decider(cfg)
    assert all(d.update(0.1 * i, none, on_table, False) is None for i in range(30))  # never lifted
    d.update(3.0, both, lifted, False)
    assert d.update(3.1, none, on_table, False) is None
    assert d.update(4.0, none, on_table, False) is None
    assert d.update(4.1, none, on_table, False) == "box dropped"
    d = Decider(cfg)
    d.update(1.0, both, lifted, False)
    assert d.update(2.0, both, shelf, True) is None  # still held: not decided
    assert d.update(2.1, none, shelf, True) is None
    assert d.update(3.1, none, shelf, True) == "placed and released"
    assert Decider(cfg).update(0.0, none, np.array([0, 0, -0.2, 0, 0, 0, 1.0]), False)
