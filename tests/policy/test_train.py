"""Training loop: progress, checkpoints, validation, cancel, and resume (after an exception and
after SIGKILL) continuing exactly where an uninterrupted run would be."""

from __future__ import annotations

import json
import subprocess
import sys
import textwrap
from pathlib import Path

import numpy as np
import pytest
import torch

from control.policy_config import make_config
from worker.data.store import EpisodeStore
from worker.policy.checkpoint import list_checkpoints, read_checkpoint
from worker.policy.infer import PolicyRunner
from worker.policy.policy import SpecMismatch
from worker.policy.train import lr_at, train_policy

REPO = Path(__file__).resolve().parents[2]
OVERRIDES = {
    "train.num_steps": 30,
    "train.checkpoint_every": 10,
    "train.val_every": 10,
    "train.log_every": 5,
    "train.warmup_steps": 5,
    "train.batch_size": 16,
}


def _cfg(**extra):
    return make_config("smoke", {**OVERRIDES, **extra})


def _weights(run: Path) -> dict[str, torch.Tensor]:
    return read_checkpoint(list_checkpoints(run)[-1]).weights


@pytest.fixture(scope="module")
def reference_run(synth_store: EpisodeStore, tmp_path_factory) -> tuple[Path, list]:
    run = tmp_path_factory.mktemp("ref") / "run"
    calls: list = []
    res = train_policy(
        _cfg(), synth_store, run, dataset_id=7, on_progress=lambda *a: calls.append(a)
    )
    assert res.status == "completed" and res.step == 30 and res.resumed_from is None
    return run, calls


def test_progress_checkpoints_and_metrics(reference_run) -> None:
    run, calls = reference_run
    assert [c[0] for c in calls] == list(range(1, 31))
    assert {c[1] for c in calls} == {30}
    assert {"loss", "lr", "samples_per_s", "eta_s"} <= set(calls[-1][2])
    assert "val_loss" in calls[-1][2]
    assert [p.name for p in list_checkpoints(run)] == ["step_0000020", "step_0000030"]
    ckpt = read_checkpoint(list_checkpoints(run)[-1])
    assert ckpt.step == 30 and ckpt.meta["dataset_id"] == 7 and ckpt.meta["has_ema"]
    rows = [json.loads(ln) for ln in (run / "metrics.jsonl").read_text().splitlines()]
    assert [r["step"] for r in rows] == [5, 10, 15, 20, 25, 30]
    assert [r["step"] for r in rows if "val_loss" in r] == [10, 20, 30]
    assert all(np.isfinite(r["loss"]) for r in rows)
    # EMA weights differ from the raw weights (the EMA is really kept)
    w = ckpt.weights
    assert any(not torch.equal(w[k], w["ema" + k[5:]]) for k in w if k.startswith("model."))


def test_lr_schedule() -> None:
    cfg = _cfg()
    assert lr_at(0, cfg) == pytest.approx(cfg.train.lr / 5)
    assert lr_at(4, cfg) == pytest.approx(cfg.train.lr)
    assert lr_at(30, cfg) == pytest.approx(0.0, abs=1e-12)
    mid = 5 + (30 - 5) // 2
    assert lr_at(mid, cfg) == pytest.approx(cfg.train.lr * 0.5 * (1 + np.cos(np.pi * 12 / 25)))


def test_resume_after_exception_continues_exactly(synth_store, reference_run, tmp_path) -> None:
    ref_run, _ = reference_run
    run = tmp_path / "run"

    def boom(step: int, total: int, metrics: dict) -> None:
        if step == 17:
            raise KeyboardInterrupt("worker shutting down")

    with pytest.raises(KeyboardInterrupt):
        train_policy(_cfg(), synth_store, run, on_progress=boom)
    assert list_checkpoints(run)[-1].name == "step_0000017"
    steps: list[int] = []
    res = train_policy(_cfg(), synth_store, run, on_progress=lambda s, t, m: steps.append(s))
    assert res.resumed_from == 17 and steps[0] == 18 and res.step == 30
    ref, got = _weights(ref_run), _weights(run)
    assert all(torch.equal(ref[k], got[k]) for k in ref)
    rows = [json.loads(ln)["step"] for ln in (run / "metrics.jsonl").read_text().splitlines()]
    assert rows == sorted(set(rows))  # no duplicated steps after the resume


_KILLED = textwrap.dedent(
    """
    import os, signal, sys
    import torch
    sys.path.insert(0, {repo!r})
    torch.set_num_threads(1)
    from worker.data.store import EpisodeStore
    from control.policy_config import make_config
    from worker.policy.train import train_policy
    def die(step, total, metrics):
        if step == 25:
            os.kill(os.getpid(), signal.SIGKILL)
    train_policy(make_config("smoke", {overrides!r}), EpisodeStore.open({store!r}), {run!r},
                 on_progress=die)
    """
)


