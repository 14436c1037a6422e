"""Self-describing, unpickle-free checkpoints: safetensors weights + a JSON description.

A checkpoint is a directory ``<run>/checkpoints/step_0001000/`` with
  checkpoint.json      format, config, obs/action spec, normalizer, dataset id, git revision,
                       step, metrics, optimizer hyper-parameters
  weights.safetensors  "model.<name>" and "ema.<name>" tensors
  train_state.safetensors  AdamW moments ("opt.<param>.<name>") and the torch RNG state
Written into ``<name>.tmp`` and renamed, so a crash never leaves a half checkpoint under the
final name. Nothing is ever unpickled.
"""

from __future__ import annotations

import json
import shutil
import subprocess
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import torch
from safetensors.torch import load_file, save_file
from torch import nn

from control.policy_config import PolicyConfig
from worker.policy.normalize import LinearNormalizer
from worker.policy.policy import DiffusionPolicy, ObsActionSpec, SpecMismatch

FORMAT = "constraint-lab-policy"
VERSION = 1
CKPT_PREFIX = "step_"


class CheckpointError(RuntimeError):
    """Not a checkpoint, or its weights do not fit the architecture it describes."""


@dataclass
class Checkpoint:
    path: Path
    meta: dict[str, Any]
    weights: dict[str, torch.Tensor]

    @property
    def step(self) -> int:
        return int(self.meta["step"])

    @property
    def config(self) -> PolicyConfig:
        return PolicyConfig.from_dict(self.meta["config"])

    @property
    def spec(self) -> ObsActionSpec:
        return ObsActionSpec.from_json(self.meta["spec"])

    @property
    def normalizer(self) -> LinearNormalizer:
        return LinearNormalizer.from_json(self.meta["normalizer"])

    def state_dict(self, which: str) -> dict[str, torch.Tensor]:
        """ "model" or "ema" weights."""
        pre = which + "."
        sd = {k[len(pre) :]: v for k, v in self.weights.items() if k.startswith(pre)}
        if not sd:
            raise CheckpointError(f"{self.path} has no {which!r} weights")
        return sd

    def train_state(self) -> dict[str, torch.Tensor]:
        f = self.path / "train_state.safetensors"
        return load_file(str(f)) if f.exists() else {}


def git_revision(cwd: Path | None = None) -> str:
    """HEAD of the repository this code runs from ("unknown" outside git / before a commit)."""
    try:
        out = subprocess.run(
            ["git", "rev-parse", "HEAD"],
            cwd=cwd or Path(__file__).resolve().parent,
            capture_output=True,
            text=True,
            timeout=5,
        )
    except (OSError, subprocess.SubprocessError):
        return "unknown"
    return out.stdout.strip() if out.returncode == 0 else "unknown"


def _optimizer_tensors(opt: torch.optim.Optimizer) -> tuple[dict[str, torch.Tensor], list]:
    sd = opt.state_dict()
    tensors = {}
    for idx, state in sd["state"].items():
        for name, value in state.items():
            t = value if torch.is_tensor(value) else torch.tensor(value)
            tensors[f"opt.{idx}.{name}"] = t.detach().cpu().contiguous()
    groups = json.loads(json.dumps(sd["param_groups"]))
    return tensors, groups


def restore_optimizer(opt: torch.optim.Optimizer, ckpt: Checkpoint) -> None:
    """Load AdamW moments and hyper-parameters saved by `save_checkpoint`."""
    groups = ckpt.meta.get("optimizer")
    if groups is None:
        raise CheckpointError(f"{ckpt.path} holds no optimizer state")
    for g in groups:
        if "betas" in g:
            g["betas"] = tuple(g["betas"])
    state: dict[int, dict[str, torch.Tensor]] = {}
    for key, value in ckpt.train_state().items():
        if key.startswith("opt."):
            _, idx, name = key.split(".", 2)
            state.setdefault(int(idx), {})[name] = value
    opt.load_state_dict({"state": state, "param_groups": groups})


