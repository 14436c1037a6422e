"""DiffusionPolicy: observation encoder + ConditionalUnet1D + noise schedule + normalizer.

Batches (B = batch, To = n_obs_steps, T = horizon, Da = action dim):
  obs[key]  (B, To, D) float low-dim in dataset units, or (B, To, H, W, 3) uint8 images
  action    (B, T, Da) in dataset units
`compute_loss` is the DDPM epsilon-prediction MSE; `predict_action` runs DDIM/DDPM and returns
(B, T, Da) in dataset units; execute chunk[To-1 : To-1+Ta].
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import asdict, dataclass
from typing import Any

import torch
import torch.nn.functional as F  # noqa: N812
from torch import nn

from control.policy_config import PolicyConfig
from control.vocab import ACTIONS
from worker.data.store import is_image_key
from worker.data.views import EpisodeSource
from worker.policy.diffusion import NoiseSchedule
from worker.policy.encoders import ObsEncoder
from worker.policy.guidance import ConstraintGuidance
from worker.policy.nets import ConditionalUnet1D
from worker.policy.normalize import LinearNormalizer


class SpecMismatch(ValueError):
    """A checkpoint's observation/action spec does not match the data or environment."""


@dataclass(frozen=True)
class ObsActionSpec:
    """Shapes the policy consumes and produces; stored in every checkpoint."""

    lowdim: tuple[tuple[str, int], ...]  # (key, width) in encoder order
    cameras: tuple[tuple[str, tuple[int, int]], ...]  # (key, (H, W)), RGB uint8
    action_key: str = ACTIONS
    action_dim: int = 16

    @classmethod
    def from_source(cls, source: EpisodeSource, cfg: PolicyConfig) -> ObsActionSpec:
        missing = [k for k in (*cfg.obs.lowdim_keys, *cfg.obs.cameras) if k not in source.keys]
        if missing or ACTIONS not in source.keys:
            raise SpecMismatch(
                f"dataset lacks keys {missing or ['actions']} needed by the "
                f"{cfg.obs.mode}-mode config; it has {source.keys}"
            )
        low = tuple((k, int(source.array(k).shape[1])) for k in cfg.obs.lowdim_keys)
        cams = tuple((k, tuple(source.array(k).shape[1:3])) for k in cfg.obs.cameras)
        if any(is_image_key(k) for k, _ in low):
            raise SpecMismatch("image keys cannot be low-dim observations")
        return cls(low, cams, ACTIONS, int(source.array(ACTIONS).shape[1]))

    def to_json(self) -> dict[str, Any]:
        d = asdict(self)
        d["lowdim"] = [[k, w] for k, w in self.lowdim]
        d["cameras"] = [[k, list(hw)] for k, hw in self.cameras]
        return d

    @classmethod
    def from_json(cls, d: Mapping[str, Any]) -> ObsActionSpec:
        return cls(
            tuple((str(k), int(w)) for k, w in d["lowdim"]),
            tuple((str(k), (int(hw[0]), int(hw[1]))) for k, hw in d["cameras"]),
            str(d["action_key"]),
            int(d["action_dim"]),
        )

    def differences(self, other: ObsActionSpec) -> list[str]:
        """Human-readable list of what differs (empty when compatible)."""
        out = []
        if self.lowdim != other.lowdim:
            out.append(f"low-dim obs {list(self.lowdim)} != {list(other.lowdim)}")
        if self.cameras != other.cameras:
            out.append(f"cameras {list(self.cameras)} != {list(other.cameras)}")
        if (self.action_key, self.action_dim) != (other.action_key, other.action_dim):
            out.append(
                f"action {self.action_key}({self.action_dim}) != "
                f"{other.action_key}({other.action_dim})"
            )
        return out


