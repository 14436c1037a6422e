"""Per-trial time split (`run_trial` timing: observe_s, step_s beside infer_s) and its
aggregation in `summarize`, with random-weight Diffusion Policies (what inference costs does not
depend on training): a state policy and a 4-camera image policy run the same trial."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from control.policy_config import make_config
from control.vocab import CAMERA_NAMES, OBS_JOINTS, OBS_PREV_GRIP
from control.world import DEFAULT_WORLD, WORLDS
from worker.evaluation.evaluate import summarize
from worker.evaluation.parallel import TrialResult
from worker.evaluation.policies import CheckpointPolicy
from worker.evaluation.rollout import RolloutConfig, policy_env, run_trial
from worker.policy.checkpoint import save_checkpoint
from worker.policy.normalize import LinearNormalizer
from worker.policy.policy import DiffusionPolicy, ObsActionSpec
from worker.sim.scene import Q_HOME

HW = (32, 32)
CFG = RolloutConfig(time_limit=2.0)  # 20 knots, 3 chunks


def _checkpoint(root, cameras: bool):
    torch.manual_seed(0)
    rng = np.random.default_rng(0)
    q = np.asarray(Q_HOME * 2) + rng.uniform(-0.05, 0.05, size=(64, 14))
    grip = rng.uniform(0, 1, size=(64, 2))
    norm = LinearNormalizer.fit(
        {"actions": np.hstack([q, grip]), OBS_JOINTS: q, OBS_PREV_GRIP: grip}
    )
    over = {"obs.lowdim_keys": [OBS_JOINTS, OBS_PREV_GRIP], "diffusion.num_inference_steps": 2}
    if cameras:
        over |= {"obs.mode": "image", "obs.cameras": list(CAMERA_NAMES),
                 "encoder": {"trunk": "conv", "width": 4, "shared": True}}  # fmt: skip
    cfg = make_config("smoke", over)
    cams = tuple((c, HW) for c in cfg.obs.cameras)
    spec = ObsActionSpec(((OBS_JOINTS, 14), (OBS_PREV_GRIP, 2)), cams)
    policy = DiffusionPolicy(cfg, spec, norm)
    return save_checkpoint(root, policy=policy, ema_model=None, optimizer=None, step=0)


@pytest.fixture(scope="module")
def trials(tmp_path_factory):
    out = {}
    for name, cameras in (("state", False), ("image", True)):
        pol = CheckpointPolicy(_checkpoint(tmp_path_factory.mktemp(name), cameras))
        env = policy_env(pol, WORLDS[DEFAULT_WORLD])
        try:
            out[name] = run_trial(env, pol, 0, 3, CFG)
        finally:
            env.close()
    return out


def test_parts_are_nonnegative_and_within_the_wall_time(trials):
    for rec in trials.values():
        t = rec.meta["timing"]
        parts = (t["infer_s"], t["observe_s"], t["step_s"])
        assert all(p >= 0.0 for p in parts)
        assert t["infer_s"] > 0.0 and t["step_s"] > 0.0  # chunks were predicted, knots run
        assert sum(parts) <= t["wall_s"]


def test_cameras_make_observing_dearer(trials):
    """The image policy's env renders four cameras after every knot; the state one none."""
    assert trials["image"].meta["n_steps"] == trials["state"].meta["n_steps"] > 0
    assert trials["image"].meta["timing"]["observe_s"] > trials["state"].meta["timing"]["observe_s"]


def _result(meta: dict) -> TrialResult:
    z = np.zeros(0)
    return TrialResult(meta, pos_cm=z, rot_deg=z, cmd_pos_cm=z, cmd_rot_deg=z)


def test_summary_sums_and_shares(trials):
    metas = [dict(trials["state"].meta, index=0), dict(trials["image"].meta, index=1)]
    s = summarize([_result(m) for m in metas], n_trials=2, seed=3, processes=1,
                  policy="x", status="completed", wall_s=1.0).timing  # fmt: skip
    wall = sum(m["timing"]["wall_s"] for m in metas)
    for key in ("observe", "step"):
        total = sum(m["timing"][f"{key}_s"] for m in metas)
        assert s[f"{key}_s"] == pytest.approx(total)
        assert s[f"{key}_share"] == pytest.approx(total / wall)
    assert s["n_split"] == 2
    assert s["infer_share"] + s["observe_share"] + s["step_share"] <= 1.0


def test_old_records_without_the_split_still_summarize(trials):
    new = dict(trials["image"].meta, index=1)
    old = dict(trials["state"].meta, index=0)
    old["timing"] = {k: old["timing"][k] for k in ("wall_s", "infer_s", "sim_s")}
    s = summarize([_result(old), _result(new)], n_trials=2, seed=3, processes=1,
                  policy="x", status="completed", wall_s=1.0).timing  # fmt: skip
    assert s["n_split"] == 1
    assert s["observe_s"] == pytest.approx(new["timing"]["observe_s"])
    assert s["observe_share"] == pytest.approx(new["timing"]["observe_s"] / new["timing"]["wall_s"])
    only_old = summarize([_result(old)], n_trials=1, seed=3, processes=1, policy="x",
                         status="completed", wall_s=1.0).timing  # fmt: skip
    assert only_old["n_split"] == 0 and only_old["observe_s"] is None
    assert only_old["step_share"] is None and only_old["infer_s"] == old["timing"]["infer_s"]
