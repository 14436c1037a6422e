"""A smoke-preset policy trained on a few scripted demonstrations runs through the harness end
to end, in this process and in a spawned pool: any outcome, but complete records."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from control.policy_config import make_config
from worker.data.store import EpisodeStore
from worker.demos.expert import Demonstrator, ExpertConfig
from worker.evaluation.evaluate import evaluate
from worker.evaluation.policies import policy_factory
from worker.evaluation.record import load_trial
from worker.evaluation.rollout import RolloutConfig
from worker.policy.train import train_policy
from worker.sim.env import BimanualBoxEnv, EnvConfig

TIME_LIMIT = 3.2  # four chunks


@pytest.fixture(scope="module")
def smoke_checkpoint(tmp_path_factory):
    torch.set_num_threads(1)
    root = tmp_path_factory.mktemp("smoke")
    store = EpisodeStore.create(root / "store.zarr", {"kind": "scripted"})
    env = BimanualBoxEnv(EnvConfig(cameras=None))
    try:
        demo = Demonstrator(env, ExpertConfig(images=False))
        for seed in (1, 2):
            ep = demo.run(seed=seed, distribution="eval")
            store.append_episode({k: v for k, v in ep.data.items() if not k.startswith("teleop_")},
                                 ep.attrs)  # fmt: skip
    finally:
        env.close()
    cfg = make_config("smoke", {"train.num_steps": 20, "train.val_every": 20,
                                "train.checkpoint_every": 20, "train.batch_size": 16})  # fmt: skip
    result = train_policy(cfg, store, root / "run")
    return result.checkpoint


def _check_records(out, n):
    for i in range(n):
        rec = load_trial(out, i)
        a = rec.arrays
        steps = rec.meta["n_steps"]
        assert steps == round(TIME_LIMIT * 10) or rec.meta["stop_reason"] != "time limit"
        assert a["t"].shape == (steps + 1,) and a["joints"].shape == (steps + 1, 14)
        assert a["command"].shape == (steps + 1, 16) and a["holds"].shape == (steps + 1, 2)
        assert a["opening"].shape == (steps + 1, 2) and a["box_pose"].shape == (steps + 1, 7)
        C = rec.meta["n_chunks"]
        assert int(np.ceil(steps / 8)) == C and a["chunks"].shape == (C, 16, 16)
        assert np.all(np.isfinite(a["chunks"])) and np.all(a["chunk_infer_s"] > 0)
        # the executed commands are the chunks' windows [1:9] (float32 chunks, float64 commands)
        for c in range(C):
            k0 = round(a["chunk_t"][c] * 10)
            m = min(8, steps - k0)
            np.testing.assert_allclose(
                a["command"][k0 + 1 : k0 + 1 + m, :14], a["chunks"][c, 1 : 1 + m, :14], atol=1e-6
            )
        assert rec.meta["outcome"] in ("I", "II", "III", "IV")
        assert rec.meta["verdict"]["reason"]


def test_smoke_policy_end_to_end(smoke_checkpoint, tmp_path):
    """In this process and in a spawned pool; the diffusion sampler is seeded per trial, so
    both runs must produce the same chunks and trajectories."""
    n = 2
    factory = policy_factory("checkpoint", path=str(smoke_checkpoint))
    cfg = RolloutConfig(time_limit=TIME_LIMIT)
    for processes in (1, 2):
        s = evaluate(factory, n, 5, processes, tmp_path / f"p{processes}", config=cfg)
        d = s.to_dict()
        assert d["status"] == "completed" and d["n_done"] == n
        assert sum(d["outcomes"]["counts"].values()) == n
        assert d["policy"].startswith("checkpoint:")
        _check_records(tmp_path / f"p{processes}", n)
    for i in range(n):
        a, b = load_trial(tmp_path / "p1", i), load_trial(tmp_path / "p2", i)
        for key in ("chunks", "joints", "command"):
            np.testing.assert_array_equal(a.arrays[key], b.arrays[key], err_msg=key)


def test_guided_checkpoint_guides_held_predictions_only(smoke_checkpoint):
    """`guidance` acts on predictions from a held observation (OBS_HELD), with the reference
    X_LR of that observation's joints; others are sampled exactly as without it."""
    from worker.evaluation.constraint import knot_errors
    from worker.evaluation.execution import OBS_HELD
    from worker.evaluation.policies import CheckpointPolicy

    env = BimanualBoxEnv(EnvConfig(cameras=None))
    try:
        obs = env.reset(seed=3, distribution="eval")
    finally:
        env.close()
    obs["t"] = np.float64(0.0)
    plain = CheckpointPolicy(smoke_checkpoint)
    guided = CheckpointPolicy(smoke_checkpoint, guidance={"scale": 0.01, "min_grip": -1.0})

    def chunk(policy, held):  # noqa: ANN001, ANN202
        policy.reset(11)
        return policy.predict([{**obs, OBS_HELD: np.bool_(held)}] * 2).actions

    np.testing.assert_array_equal(chunk(guided, False), chunk(plain, False))
    assert guided.n_guided == 0
    a_plain, a_guided = chunk(plain, True), chunk(guided, True)
    assert guided.n_guided == 1 and guided.trial_info["guidance"]["scale"] == 0.01
    q_ref = obs["joints"]
    assert knot_errors(q_ref, a_guided)[0].mean() < knot_errors(q_ref, a_plain)[0].mean()