def save_checkpoint(
    path: Path,
    *,
    policy: DiffusionPolicy,
    ema_model: nn.Module | None,
    optimizer: torch.optim.Optimizer | None,
    step: int,
    dataset_id: str | int | None = None,
    metrics: dict[str, Any] | None = None,
    extra: dict[str, Any] | None = None,
) -> Path:
    """Write a checkpoint directory atomically (tmp dir + rename) and return its path."""
    path = Path(path)
    tmp = path.with_name(path.name + ".tmp")
    if tmp.exists():
        shutil.rmtree(tmp)
    tmp.mkdir(parents=True)
    weights = {f"model.{k}": v.detach().cpu().contiguous() for k, v in policy.state_dict().items()}
    if ema_model is not None:
        weights |= {
            f"ema.{k}": v.detach().cpu().contiguous() for k, v in ema_model.state_dict().items()
        }
    save_file(weights, str(tmp / "weights.safetensors"))
    train_tensors = {"rng.torch": torch.get_rng_state()}
    groups = None
    if optimizer is not None:
        opt_tensors, groups = _optimizer_tensors(optimizer)
        train_tensors |= opt_tensors
    save_file(train_tensors, str(tmp / "train_state.safetensors"))
    meta = {
        "format": FORMAT,
        "version": VERSION,
        "step": int(step),
        "config": policy.cfg.to_dict(),
        "spec": policy.spec.to_json(),
        "normalizer": policy.normalizer.to_json(),
        "dataset_id": dataset_id,
        "git_revision": git_revision(),
        "metrics": metrics or {},
        "optimizer": groups,
        "has_ema": ema_model is not None,
        **(extra or {}),
    }
    (tmp / "checkpoint.json").write_text(json.dumps(meta, indent=1))
    if path.exists():
        old = path.with_name(path.name + ".old")
        path.rename(old)
        tmp.rename(path)
        shutil.rmtree(old)
    else:
        tmp.rename(path)
    return path


def read_checkpoint(path: str | Path) -> Checkpoint:
    path = Path(path)
    meta_file = path / "checkpoint.json"
    if not meta_file.exists():
        raise CheckpointError(f"no checkpoint at {path} (checkpoint.json missing)")
    meta = json.loads(meta_file.read_text())
    if meta.get("format") != FORMAT:
        raise CheckpointError(f"{path} is not a {FORMAT} checkpoint")
    if int(meta.get("version", -1)) > VERSION:
        raise CheckpointError(f"{path} has format version {meta['version']} > {VERSION}")
    return Checkpoint(path, meta, load_file(str(path / "weights.safetensors")))


def check_spec(ckpt: Checkpoint, expected: ObsActionSpec) -> None:
    """Refuse a checkpoint whose obs/action spec differs from `expected`, saying how."""
    diffs = ckpt.spec.differences(expected)
    if diffs:
        raise SpecMismatch(
            f"checkpoint {ckpt.path} (dataset {ckpt.meta.get('dataset_id')}) does not fit this "
            "environment: " + "; ".join(f"checkpoint {d}" for d in diffs)
        )


def build_policy(ckpt: Checkpoint, which: str = "ema") -> DiffusionPolicy:
    """The policy a checkpoint describes, with its `which` ("ema" or "model") weights."""
    if which == "ema" and not ckpt.meta.get("has_ema", False):
        which = "model"
    policy = DiffusionPolicy(ckpt.config, ckpt.spec, ckpt.normalizer)
    try:
        policy.load_state_dict(ckpt.state_dict(which), strict=True)
    except RuntimeError as exc:
        raise CheckpointError(f"{ckpt.path}: weights do not fit its config: {exc}") from exc
    return policy.eval()


def load_policy(
    path: str | Path,
    expected_spec: ObsActionSpec | None = None,
    which: str = "ema",
    device: str | torch.device = "cpu",
) -> tuple[DiffusionPolicy, Checkpoint]:
    """Read, validate against `expected_spec` (when given) and build a policy on `device`."""
    ckpt = read_checkpoint(path)
    if expected_spec is not None:
        check_spec(ckpt, expected_spec)
    return build_policy(ckpt, which).to(device), ckpt


def list_checkpoints(run_dir: Path) -> list[Path]:
    """Complete checkpoints of a run, oldest first."""
    root = Path(run_dir) / "checkpoints"
    if not root.exists():
        return []
    done = [
        p
        for p in root.iterdir()
        if p.is_dir() and p.name.startswith(CKPT_PREFIX) and p.name[len(CKPT_PREFIX) :].isdigit()
    ]
    return sorted(done, key=lambda p: int(p.name[len(CKPT_PREFIX) :]))


def checkpoint_path(run_dir: Path, step: int) -> Path:
    return Path(run_dir) / "checkpoints" / f"{CKPT_PREFIX}{step:07d}"
