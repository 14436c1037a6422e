"""Diffusion Policy configuration: pydantic models, four presets, overrides from a form or CLI.

The control plane owns it so that the web app validates a training form (422 naming the
field) without importing torch; the worker builds the networks from the same model. The
measurements behind each preset's choices are in docs/results.md ("Training presets").

Override keys are dotted paths (`{"train.batch_size": 32}`) or nested dicts
(`{"train": {"batch_size": 32}}`); unknown keys, wrong types and out-of-range values raise
`ConfigError` whose `.field` is the dotted path.
"""

from __future__ import annotations

from typing import Annotated, Any, Literal

from pydantic import BaseModel, ConfigDict, Field, StrictBool, StrictInt, StrictStr, ValidationError
from pydantic.functional_validators import BeforeValidator

from control.vocab import CAMERA_NAMES, OBS_BOX_POSE, OBS_JOINTS, OBS_PREV_GRIP


class ConfigError(ValueError):
    """A bad preset name or override; `.field` names the offending key."""

    def __init__(self, field_name: str, message: str) -> None:
        super().__init__(f"{field_name}: {message}")
        self.field = field_name


def _number(value: Any) -> Any:
    """Numbers only: JSON true/false and numeric strings are type errors, not 1.0."""
    if isinstance(value, bool) or not isinstance(value, int | float):
        raise ValueError("expected a number")
    return float(value)


Number = Annotated[float, BeforeValidator(_number)]
PosInt = Annotated[StrictInt, Field(gt=0)]


class _Section(BaseModel):
    model_config = ConfigDict(extra="forbid", allow_inf_nan=False, validate_assignment=True)


class ObsConfig(_Section):
    """Which observation keys the policy sees (the dataset must provide them)."""

    mode: Literal["state", "image"] = "state"
    lowdim_keys: tuple[StrictStr, ...] = (OBS_JOINTS, OBS_PREV_GRIP, OBS_BOX_POSE)
    cameras: tuple[Literal[CAMERA_NAMES], ...] = ()  # type: ignore[valid-type]


class UnetConfig(_Section):
    """ConditionalUnet1D widths; DP low-dim uses 256/512/1024 + 256, image 512/1024/2048 + 128."""

    down_dims: tuple[PosInt, ...] = Field(default=(256, 512, 1024), min_length=1, max_length=6)
    kernel_size: Annotated[StrictInt, Field(ge=1, le=15)] = 5
    n_groups: PosInt = 8
    step_embed_dim: PosInt = 256
    cond_predict_scale: StrictBool = True  # FiLM: per-channel scale and bias


class EncoderConfig(_Section):
    """Image encoder (image mode only).

    `trunk`: `resnet18` (DP's, GroupNorm) or `conv` (4 conv-GN-ReLU layers, strides 2/2/2/1,
    a CPU-sized trunk); both end in `width * 8` channels. `resize`: area-downsample every frame
    to this height (aspect kept) before the crop, so a 96-px dataset trains at 64 or 48 px
    without regenerating it; 0 keeps the stored size, and it must not exceed that size.
    """

    shared: StrictBool = False  # one CNN for every camera instead of one each
    crop_ratio: Annotated[Number, Field(gt=0.0, le=1.0)] = 0.9  # random crop in training
    feature_dim: PosInt = 64  # per camera, after spatial softmax + linear
    num_keypoints: PosInt = 32
    width: PosInt = 64  # stage widths width * (1, 2, 4, 8)
    trunk: Literal["resnet18", "conv"] = "resnet18"
    resize: Annotated[StrictInt, Field(ge=0, le=4096)] = 0  # 0: the dataset's resolution


class DiffusionConfig(_Section):
    num_train_timesteps: Annotated[StrictInt, Field(ge=1, le=10_000)] = 100  # squared cosine
    clip_sample: StrictBool = True
    num_inference_steps: Annotated[StrictInt, Field(ge=1, le=10_000)] = 10
    sampler: Literal["ddim", "ddpm"] = "ddim"


