"""A policy rollout reproduces the pre-refactor trial bit for bit (fixtures/rollout_scripted.npz,
recorded by record_fixtures.record_rollout): the scripted baseline, run seed 0, trial 0, 9 N world.

Only the wall-clock measurements (`chunk_infer_s`, `timing`) may differ. Issue 18 added records
the fixture predates (executed-command errors, internal force, execution options; record format
2): they are extra keys, checked to exist, and every recorded key must still match bit for bit
with all execution options off."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

FIXTURE = Path(__file__).resolve().parent / "fixtures" / "rollout_scripted.npz"
WALL_CLOCK_ARRAYS = ("chunk_infer_s",)
WALL_CLOCK_META = ("timing",)
ADDED_ARRAYS = {"knot_held", "cmd_pos_cm", "cmd_rot_deg", "internal_force", "grip_wrench",
                "pad_normal"}  # fmt: skip
ADDED_META = {"execution", "command_errors", "projection", "force"}
CHANGED_META = {"format_version"}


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

    assert sorted(rec.arrays) == sorted(set(want) | ADDED_ARRAYS)
    for key, ref in want.items():
        got = rec.arrays[key]
        assert got.dtype == ref.dtype and got.shape == ref.shape, key
        if key not in WALL_CLOCK_ARRAYS:
            np.testing.assert_array_equal(got, ref, err_msg=key, strict=True)
    got_meta = json.loads(json.dumps(rec.meta))
    assert set(got_meta) >= ADDED_META and got_meta["execution"] == {"mode": "plain"}
    skip = set(WALL_CLOCK_META) | ADDED_META | CHANGED_META
    assert {k: v for k, v in got_meta.items() if k not in skip} == {
        k: v for k, v in want_meta.items() if k not in skip
    }
