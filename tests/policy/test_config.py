"""Presets and overrides: documented fields, validation errors name the field."""

from __future__ import annotations

import pytest

from control.policy_config import PRESETS, ConfigError, PolicyConfig, make_config


@pytest.mark.parametrize("name", sorted(PRESETS))
def test_presets_validate_and_round_trip(name: str) -> None:
    cfg = make_config(name)
    assert cfg.preset == name
    assert (cfg.horizon, cfg.n_obs_steps, cfg.n_action_steps) == (16, 2, 8)
    assert cfg.train.use_ema and cfg.diffusion.num_train_timesteps == 100
    assert PolicyConfig.from_dict(cfg.to_dict()) == cfg


def test_paper_preset_is_image_mode_with_dp_image_widths() -> None:
    cfg = make_config("paper")
    assert cfg.obs.mode == "image" and len(cfg.obs.cameras) == 4
    assert cfg.unet.down_dims == (512, 1024, 2048) and cfg.unet.step_embed_dim == 128
    assert "box_pose" not in cfg.obs.lowdim_keys


def test_overrides_dotted_and_nested() -> None:
    cfg = make_config("cpu", {"train.batch_size": 32, "unet": {"down_dims": [32, 64, 128]}})
    assert cfg.train.batch_size == 32 and cfg.unet.down_dims == (32, 64, 128)
    cfg = make_config("smoke", {"train.lr": 1, "diffusion.sampler": "ddpm"})
    assert cfg.train.lr == 1.0 and isinstance(cfg.train.lr, float)


@pytest.mark.parametrize(
    ("overrides", "field"),
    [
        ({"train.batch_sise": 3}, "train.batch_sise"),
        ({"train.batch_size": "big"}, "train.batch_size"),
        ({"train.batch_size": 0}, "train.batch_size"),
        ({"diffusion.sampler": "euler"}, "diffusion.sampler"),
        ({"horizon": 15}, "horizon"),
        ({"train": 3}, "train"),
        ({"obs.cameras": ["cam_front"]}, "obs.cameras"),
        ({"train.use_ema": 1}, "train.use_ema"),
    ],
)
def test_bad_overrides_name_the_field(overrides: dict, field: str) -> None:
    with pytest.raises(ConfigError) as err:
        make_config("smoke", overrides)
    assert err.value.field == field


def test_unknown_preset() -> None:
    with pytest.raises(ConfigError) as err:
        make_config("gpu")
    assert err.value.field == "preset"