class DiffusionPolicy(nn.Module):
    def __init__(
        self, cfg: PolicyConfig, spec: ObsActionSpec, normalizer: LinearNormalizer
    ) -> None:
        super().__init__()
        self.cfg = cfg
        self.spec = spec
        self.normalizer = normalizer
        cams = [k for k, _ in spec.cameras]
        hw = spec.cameras[0][1] if spec.cameras else None
        if len({c[1] for c in spec.cameras}) > 1:
            raise SpecMismatch("all cameras must share one resolution")
        e = cfg.encoder
        self.obs_encoder = ObsEncoder(
            dict(spec.lowdim),
            cams,
            cfg.n_obs_steps,
            image_hw=hw,
            crop_ratio=e.crop_ratio,
            feature_dim=e.feature_dim,
            num_keypoints=e.num_keypoints,
            width=e.width,
            shared=e.shared,
            trunk=e.trunk,
            resize=e.resize,
        )
        u = cfg.unet
        self.unet = ConditionalUnet1D(
            spec.action_dim,
            self.obs_encoder.output_dim,
            down_dims=u.down_dims,
            kernel_size=u.kernel_size,
            n_groups=u.n_groups,
            step_embed_dim=u.step_embed_dim,
            cond_predict_scale=u.cond_predict_scale,
        )
        self.schedule = NoiseSchedule(cfg.diffusion.num_train_timesteps, cfg.diffusion.clip_sample)

    @property
    def device(self) -> torch.device:
        return next(self.parameters()).device

    def encode_obs(self, obs: Mapping[str, torch.Tensor]) -> torch.Tensor:
        """Normalized global condition (B, G) from the first n_obs_steps of each obs key."""
        To = self.cfg.n_obs_steps
        dev = self.device
        x: dict[str, torch.Tensor] = {}
        for k, _ in self.spec.lowdim:
            v = obs[k][:, :To].to(dev, torch.float32)
            x[k] = self.normalizer.normalize(k, v)
        for k, _ in self.spec.cameras:
            x[k] = obs[k][:, :To].to(dev)
        return self.obs_encoder(x)

    def compute_loss(
        self,
        batch: Mapping[str, Any],
        noise: torch.Tensor | None = None,
        timesteps: torch.Tensor | None = None,
        generator: torch.Generator | None = None,
    ) -> torch.Tensor:
        """Epsilon-prediction MSE; pass `noise`/`timesteps` to fix the draw (overfit tests)."""
        dev = self.device
        a = self.normalizer.normalize(self.spec.action_key, batch["action"].to(dev, torch.float32))
        cond = self.encode_obs(batch["obs"])
        B = a.shape[0]
        if noise is None:
            noise = torch.randn(a.shape, generator=generator, device="cpu").to(dev)
        if timesteps is None:
            n = self.schedule.num_train_timesteps
            timesteps = torch.randint(0, n, (B,), generator=generator, device="cpu").to(dev)
        noisy = self.schedule.add_noise(a, noise.to(dev), timesteps.to(dev))
        pred = self.unet(noisy, timesteps.to(dev), cond)
        return F.mse_loss(pred, noise.to(dev))

    @torch.no_grad()
    def predict_action(
        self,
        obs: Mapping[str, torch.Tensor],
        num_inference_steps: int | None = None,
        sampler: str | None = None,
        generator: torch.Generator | None = None,
        guidance: ConstraintGuidance | None = None,
    ) -> torch.Tensor:
        """Sample action chunks (B, horizon, Da) in dataset units; `guidance` pulls the
        samples toward the grasp constraint (worker/policy/guidance.py)."""
        d = self.cfg.diffusion
        cond = self.encode_obs(obs)
        B = cond.shape[0]
        n_steps = num_inference_steps or d.num_inference_steps

        def eps(x: torch.Tensor, t: torch.Tensor) -> torch.Tensor:
            return self.unet(x, t, cond)

        guide = None
        if guidance is not None:
            guide = guidance.bind(
                self.normalizer, self.spec.action_key, n_steps, self.schedule.clip_sample
            )
        x = self.schedule.sample(
            eps,
            (B, self.cfg.horizon, self.spec.action_dim),
            n_steps,
            method=sampler or d.sampler,
            generator=generator,
            device=self.device,
            guide=guide,
        )
        return self.normalizer.unnormalize(self.spec.action_key, x)
