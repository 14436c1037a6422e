"""The `cpu-image` preset and the encoder options behind it: the conv trunk's shapes, the area
downsample's exact values on constructed images, resize-before-crop order, validation naming
the field, and a preset that builds and trains one step on 96-px frames."""

from __future__ import annotations

from typing import get_args

import numpy as np
import pytest
import torch

from control.policy_config import PRESETS, ConfigError, PresetName, make_config
from control.vocab import CAMERA_NAMES, OBS_JOINTS, OBS_PREV_GRIP
from worker.policy.encoders import (
    ConvTrunk,
    ImageEncoder,
    ObsEncoder,
    area_resize,
    crop_images,
    resized_hw,
)
from worker.policy.nets import count_parameters
from worker.policy.normalize import FieldStats, LinearNormalizer
from worker.policy.policy import DiffusionPolicy, ObsActionSpec


def test_preset_names_match_the_literal() -> None:
    assert set(get_args(PresetName)) == set(PRESETS)
    assert "cpu-image" in PRESETS


@pytest.mark.parametrize(
    ("hw", "out"), [((64, 64), (8, 8)), ((43, 43), (6, 6)), ((58, 40), (8, 5))]
)
def test_conv_trunk_shapes(hw: tuple[int, int], out: tuple[int, int]) -> None:
    trunk = ConvTrunk(width=4)
    assert trunk.out_channels == 32
    assert trunk(torch.zeros(2, 3, *hw)).shape == (2, 32, *out)  # strides 2, 2, 2, 1


def test_area_resize_integer_factor_is_the_block_mean() -> None:
    x = torch.arange(2 * 3 * 6 * 6, dtype=torch.float32).reshape(2, 3, 6, 6)
    out = area_resize(x, (3, 3))
    ref = x.numpy().reshape(2, 3, 3, 2, 3, 2).mean(axis=(3, 5))
    np.testing.assert_allclose(out.numpy(), ref, rtol=0, atol=1e-5)


def test_area_resize_fractional_factor_cells() -> None:
    """6 -> 4 rows: cells [0, 2), [1, 3), [3, 5), [4, 6) (floor/ceil bounds), columns alike."""
    x = torch.zeros(1, 1, 6, 6)
    x[0, 0] = torch.tensor([1.0, 2.0, 4.0, 8.0, 16.0, 32.0])[:, None] * torch.ones(6)
    out = area_resize(x, (4, 4))[0, 0]
    rows = torch.tensor([1.5, 3.0, 12.0, 24.0])  # means of rows (1,2), (2,4), (8,16), (16,32)
    assert torch.allclose(out, rows[:, None].expand(4, 4))
    assert area_resize(x, (6, 6)) is x


def test_resized_hw() -> None:
    assert resized_hw((96, 96), 0) == (96, 96)
    assert resized_hw((96, 96), 48) == (48, 48)
    assert resized_hw((96, 128), 48) == (48, 64)
    with pytest.raises(ValueError, match="resize"):
        resized_hw((32, 32), 48)


def test_image_encoder_resizes_before_the_crop() -> None:
    torch.manual_seed(0)
    enc = ImageEncoder((43, 43), 16, 8, 4, trunk="conv", resize_hw=(48, 48)).eval()
    img = torch.randint(0, 256, (3, 96, 96, 3), dtype=torch.uint8)
    x = area_resize(img.permute(0, 3, 1, 2).float() / 255.0, (48, 48))
    ref = enc.proj(enc.pool(enc.trunk(crop_images(x, (43, 43), train=False))))
    with torch.no_grad():
        assert torch.allclose(enc(img), ref.detach(), atol=1e-6)


def test_obs_encoder_resize_sets_the_crop() -> None:
    cams = list(CAMERA_NAMES)
    enc = ObsEncoder({OBS_JOINTS: 14, OBS_PREV_GRIP: 2}, cams, 2, image_hw=(96, 96),
                     crop_ratio=0.9, feature_dim=32, width=4, shared=True, trunk="conv",
                     resize=48)  # fmt: skip
    assert list(enc.encoders) == ["shared"]
    assert enc.encoders["shared"].crop_hw == (43, 43)
    assert enc.output_dim == 2 * (4 * 32 + 16)
    obs = {c: torch.randint(0, 256, (2, 2, 96, 96, 3), dtype=torch.uint8) for c in cams}
    obs |= {OBS_JOINTS: torch.zeros(2, 2, 14), OBS_PREV_GRIP: torch.zeros(2, 2, 2)}
    assert enc(obs).shape == (2, enc.output_dim)
    with pytest.raises(ValueError, match="exceeds"):
        ObsEncoder({OBS_JOINTS: 14}, cams, 2, image_hw=(32, 32), resize=48)


@pytest.mark.parametrize(
    ("overrides", "field"),
    [
        ({"encoder.trunk": "vgg"}, "encoder.trunk"),
        ({"encoder.resize": -1}, "encoder.resize"),
        ({"encoder.resize": 4.5}, "encoder.resize"),
        ({"encoder.resize": True}, "encoder.resize"),
    ],
)
def test_encoder_options_validated(overrides: dict, field: str) -> None:
    with pytest.raises(ConfigError) as err:
        make_config("cpu-image", overrides)
    assert err.value.field == field


def _spec_norm(cfg) -> tuple[ObsActionSpec, LinearNormalizer]:
    spec = ObsActionSpec(((OBS_JOINTS, 14), (OBS_PREV_GRIP, 2)),
                         tuple((c, (96, 96)) for c in cfg.obs.cameras))  # fmt: skip
    g = np.random.default_rng(0)
    data = {OBS_JOINTS: g.normal(size=(50, 14)), OBS_PREV_GRIP: g.uniform(size=(50, 2)),
            "actions": g.normal(size=(50, 16))}  # fmt: skip
    return spec, LinearNormalizer({k: FieldStats.fit(v) for k, v in data.items()})


def test_cpu_image_preset_builds_and_trains_a_step() -> None:
    cfg = make_config("cpu-image")
    assert cfg.obs.mode == "image" and cfg.obs.cameras == CAMERA_NAMES
    assert cfg.obs.lowdim_keys == (OBS_JOINTS, OBS_PREV_GRIP)  # no privileged box pose
    assert cfg.unet.down_dims == make_config("cpu").unet.down_dims == (64, 128, 256)
    assert cfg.train.torch_threads == 1 and cfg.train.num_workers == 0
    assert cfg.train.images_in_memory  # frames decoded once: the loader copies, no workers
    torch.manual_seed(0)
    policy = DiffusionPolicy(cfg, *_spec_norm(cfg))
    n, n_enc = count_parameters(policy), count_parameters(policy.obs_encoder)
    print(f"cpu-image: {n:,d} parameters ({n_enc:,d} in the observation encoder)")
    assert 0 < n_enc < n
    B = 2
    obs = {c: torch.randint(0, 256, (B, 2, 96, 96, 3), dtype=torch.uint8) for c in CAMERA_NAMES}
    obs |= {OBS_JOINTS: torch.randn(B, 2, 14), OBS_PREV_GRIP: torch.rand(B, 2, 2)}
    loss = policy.train().compute_loss({"obs": obs, "action": torch.randn(B, 16, 16)})
    loss.backward()
    assert torch.isfinite(loss)
    grads = [p.grad for p in policy.obs_encoder.parameters()]
    assert all(g is not None for g in grads) and any(g.abs().sum() > 0 for g in grads)
    with torch.no_grad():
        a = policy.eval().predict_action({k: v[:1] for k, v in obs.items()}, 2)
    assert a.shape == (1, 16, 16) and torch.isfinite(a).all()
