"""Policy configs: documented dataclasses, three presets, overrides from a form/CLI dict.

Presets (figures from bench/bench_policy.py, 1 torch thread, dev machine at load ~4 on 2 cores):
- `smoke`: state mode, a two-level U-Net 64/128 (step embed 32, 1.03 M parameters), 300 steps,
  lr 2e-3 with AdamW betas (0.9, 0.999): seconds. Two wide levels learned far faster per CPU
  second than three narrow ones, and beta1 0.95 plateaued ~8x higher in 1500 steps. For tests
  and pipeline checks; 1500 steps on 5 synthetic episodes reproduce their chunks (see tests).
- `cpu`: state mode (joints, prev_grip, box_pose), U-Net 64/128/256 with a 64-wide step
  embedding (4.26 M parameters), batch 64, 16k steps at lr 1e-3 with AdamW betas (0.9, 0.999)
  on one torch thread: 0.16 s per step alone, 0.19 s beside a second run -> 42-48 min (a
  second thread does not speed up this width). Against lr 3e-4 with
  betas (0.95, 0.999), validation loss was 0.016 vs 0.032 at 2k steps and 0.011 vs 0.014 at
  4k. Samples with DDIM-25 (~0.1 s per chunk, inside the 0.8 s action horizon): the same
  policy evaluated at DDIM-10 / 25 / 50 gave 28 / 64 / 66 % binary success on 50 trials at
  16 N. Knot-point constraint error barely moves (0.81 / 0.76 / 0.75 cm); DDIM-10 knots are
  rougher (mean knot-to-knot second difference 0.044 vs 0.039 rad while holding) and the box
  slides down through the fingers during the carry more often.
- `paper`: image mode (4 cameras, ResNet-18 GN + spatial softmax per camera, joints and
  prev_grip), Diffusion Policy's image U-Net 512/1024/2048 with a 128-wide step embedding
  (308 M parameters with encoders), batch 64, DDPM-100 training, DDIM-10 sampling. A GPU job:
  on this CPU a DDIM-10 chunk takes ~1.9 s and a batch-8 training step ~11 s.

Override keys are dotted paths (`{"train.batch_size": 32}`) or nested dicts
(`{"train": {"batch_size": 32}}`); unknown keys and wrong types raise `ConfigError` naming the
field, so the API can answer 422 with it.
"""

from __future__ import annotations

import dataclasses
import types
import typing
from dataclasses import dataclass, field
from typing import Any, Literal

CAMERAS = ("cam_front", "cam_side", "cam_wrist_left", "cam_wrist_right")


class ConfigError(ValueError):
    """A bad preset name or override; `.field` names the offending key."""

    def __init__(self, field_name: str, message: str) -> None:
        super().__init__(f"{field_name}: {message}")
        self.field = field_name


@dataclass
class ObsConfig:
    """Which observation keys the policy sees (the dataset must provide them)."""

    mode: Literal["state", "image"] = "state"
    lowdim_keys: tuple[str, ...] = ("joints", "prev_grip", "box_pose")
    cameras: tuple[str, ...] = ()


@dataclass
class UnetConfig:
    """ConditionalUnet1D widths; DP low-dim uses 256/512/1024 + 256, image 512/1024/2048 + 128."""

    down_dims: tuple[int, ...] = (256, 512, 1024)
    kernel_size: int = 5
    n_groups: int = 8
    step_embed_dim: int = 256
    cond_predict_scale: bool = True  # FiLM: per-channel scale and bias


@dataclass
class EncoderConfig:
    """Image encoder (image mode only)."""

    shared: bool = False  # one CNN for every camera instead of one each
    crop_ratio: float = 0.9  # random crop in training, centre crop in evaluation
    feature_dim: int = 64  # per camera, after spatial softmax + linear
    num_keypoints: int = 32
    width: int = 64  # ResNet-18 stage widths width * (1, 2, 4, 8)


@dataclass
class DiffusionConfig:
    num_train_timesteps: int = 100  # squared-cosine schedule, epsilon prediction
    clip_sample: bool = True
    num_inference_steps: int = 10
    sampler: Literal["ddim", "ddpm"] = "ddim"