class TrainConfig(_Section):
    batch_size: Annotated[StrictInt, Field(gt=0, le=65_536)] = 256
    num_steps: Annotated[StrictInt, Field(gt=0, le=100_000_000)] = 20000
    lr: Annotated[Number, Field(gt=0.0, le=10.0)] = 1e-4
    weight_decay: Annotated[Number, Field(ge=0.0, le=10.0)] = 1e-6
    betas: tuple[
        Annotated[Number, Field(ge=0.0, lt=1.0)], Annotated[Number, Field(ge=0.0, lt=1.0)]
    ] = (0.95, 0.999)
    warmup_steps: Annotated[StrictInt, Field(ge=0)] = 500
    grad_clip_norm: Annotated[Number, Field(gt=0.0)] = 1.0
    use_ema: StrictBool = True  # EMA weights are the ones evaluated (DP: power 0.75)
    ema_power: Annotated[Number, Field(gt=0.0, le=10.0)] = 0.75
    ema_max_decay: Annotated[Number, Field(ge=0.0, le=1.0)] = 0.9999
    seed: Annotated[StrictInt, Field(ge=0, le=2**31 - 1)] = 42
    num_workers: Annotated[StrictInt, Field(ge=0, le=64)] = 2
    # decode the training episodes' camera frames into memory once (worker/data/sampler.py):
    # the loader then copies instead of decompressing; each loader process holds a copy
    images_in_memory: StrictBool = False
    val_fraction: Annotated[Number, Field(ge=0.0, lt=1.0)] = 0.05  # held-out episodes
    log_every: PosInt = 50  # metrics.jsonl rows (mean train loss since the last row)
    val_every: PosInt = 1000
    val_batches: PosInt = 4
    checkpoint_every: PosInt = 2000
    keep_checkpoints: PosInt = 2  # most recent kept on disk (the final one always)
    device: Literal["auto", "cpu", "cuda"] = "auto"  # auto: CUDA when present, else CPU
    torch_threads: Annotated[StrictInt, Field(ge=0, le=256)] = 0  # 0: torch's default


class PolicyConfig(_Section):
    preset: StrictStr = "custom"
    horizon: PosInt = 16  # predicted actions per chunk
    n_obs_steps: PosInt = 2
    n_action_steps: PosInt = 8  # executed: chunk[To - 1 : To - 1 + Ta]
    obs: ObsConfig = ObsConfig()
    unet: UnetConfig = UnetConfig()
    encoder: EncoderConfig = EncoderConfig()
    diffusion: DiffusionConfig = DiffusionConfig()
    train: TrainConfig = TrainConfig()

    def to_dict(self) -> dict[str, Any]:
        return self.model_dump(mode="json")

    @classmethod
    def from_dict(cls, d: dict[str, Any]) -> PolicyConfig:
        return _validated(d)

    def check(self) -> None:
        """Relations between fields (single fields are checked by their types)."""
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
        if self.diffusion.num_inference_steps > self.diffusion.num_train_timesteps:
            raise ConfigError("diffusion.num_inference_steps", "must be in [1, train steps]")


def _validated(d: dict[str, Any]) -> PolicyConfig:
    try:
        cfg = PolicyConfig.model_validate(d)
    except ValidationError as err:
        first = err.errors()[0]
        loc = [str(p) for p in first["loc"] if not isinstance(p, int)]
        msg = first["msg"]
        if first["type"] == "extra_forbidden":
            msg = "unknown field"
        raise ConfigError(".".join(loc) or "config", msg) from None
    cfg.check()
    return cfg


# the cpu preset's networks and schedule, shared by its image variant
_CPU: dict[str, Any] = {
    "unet": {"down_dims": (64, 128, 256), "step_embed_dim": 64},
    "diffusion": {"num_inference_steps": 25},
    "train": {
        "batch_size": 64,
        "num_steps": 16000,
        "lr": 1e-3,
        "betas": (0.9, 0.999),
        "warmup_steps": 500,
        "torch_threads": 1,
    },
}  # fmt: skip

