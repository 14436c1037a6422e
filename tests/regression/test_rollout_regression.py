"""A policy rollout reproduces the pre-refactor trial bit for bit (fixtures/rollout_scripted.npz,
recorded by record_fixtures.record_rollout): the scripted baseline, run seed 0, trial 0, 9 N world.

Only the wall-clock measurements (`chunk_infer_s`, `timing`) may differ."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

FIXTURE = Path(__file__).resolve().parent / "fixtures" / "rollout_scripted.npz"
WALL_CLOCK_ARRAYS = ("chunk_infer_s",)
WALL_CLOCK_META = ("timing",)


@pytest.fixture(scope="module")
def reference() -> tuple[dict, dict[str, np.ndarray]]:
    if not FIXTURE.exists():
        pytest.skip(f"{FIXTURE.name} not recorded")
    with np.load(FIXTURE, allow_pickle=False) as z:
        arrays = {k: z[k] for k in z.files if not k.endswith("_json")}
        meta = json.loads(str(z["attrs_json"]))
    return meta, arrays


def test_scripted_rollout_matches_pre_refactor_fixture(reference):
    from control.world import WORLDS
    from worker.evaluation.baselines import ScriptedPolicy
    from worker.evaluation.rollout import RolloutConfig, policy_env, run_trial

    want_meta, want = reference
    policy = ScriptedPolicy()
    env = policy_env(policy, WORLDS["tight-9N"])
    try:
        rec = run_trial(env, policy, 0, 0, RolloutConfig())
    finally:
        env.close()
        policy.close()

    assert sorted(rec.arrays) == sorted(want)
    for key, ref in want.items():
        got = rec.arrays[key]
        assert got.dtype == ref.dtype and got.shape == ref.shape, key
        if key not in WALL_CLOCK_ARRAYS:
            np.testing.assert_array_equal(got, ref, err_msg=key, strict=True)
    got_meta = json.loads(json.dumps(rec.meta))
    assert {k: v for k, v in got_meta.items() if k not in WALL_CLOCK_META} == {
        k: v for k, v in want_meta.items() if k not in WALL_CLOCK_META
    }