@dataclass
class TrainConfig:
    batch_size: int = 256
    num_steps: int = 20000
    lr: float = 1e-4
    weight_decay: float = 1e-6
    betas: tuple[float, float] = (0.95, 0.999)
    warmup_steps: int = 500
    grad_clip_norm: float = 1.0
    use_ema: bool = True  # EMA weights are the ones evaluated (DP: power 0.75, max 0.9999)
    ema_power: float = 0.75
    ema_max_decay: float = 0.9999
    seed: int = 42
    num_workers: int = 2
    val_fraction: float = 0.05  # held-out episodes
    log_every: int = 50  # metrics.jsonl rows (mean train loss since the last row)
    val_every: int = 1000
    val_batches: int = 4
    checkpoint_every: int = 2000
    keep_checkpoints: int = 2  # most recent kept on disk (the final one always)
    device: str = "auto"  # auto: CUDA when present, else CPU
    torch_threads: int = 0  # 0: leave torch's default


@dataclass
class PolicyConfig:
    preset: str = "custom"
    horizon: int = 16  # predicted actions per chunk
    n_obs_steps: int = 2
    n_action_steps: int = 8  # executed: chunk[n_obs_steps - 1 : n_obs_steps - 1 + n_action_steps]
    obs: ObsConfig = field(default_factory=ObsConfig)
    unet: UnetConfig = field(default_factory=UnetConfig)
    encoder: EncoderConfig = field(default_factory=EncoderConfig)
    diffusion: DiffusionConfig = field(default_factory=DiffusionConfig)
    train: TrainConfig = field(default_factory=TrainConfig)

    def to_dict(self) -> dict[str, Any]:
        return _jsonable(dataclasses.asdict(self))

    @classmethod
    def from_dict(cls, d: dict[str, Any]) -> PolicyConfig:
        cfg = cls()
        _apply(cfg, d, "")
        cfg.validate()
        return cfg

    def validate(self) -> None:
        if self.horizon % 2 ** (len(self.unet.down_dims) - 1):
            raise ConfigError("horizon", "must be divisible by 2 ** (levels - 1)")
        if not 1 <= self.n_obs_steps <= self.horizon:
            raise ConfigError("n_obs_steps", "must be in [1, horizon]")
        if not 1 <= self.n_action_steps <= self.horizon - self.n_obs_steps + 1:
            raise ConfigError("n_action_steps", "must be in [1, horizon - n_obs_steps + 1]")
        if any(d % self.unet.n_groups for d in self.unet.down_dims):
            raise ConfigError("unet.down_dims", "each width must be divisible by n_groups")
        if self.obs.mode == "image" and not self.obs.cameras:
            raise ConfigError("obs.cameras", "image mode needs at least one camera")
        if self.obs.mode == "state" and self.obs.cameras:
            raise ConfigError("obs.cameras", "state mode uses no cameras")
        t = self.train
        for name in ("batch_size", "num_steps", "checkpoint_every", "val_every", "log_every"):
            if getattr(t, name) <= 0:
                raise ConfigError(f"train.{name}", "must be > 0")
        if not 0 <= t.val_fraction < 1:
            raise ConfigError("train.val_fraction", "must be in [0, 1)")
        if not 1 <= self.diffusion.num_inference_steps <= self.diffusion.num_train_timesteps:
            raise ConfigError("diffusion.num_inference_steps", "must be in [1, train steps]")


def _smoke() -> PolicyConfig:
    return PolicyConfig(
        preset="smoke",
        unet=UnetConfig(down_dims=(64, 128), step_embed_dim=32),
        train=TrainConfig(
            batch_size=32,
            num_steps=300,
            lr=2e-3,
            betas=(0.9, 0.999),  # measured: beta1 0.95 plateaus ~8x higher in 1500 steps
            weight_decay=1e-2,
            warmup_steps=20,
            ema_power=0.75,
            num_workers=0,
            val_fraction=0.2,
            log_every=10,
            val_every=100,
            val_batches=2,
            checkpoint_every=100,
        ),
    )


