"""The harness driven by the scripted demonstrator: success, window alignment against the
demonstrator's own recorded commands, the hold rule against the recorded contacts, and exact
re-runs from a trial's seed."""

from __future__ import annotations

import numpy as np
import pytest

from control.world import WORLDS, CameraWorld
from worker.demos.expert import Demonstrator, ExpertConfig
from worker.evaluation.baselines import HoldPolicy
from worker.evaluation.evaluate import evaluate
from worker.evaluation.parallel import TrialWorker
from worker.evaluation.policies import policy_factory
from worker.evaluation.policy_source import PolicySource
from worker.evaluation.record import load_trial
from worker.evaluation.rollout import RolloutConfig, policy_world, trial_seed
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
    w = TrialWorker(policy_factory("scripted"), WORLDS["tight-9N"], RolloutConfig(), tmp_path)
    try:
        again = w.run(1, RUN_SEED)  # fresh env and policy, trial 1 only
    finally:
        w.close()
    rerun = load_trial(tmp_path, 1)
    assert again.meta["outcome"] == saved.meta["outcome"]
    assert rerun.meta["verdict"] == saved.meta["verdict"]
    for key in ("t", "joints", "command", "holds", "box_pose", "chunks", "chunk_held"):
        np.testing.assert_array_equal(rerun.arrays[key], saved.arrays[key], err_msg=key)


class _Cams:
    name = "cams"
    cameras = (("cam_front", (64, 48)), ("cam_wrist_left", (64, 48)))


def test_policy_world_renders_exactly_the_policys_cameras():
    firm = WORLDS["firm-16N"]
    w = policy_world(_Cams(), firm)
    assert w.cameras.names == ("cam_front", "cam_wrist_left")
    assert (w.cameras.height, w.cameras.width) == (64, 48)
    assert w.model_copy(update={"cameras": None}) == firm.with_cameras(None)
    assert policy_world(HoldPolicy(), firm.with_cameras(CameraWorld())).cameras is None
    mixed = _Cams()
    mixed.cameras = (("cam_front", (64, 64)), ("cam_side", (96, 96)))
    with pytest.raises(ValueError, match="several resolutions"):
        policy_world(mixed, firm)


def test_policy_source_emits_the_window_and_asks_for_images_before_predicting():
    """Rows [To-1 : To-1+Ta] one per tick; images only for the last To observations."""
    policy = HoldPolicy()
    source = PolicySource(policy)
    q0 = np.arange(14.0)
    source.observe({"joints": q0, "t": np.float64(0.0)})
    wants = []
    for k in range(2 * policy.n_action_steps):
        intent = source.next(None)
        np.testing.assert_array_equal(intent.q, q0)
        assert list(intent.grip) == [0.0, 0.0]
        wants.append(source.wants_images)
        source.observe({"joints": q0, "t": np.float64(0.1 * (k + 1))})
    Ta, To = policy.n_action_steps, policy.n_obs_steps
    assert wants == 2 * ([False] * (Ta - To) + [True] * To)
