"""Training loop: AdamW, warmup + cosine LR, EMA, gradient clipping, held-out validation,
periodic atomic checkpoints, resume from the last one, cancellation.

Entry point for the job layer::

    result = train_policy(cfg, source, run_dir, dataset_id=..., on_progress=cb, should_cancel=f)

`on_progress(step, total, metrics)` is called after every step (the job layer throttles); if it
raises (JobCancelled, JobInterrupted), a checkpoint of the current step is written and the
exception propagates. `should_cancel()` returning True stops after a checkpoint, with
`result.status == "cancelled"`. With `resume=True` a run directory holding checkpoints
continues from the latest one (same model config and data spec required).
"""

from __future__ import annotations

import json
import math
import shutil
import time
from collections.abc import Callable, Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import torch
from torch.utils.data import DataLoader, Sampler

from control.policy_config import PolicyConfig
from control.vocab import OBS_BOX_POSE
from worker.data.sampler import PolicyWindowDataset, WindowSpec, split_episodes
from worker.data.store import EpisodeStore
from worker.data.views import EpisodeView
from worker.policy.checkpoint import (
    Checkpoint,
    check_spec,
    checkpoint_path,
    list_checkpoints,
    read_checkpoint,
    restore_optimizer,
    save_checkpoint,
)
from worker.policy.ema import EMA
from worker.policy.normalize import LinearNormalizer
from worker.policy.policy import DiffusionPolicy, ObsActionSpec, SpecMismatch

ProgressFn = Callable[[int, int, dict[str, Any]], None]


@dataclass
class TrainResult:
    status: str  # "completed" or "cancelled"
    step: int
    checkpoint: Path
    metrics: dict[str, Any] = field(default_factory=dict)
    resumed_from: int | None = None


def resolve_device(name: str) -> torch.device:
    if name == "auto":
        return torch.device("cuda" if torch.cuda.is_available() else "cpu")
    return torch.device(name)


def lr_at(step: int, cfg: PolicyConfig) -> float:
    """Linear warmup to cfg.train.lr, then cosine decay to 0 at num_steps."""
    t = cfg.train
    if step < t.warmup_steps:
        return t.lr * (step + 1) / t.warmup_steps
    progress = (step - t.warmup_steps) / max(1, t.num_steps - t.warmup_steps)
    return t.lr * 0.5 * (1.0 + math.cos(math.pi * min(progress, 1.0)))


class _StreamSampler(Sampler[list[int]]):
    """Endless batches from concatenated seeded permutations; starts at batch `start`.

    Batch b of a run is a function of (seed, b) only, so a resumed run sees the batches the
    uninterrupted one would have seen.
    """

    def __init__(self, n: int, batch_size: int, seed: int, start: int) -> None:
        self.n, self.batch_size, self.seed, self.start = n, batch_size, seed, start

    def __iter__(self) -> Iterator[list[int]]:
        pos = self.start * self.batch_size
        epoch, offset = divmod(pos, self.n)
        perm = np.random.default_rng([self.seed, epoch]).permutation(self.n)
        while True:
            batch: list[int] = []
            while len(batch) < self.batch_size:
                take = min(self.batch_size - len(batch), self.n - offset)
                batch += perm[offset : offset + take].tolist()
                offset += take
                if offset == self.n:
                    epoch, offset = epoch + 1, 0
                    perm = np.random.default_rng([self.seed, epoch]).permutation(self.n)
            yield batch


def _episode_views(
    source: EpisodeStore | EpisodeView, cfg: PolicyConfig
) -> tuple[EpisodeView, EpisodeView | None]:
    parent = source.parent if isinstance(source, EpisodeView) else source
    parent_idx = (
        list(source.indices) if isinstance(source, EpisodeView) else list(range(source.n_episodes))
    )
    train_pos, val_pos = split_episodes(len(parent_idx), cfg.train.val_fraction, cfg.train.seed)
    train = EpisodeView(parent, [parent_idx[i] for i in train_pos])
    val = EpisodeView(parent, [parent_idx[i] for i in val_pos]) if val_pos else None
    return train, val


# Rotation blocks normalized with one shared scale (see normalize.py): box_pose is
# position (3) + quaternion xyzw (4).
SHARED_SCALE_BLOCKS: dict[str, tuple[tuple[int, int], ...]] = {OBS_BOX_POSE: ((3, 7),)}