def _cpu() -> PolicyConfig:
    return PolicyConfig(
        preset="cpu",
        unet=UnetConfig(down_dims=(64, 128, 256), step_embed_dim=64),
        diffusion=DiffusionConfig(num_inference_steps=25),  # measured: 10 steps drop the box
        train=TrainConfig(
            batch_size=64,
            num_steps=16000,
            lr=1e-3,
            betas=(0.9, 0.999),
            warmup_steps=500,
            torch_threads=1,  # measured: a second thread adds nothing at this width
        ),
    )


def _paper() -> PolicyConfig:
    return PolicyConfig(
        preset="paper",
        obs=ObsConfig(mode="image", lowdim_keys=("joints", "prev_grip"), cameras=CAMERAS),
        unet=UnetConfig(down_dims=(512, 1024, 2048), step_embed_dim=128),
        train=TrainConfig(batch_size=64, num_steps=200000, lr=1e-4, num_workers=8),
    )


PRESETS = {"smoke": _smoke, "cpu": _cpu, "paper": _paper}


def make_config(preset: str, overrides: dict[str, Any] | None = None) -> PolicyConfig:
    """A preset with `overrides` applied and validated."""
    if preset not in PRESETS:
        raise ConfigError("preset", f"unknown preset {preset!r}; choose from {sorted(PRESETS)}")
    cfg = PRESETS[preset]()
    _apply(cfg, _nest(overrides or {}), "")
    cfg.validate()
    return cfg


def _nest(flat: dict[str, Any]) -> dict[str, Any]:
    out: dict[str, Any] = {}
    for key, value in flat.items():
        parts = key.split(".")
        node = out
        for p in parts[:-1]:
            node = node.setdefault(p, {})
            if not isinstance(node, dict):
                raise ConfigError(key, "conflicting override keys")
        if isinstance(value, dict):
            node.setdefault(parts[-1], {}).update(_nest(value))
        else:
            node[parts[-1]] = value
    return out


def _apply(obj: Any, d: dict[str, Any], prefix: str) -> None:
    hints = typing.get_type_hints(type(obj))
    names = {f.name for f in dataclasses.fields(obj)}
    for key, value in d.items():
        path = f"{prefix}{key}"
        if key not in names:
            raise ConfigError(path, f"unknown field; expected one of {sorted(names)}")
        current = getattr(obj, key)
        if dataclasses.is_dataclass(current):
            if not isinstance(value, dict):
                raise ConfigError(path, "expected a mapping of fields")
            _apply(current, value, path + ".")
        else:
            setattr(obj, key, _coerce(path, hints[key], value))


def _coerce(path: str, tp: Any, value: Any) -> Any:
    origin = typing.get_origin(tp)
    if origin is Literal:
        if value not in typing.get_args(tp):
            raise ConfigError(path, f"must be one of {list(typing.get_args(tp))}")
        return value
    if origin is tuple:
        if not isinstance(value, list | tuple):
            raise ConfigError(path, "expected a list")
        args = typing.get_args(tp)
        elem = args[0]
        if len(args) == 2 and args[1] is Ellipsis or len(args) == 1:
            return tuple(_coerce(path, elem, v) for v in value)
        if len(args) != len(value):
            raise ConfigError(path, f"expected {len(args)} values")
        return tuple(_coerce(path, a, v) for a, v in zip(args, value, strict=True))
    if origin in (typing.Union, types.UnionType):
        raise ConfigError(path, "unsupported type")  # no such fields today
    if tp is bool:
        if not isinstance(value, bool):
            raise ConfigError(path, "expected true or false")
        return value
    if tp is int:
        if isinstance(value, bool) or not isinstance(value, int):
            raise ConfigError(path, "expected an integer")
        return value
    if tp is float:
        if isinstance(value, bool) or not isinstance(value, int | float):
            raise ConfigError(path, "expected a number")
        return float(value)
    if tp is str:
        if not isinstance(value, str):
            raise ConfigError(path, "expected a string")
        return value
    raise ConfigError(path, f"unsupported type {tp}")


def _jsonable(x: Any) -> Any:
    if isinstance(x, dict):
        return {k: _jsonable(v) for k, v in x.items()}
    if isinstance(x, list | tuple):
        return [_jsonable(v) for v in x]
    return x
