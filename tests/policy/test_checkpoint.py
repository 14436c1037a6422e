"""Checkpoints: bit-exact round trip, spec validation, no pickle, atomic names."""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import numpy as np
import pytest
import torch

from control.policy_config import make_config
from worker.data.store import EpisodeStore
from worker.data.views import select
from worker.policy.checkpoint import (
    CheckpointError,
    build_policy,
    list_checkpoints,
    load_policy,
    read_checkpoint,
    restore_optimizer,
    save_checkpoint,
)
from worker.policy.ema import EMA
from worker.policy.infer import PolicyRunner
from worker.policy.policy import DiffusionPolicy, ObsActionSpec, SpecMismatch
from worker.policy.train import fit_normalizer


def _trained(store: EpisodeStore):
    cfg = make_config("smoke")
    spec = ObsActionSpec.from_source(store, cfg)
    torch.manual_seed(0)
    policy = DiffusionPolicy(cfg, spec, fit_normalizer(select(store, range(5)), spec))
    ema = EMA(policy)
    opt = torch.optim.AdamW(policy.parameters(), lr=1e-3, betas=(0.95, 0.999))
    from worker.data.sampler import PolicyWindowDataset, WindowSpec

    ds = PolicyWindowDataset(store, WindowSpec(("joints", "prev_grip", "box_pose")))
    batch = torch.utils.data.default_collate([ds[i] for i in range(8)])
    for _ in range(3):
        loss = policy.compute_loss(batch)
        opt.zero_grad()
        loss.backward()
        opt.step()
        ema.update(policy)
    return policy, ema, opt, batch


def test_round_trip_is_bit_exact(synth_store: EpisodeStore, tmp_path: Path, monkeypatch) -> None:
    policy, ema, opt, batch = _trained(synth_store)
    path = save_checkpoint(
        tmp_path / "run/checkpoints/step_0000003",
        policy=policy,
        ema_model=ema.model,
        optimizer=opt,
        step=3,
        dataset_id="ds-1",
        metrics={"loss": 0.5},
    )

    def no_pickle(*a, **k):
        raise AssertionError("torch.load must not be used")

    monkeypatch.setattr(torch, "load", no_pickle)
    ckpt = read_checkpoint(path)
    assert ckpt.step == 3 and ckpt.meta["dataset_id"] == "ds-1"
    assert ckpt.meta["metrics"] == {"loss": 0.5} and "git_revision" in ckpt.meta
    assert ckpt.config == policy.cfg and ckpt.spec == policy.spec
    for which, module in (("model", policy), ("ema", ema.model)):
        loaded = build_policy(ckpt, which).state_dict()
        live = module.state_dict()
        assert loaded.keys() == live.keys()
        assert all(torch.equal(loaded[k], live[k]) for k in live)
    for k, f in policy.normalizer.fields.items():
        assert np.array_equal(ckpt.normalizer.fields[k].scale, f.scale)
        assert np.array_equal(ckpt.normalizer.fields[k].offset, f.offset)
    opt2 = torch.optim.AdamW(build_policy(ckpt, "model").parameters(), lr=5.0)
    restore_optimizer(opt2, ckpt)
    s1, s2 = opt.state_dict(), opt2.state_dict()
    assert s1["param_groups"] == s2["param_groups"]
    for i, st in s1["state"].items():
        assert all(torch.equal(st[n], s2["state"][i][n]) for n in st)
    # same weights, same seed -> same chunk
    runner = PolicyRunner.from_checkpoint(path, device="cpu", seed=7)
    want = ema.model.eval().predict_action(batch["obs"], generator=torch.Generator().manual_seed(7))
    got = runner.predict_batch(batch["obs"])
    assert np.array_equal(got, want.numpy())
    assert got.shape == (8, 16, 16)
    one = runner.predict({k: v[0].numpy() for k, v in batch["obs"].items()})
    assert one.shape == (16, 16) and runner.action_window == slice(1, 9)


def test_mismatched_spec_is_refused(synth_store: EpisodeStore, tmp_path: Path) -> None:
    policy, ema, opt, _ = _trained(synth_store)
    path = save_checkpoint(
        tmp_path / "ck", policy=policy, ema_model=ema.model, optimizer=None, step=3
    )
    no_box = ObsActionSpec(lowdim=(("joints", 14), ("prev_grip", 2)), cameras=())
    with pytest.raises(SpecMismatch, match="box_pose"):
        load_policy(path, expected_spec=no_box)
    with pytest.raises(SpecMismatch, match="action"):
        PolicyRunner.from_checkpoint(
            path, expected_spec=ObsActionSpec(policy.spec.lowdim, (), "actions", 14)
        )
    load_policy(path, expected_spec=policy.spec)  # the matching spec loads


def test_bad_checkpoints(synth_store: EpisodeStore, tmp_path: Path) -> None:
    policy, ema, _, _ = _trained(synth_store)
    path = save_checkpoint(tmp_path / "ck", policy=policy, ema_model=None, optimizer=None, step=1)
    with pytest.raises(CheckpointError):
        read_checkpoint(tmp_path / "nothing")
    meta = json.loads((path / "checkpoint.json").read_text())
    meta["config"]["unet"]["down_dims"] = [32, 64]
    (path / "checkpoint.json").write_text(json.dumps(meta))
    with pytest.raises(CheckpointError, match="do not fit"):
        build_policy(read_checkpoint(path))
    meta["format"] = "pickle"
    (path / "checkpoint.json").write_text(json.dumps(meta))
    with pytest.raises(CheckpointError, match="not a"):
        read_checkpoint(path)


def test_incomplete_checkpoints_are_not_listed(tmp_path: Path, synth_store) -> None:
    policy, _, _, _ = _trained(synth_store)
    root = tmp_path / "run" / "checkpoints"
    save_checkpoint(root / "step_0000010", policy=policy, ema_model=None, optimizer=None, step=10)
    shutil.copytree(root / "step_0000010", root / "step_0000020.tmp")
    assert [p.name for p in list_checkpoints(tmp_path / "run")] == ["step_0000010"]
    # overwriting an existing checkpoint goes through tmp + rename too
    save_checkpoint(root / "step_0000010", policy=policy, ema_model=None, optimizer=None, step=10)
    assert sorted(p.name for p in root.iterdir()) == ["step_0000010", "step_0000020.tmp"]