def fit_normalizer(source: EpisodeView, spec: ObsActionSpec) -> LinearNormalizer:
    """Min/max of actions and low-dim observations over the training episodes."""
    keys = [spec.action_key, *(k for k, _ in spec.lowdim)]
    data = {}
    for k in keys:
        arr = source.array(k)
        data[k] = np.concatenate(
            [arr[a:b] for a, b in (source.episode_range(i) for i in range(source.n_episodes))]
        )
    return LinearNormalizer.fit(data, SHARED_SCALE_BLOCKS)


def _model_part(cfg_dict: dict[str, Any]) -> dict[str, Any]:
    return {k: v for k, v in cfg_dict.items() if k not in ("train", "preset")}


class _MetricsLog:
    """run_dir/metrics.jsonl: one JSON line per logged step (the pages plot it)."""

    def __init__(self, path: Path, resume_step: int) -> None:
        self.path = path
        if path.exists():
            keep = [
                ln
                for ln in path.read_text().splitlines()
                if ln and json.loads(ln)["step"] <= resume_step
            ]
            path.write_text("".join(ln + "\n" for ln in keep))

    def write(self, row: dict[str, Any]) -> None:
        with self.path.open("a") as f:
            f.write(json.dumps(row) + "\n")


def _validate(
    model: DiffusionPolicy, loader: DataLoader | None, n_batches: int, seed: int
) -> float | None:
    if loader is None:
        return None
    was_training = model.training
    model.eval()
    g = torch.Generator().manual_seed(seed)
    losses = []
    with torch.no_grad():
        for i, batch in enumerate(loader):
            if i >= n_batches:
                break
            losses.append(float(model.compute_loss(batch, generator=g)))
    model.train(was_training)
    return float(np.mean(losses)) if losses else None