_PRESETS: dict[str, dict[str, Any]] = {
    # seconds on a CPU: tests and pipeline checks
    "smoke": {
        "unet": {"down_dims": (64, 128), "step_embed_dim": 32},
        "train": {
            "batch_size": 32,
            "num_steps": 300,
            "lr": 2e-3,
            "betas": (0.9, 0.999),
            "weight_decay": 1e-2,
            "warmup_steps": 20,
            "ema_power": 0.75,
            "num_workers": 0,
            "val_fraction": 0.2,
            "log_every": 10,
            "val_every": 100,
            "val_batches": 2,
            "checkpoint_every": 100,
        },
    },  # fmt: skip
    # state mode, about 45 minutes on one CPU core
    "cpu": _CPU,
    # image mode on a CPU: 4 cameras area-downsampled 96 -> 48 px (43-px crops, 6x6 keypoint
    # grids), a 4-layer conv-GN trunk per camera, the cpu U-Net; one torch thread (2 OpenMP
    # threads on a busy 2-core machine ran 20x slower); frames decoded into memory once
    "cpu-image": {
        "obs": {
            "mode": "image",
            "lowdim_keys": (OBS_JOINTS, OBS_PREV_GRIP),
            "cameras": CAMERA_NAMES,
        },
        "encoder": {"trunk": "conv", "width": 16, "shared": False, "resize": 48},
        "unet": _CPU["unet"],
        "diffusion": _CPU["diffusion"],
        # frames decoded into memory once: loading is a copy, no loader processes needed
        "train": {**_CPU["train"], "num_workers": 0, "images_in_memory": True},
    },  # fmt: skip
    # the study's image policy: a GPU job
    "paper": {
        "obs": {
            "mode": "image",
            "lowdim_keys": (OBS_JOINTS, OBS_PREV_GRIP),
            "cameras": CAMERA_NAMES,
        },
        "unet": {"down_dims": (512, 1024, 2048), "step_embed_dim": 128},
        "train": {"batch_size": 64, "num_steps": 200000, "lr": 1e-4, "num_workers": 8},
    },  # fmt: skip
}
PRESETS: tuple[str, ...] = tuple(_PRESETS)
PresetName = Literal["smoke", "cpu", "cpu-image", "paper"]


def _nest(flat: dict[str, Any]) -> dict[str, Any]:
    out: dict[str, Any] = {}
    for key, value in flat.items():
        parts = str(key).split(".")
        node = out
        for p in parts[:-1]:
            node = node.setdefault(p, {})
            if not isinstance(node, dict):
                raise ConfigError(key, "conflicting override keys")
        if isinstance(value, dict):
            node.setdefault(parts[-1], {})
            if not isinstance(node[parts[-1]], dict):
                raise ConfigError(key, "conflicting override keys")
            node[parts[-1]].update(_nest(value))
        else:
            node[parts[-1]] = value
    return out


def _merge(base: dict[str, Any], top: dict[str, Any], prefix: str = "") -> dict[str, Any]:
    out = dict(base)
    for key, value in top.items():
        if isinstance(out.get(key), dict):
            if not isinstance(value, dict):
                raise ConfigError(prefix + key, "expected a mapping of fields")
            out[key] = _merge(out[key], value, f"{prefix}{key}.")
        else:
            out[key] = value
    return out


def make_config(preset: str, overrides: dict[str, Any] | None = None) -> PolicyConfig:
    """A preset with `overrides` applied and validated."""
    if preset not in _PRESETS:
        raise ConfigError("preset", f"unknown preset {preset!r}; choose from {sorted(PRESETS)}")
    base = PolicyConfig().model_dump()
    data = _merge(_merge(base, _nest(_PRESETS[preset])), _nest(overrides or {}))
    data["preset"] = preset
    return _validated(data)