def test_resume_after_sigkill(synth_store, reference_run, tmp_path) -> None:
    ref_run, _ = reference_run
    run = tmp_path / "run"
    script = _KILLED.format(
        repo=str(REPO), overrides=OVERRIDES, store=str(synth_store.path), run=str(run)
    )
    proc = subprocess.run([sys.executable, "-c", script], capture_output=True, timeout=300)
    assert proc.returncode == -9, proc.stderr.decode()[-2000:]
    assert list_checkpoints(run)[-1].name == "step_0000020"
    res = train_policy(_cfg(), synth_store, run)
    assert res.resumed_from == 20 and res.step == 30
    ref, got = _weights(ref_run), _weights(run)
    assert all(torch.equal(ref[k], got[k]) for k in ref)


def test_cancel_keeps_a_checkpoint(synth_store, tmp_path) -> None:
    run = tmp_path / "run"
    seen: list[int] = []
    res = train_policy(
        _cfg(),
        synth_store,
        run,
        on_progress=lambda s, t, m: seen.append(s),
        should_cancel=lambda: len(seen) >= 12,
    )
    assert res.status == "cancelled" and res.step == 12
    assert res.checkpoint.name == "step_0000012" and res.checkpoint.exists()
    with pytest.raises(SpecMismatch, match="model config"):
        train_policy(_cfg(**{"unet.down_dims": [32, 64]}), synth_store, run)


@pytest.mark.slow
def test_smoke_policy_reproduces_its_demonstrations(synth_store, tmp_path) -> None:
    """Smoke preset (1500 steps, all 5 episodes) -> DDIM-10 chunks (EMA weights) from the
    episodes' own observations. Bound: joint RMSE <= 0.25 x the mean per-chunk motion range
    (max over joints of max - min over the 16 steps) and <= 0.75 x the RMSE of holding the
    current joints. Measured on the dev machine: 0.061 rad vs 0.350 range (0.18x), 0.104 hold."""
    cfg = make_config("smoke", {"train.num_steps": 1500, "train.val_fraction": 0.0})
    res = train_policy(cfg, synth_store, tmp_path / "run")
    runner = PolicyRunner.from_checkpoint(res.checkpoint, device="cpu", seed=0)
    errs, ranges, holds = [], [], []
    for e in range(synth_store.n_episodes):
        ep = synth_store.episode(e)
        for t in range(1, len(ep["actions"]) - 16, 5):
            obs = {k: ep[k][t - 1 : t + 1] for k in ("joints", "prev_grip", "box_pose")}
            true = ep["actions"][t - 1 : t + 15, :14]
            pred = runner.predict(obs)[:, :14]
            errs.append(np.sqrt(np.mean((pred - true) ** 2)))
            ranges.append(np.ptp(true, axis=0).max())
            holds.append(np.sqrt(np.mean((ep["joints"][t][None] - true) ** 2)))
    rmse, motion, hold = float(np.mean(errs)), float(np.mean(ranges)), float(np.mean(holds))
    print(f"joint RMSE {rmse:.4f} rad, chunk motion range {motion:.4f}, hold RMSE {hold:.4f}")
    assert rmse <= 0.25 * motion
    assert rmse <= 0.75 * hold


def test_training_with_loader_workers(synth_store, tmp_path) -> None:
    """DataLoader workers reopen the store from its ViewSpec; the run completes and resumes."""
    cfg = _cfg(**{"train.num_workers": 2, "train.num_steps": 4, "train.checkpoint_every": 2})
    res = train_policy(cfg, synth_store, tmp_path / "run")
    assert res.status == "completed" and res.step == 4
    more = make_config("smoke", {**OVERRIDES, "train.num_workers": 2, "train.num_steps": 6})
    res = train_policy(more, synth_store, tmp_path / "run")
    assert res.resumed_from == 4 and res.step == 6


def test_image_mode_end_to_end(tmp_path) -> None:
    """Two cameras through train -> checkpoint -> PolicyRunner (narrow ResNet for speed)."""
    from worker.data.synthetic import fill_store

    store = EpisodeStore.create(tmp_path / "ds")
    fill_store(
        store,
        2,
        seed=1,
        n_reach=10,
        n_carry=10,
        cameras=("cam_front", "cam_side"),
        image_hw=(32, 32),
    )
    cfg = make_config(
        "smoke",
        {
            **OVERRIDES,
            "train.num_steps": 2,
            "train.val_fraction": 0.0,
            "obs": {
                "mode": "image",
                "cameras": ["cam_front", "cam_side"],
                "lowdim_keys": ["joints", "prev_grip"],
            },
            "encoder.width": 8,
        },
    )
    res = train_policy(cfg, store, tmp_path / "run")
    runner = PolicyRunner.from_checkpoint(res.checkpoint, device="cpu")
    assert [k for k, _ in runner.spec.cameras] == ["cam_front", "cam_side"]
    ep = store.episode(0)
    chunk = runner.predict(
        {k: ep[k][3:5] for k in ("joints", "prev_grip", "cam_front", "cam_side")}
    )
    assert chunk.shape == (16, 16) and np.isfinite(chunk).all()
    with pytest.raises(ValueError, match="cam_side"):
        runner.predict({k: ep[k][3:5] for k in ("joints", "prev_grip", "cam_front")})