def train_policy(
    cfg: PolicyConfig,
    source: EpisodeStore | EpisodeView,
    run_dir: str | Path,
    *,
    dataset_id: str | int | None = None,
    on_progress: ProgressFn | None = None,
    should_cancel: Callable[[], bool] | None = None,
    resume: bool = True,
) -> TrainResult:
    """Train (or continue training) a DiffusionPolicy on `source`; see the module docstring."""
    cfg.check()
    t = cfg.train
    run_dir = Path(run_dir)
    run_dir.mkdir(parents=True, exist_ok=True)
    if t.torch_threads > 0:
        torch.set_num_threads(t.torch_threads)
    device = resolve_device(t.device)
    spec = ObsActionSpec.from_source(source, cfg)
    train_src, val_src = _episode_views(source, cfg)

    previous = list_checkpoints(run_dir) if resume else []
    ckpt: Checkpoint | None = read_checkpoint(previous[-1]) if previous else None
    if ckpt is not None:
        check_spec(ckpt, spec)
        if _model_part(ckpt.meta["config"]) != _model_part(cfg.to_dict()):
            raise SpecMismatch(
                f"{ckpt.path} was trained with a different model config; use a new run directory"
            )
        normalizer = ckpt.normalizer
    else:
        normalizer = fit_normalizer(train_src, spec)

    torch.manual_seed(t.seed)
    policy = DiffusionPolicy(cfg, spec, normalizer).to(device)
    ema = EMA(policy, t.ema_power, t.ema_max_decay) if t.use_ema else None
    opt = torch.optim.AdamW(
        policy.parameters(), lr=t.lr, betas=t.betas, weight_decay=t.weight_decay
    )
    step = 0
    if ckpt is not None:
        policy.load_state_dict(ckpt.state_dict("model"))
        if ema is not None:
            ema.model.load_state_dict(ckpt.state_dict("ema" if ckpt.meta["has_ema"] else "model"))
            ema.step = int(ckpt.meta.get("ema_step", ckpt.step))
        restore_optimizer(opt, ckpt)
        rng = ckpt.train_state().get("rng.torch")
        if rng is not None:
            torch.set_rng_state(rng)
        step = ckpt.step
    resumed_from = step if ckpt is not None else None

    wspec = WindowSpec(
        obs_keys=tuple(k for k, _ in spec.lowdim) + tuple(k for k, _ in spec.cameras),
        action_key=spec.action_key,
        horizon=cfg.horizon,
        n_obs_steps=cfg.n_obs_steps,
        n_action_steps=cfg.n_action_steps,
    )
    train_ds = PolicyWindowDataset(train_src, wspec, images_in_memory=t.images_in_memory)
    # loaders get their own generator: creating an iterator must not draw from the global RNG,
    # or a resumed run would diverge from an uninterrupted one
    loader_kw: dict[str, Any] = {
        "num_workers": t.num_workers,
        "pin_memory": device.type == "cuda",
        "generator": torch.Generator().manual_seed(t.seed + step),
    }
    if t.num_workers > 0:
        loader_kw |= {"persistent_workers": False, "prefetch_factor": 4}
    train_loader = DataLoader(
        train_ds,
        batch_sampler=_StreamSampler(len(train_ds), t.batch_size, t.seed, step),
        **loader_kw,
    )
    val_loader = None
    if val_src is not None:
        val_ds = PolicyWindowDataset(val_src, wspec)
        val_idx = np.random.default_rng(t.seed + 1).permutation(len(val_ds))
        val_idx = val_idx[: t.val_batches * t.batch_size].tolist()
        val_loader = DataLoader(
            torch.utils.data.Subset(val_ds, val_idx),
            batch_size=t.batch_size,
            num_workers=0,
            generator=torch.Generator().manual_seed(t.seed),
        )

    log = _MetricsLog(run_dir / "metrics.jsonl", step)
    metrics: dict[str, Any] = dict(ckpt.meta.get("metrics", {})) if ckpt else {}
    last_saved = step
    t0, step0 = time.monotonic(), step

    def save(at: int) -> Path:
        nonlocal last_saved
        p = save_checkpoint(
            checkpoint_path(run_dir, at),
            policy=policy,
            ema_model=ema.model if ema else None,
            optimizer=opt,
            step=at,
            dataset_id=dataset_id,
            metrics=metrics,
            extra={"ema_step": ema.step if ema else 0, "train_episodes": len(train_src)},
        )
        last_saved = at
        for old in list_checkpoints(run_dir)[: -max(1, t.keep_checkpoints)]:
            if old != p:
                _rmtree(old)
        return p

    def ensure_saved() -> Path:
        existing = list_checkpoints(run_dir)
        if step != last_saved or not existing:
            return save(step)
        return existing[-1]

    policy.train()
    batches = iter(train_loader)
    running: list[float] = []
    try:
        while step < t.num_steps:
            if should_cancel is not None and should_cancel():
                return TrainResult("cancelled", step, ensure_saved(), metrics, resumed_from)
            batch = next(batches)
            for g in opt.param_groups:
                g["lr"] = lr_at(step, cfg)
            loss = policy.compute_loss(batch)
            opt.zero_grad(set_to_none=True)
            loss.backward()
            grad_norm = torch.nn.utils.clip_grad_norm_(policy.parameters(), t.grad_clip_norm)
            opt.step()
            if ema is not None:
                ema.update(policy)
            step += 1
            running.append(float(loss.detach()))
            metrics["loss"] = running[-1]
            metrics["lr"] = opt.param_groups[0]["lr"]
            row: dict[str, Any] | None = None
            if step % t.log_every == 0 or step == t.num_steps:
                row = {
                    "step": step,
                    "loss": float(np.mean(running)),
                    "lr": metrics["lr"],
                    "grad_norm": float(grad_norm),
                }
                running = []
            if step % t.val_every == 0 or step == t.num_steps:
                val = _validate(ema.model if ema else policy, val_loader, t.val_batches, t.seed)
                if val is not None:
                    metrics["val_loss"] = val
                    row = {**(row or {"step": step}), "val_loss": val}
            if row is not None:
                log.write(row)
            elapsed = time.monotonic() - t0
            rate = (step - step0) / elapsed if elapsed > 0 else 0.0
            metrics["samples_per_s"] = rate * t.batch_size
            metrics["eta_s"] = (t.num_steps - step) / rate if rate > 0 else None
            if step % t.checkpoint_every == 0 and step != t.num_steps:
                save(step)
            if on_progress is not None:
                on_progress(step, t.num_steps, dict(metrics))
    except BaseException:
        if step != last_saved:
            save(step)  # keep the work done so far: a cancelled/interrupted job resumes here
        raise
    return TrainResult("completed", step, ensure_saved(), metrics, resumed_from)


def _rmtree(p: Path) -> None:
    shutil.rmtree(p, ignore_errors=True)
