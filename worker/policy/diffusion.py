"""DDPM training noise and DDPM/DDIM sampling, written to match diffusers' schedulers as
configured by Diffusion Policy (squared-cosine betas, epsilon prediction, clip_sample,
DDPM `fixed_small` variance, DDIM eta = 0 with `set_alpha_to_one`, "leading" timesteps).

Closed forms (Ho et al. 2020; Song et al. 2021), with ᾱ_t = alphas_cumprod[t]:
  q(x_t | x_0) = N(√ᾱ_t x_0, (1 - ᾱ_t) I)
  x̂_0 = (x_t - √(1 - ᾱ_t) ε̂) / √ᾱ_t, clipped to [-1, 1] when clip_sample
  DDPM:  x_{t'} = √ᾱ_{t'} β_t/(1-ᾱ_t) x̂_0 + √α_t (1-ᾱ_{t'})/(1-ᾱ_t) x_t + σ_t z,
         α_t = ᾱ_t/ᾱ_{t'}, β_t = 1 - α_t, σ_t² = (1-ᾱ_{t'})/(1-ᾱ_t) β_t
  DDIM:  x_{t'} = √ᾱ_{t'} x̂_0 + √(1 - ᾱ_{t'}) ε̂
"""

from __future__ import annotations

import math
from collections.abc import Callable

import numpy as np
import torch

EpsModel = Callable[[torch.Tensor, torch.Tensor], torch.Tensor]
Guide = Callable[[torch.Tensor, int], torch.Tensor]  # (x̂0, step index) -> x̂0 (guidance.py)


def squaredcos_betas(num_steps: int, max_beta: float = 0.999, s: float = 0.008) -> np.ndarray:
    """Nichol & Dhariwal's cosine schedule: β_i = min(1 - ᾱ((i+1)/T) / ᾱ(i/T), max_beta)."""

    def alpha_bar(u: float) -> float:
        return math.cos((u + s) / (1 + s) * math.pi / 2) ** 2

    return np.array(
        [
            min(1 - alpha_bar((i + 1) / num_steps) / alpha_bar(i / num_steps), max_beta)
            for i in range(num_steps)
        ],
        dtype=np.float64,
    )


class NoiseSchedule:
    """Betas and cumulative alphas for `num_train_timesteps` steps (float64 on the host)."""

    def __init__(self, num_train_timesteps: int = 100, clip_sample: bool = True) -> None:
        self.num_train_timesteps = int(num_train_timesteps)
        self.clip_sample = bool(clip_sample)
        self.betas = squaredcos_betas(self.num_train_timesteps)
        self.alphas_cumprod = np.cumprod(1.0 - self.betas)

    # ---- training ------------------------------------------------------------------------
    def add_noise(self, x0: torch.Tensor, noise: torch.Tensor, t: torch.Tensor) -> torch.Tensor:
        """Sample q(x_t | x_0) for per-item steps t (B,); x0, noise (B, ...)."""
        ac = torch.as_tensor(self.alphas_cumprod, dtype=x0.dtype, device=x0.device)[t]
        shape = (-1,) + (1,) * (x0.ndim - 1)
        return ac.sqrt().reshape(shape) * x0 + (1 - ac).sqrt().reshape(shape) * noise

    # ---- sampling ------------------------------------------------------------------------
    def timesteps(self, num_inference_steps: int) -> list[int]:
        """Descending steps ("leading" spacing), e.g. 10 of 100 -> 90, 80, ..., 0."""
        n = int(num_inference_steps)
        if not 1 <= n <= self.num_train_timesteps:
            raise ValueError(f"inference steps must be in [1, {self.num_train_timesteps}]")
        ratio = self.num_train_timesteps // n
        return [int(v) for v in (np.arange(n) * ratio).round()[::-1]]

    def _alpha_prev(self, t_prev: int) -> float:
        return float(self.alphas_cumprod[t_prev]) if t_prev >= 0 else 1.0

    def predict_x0(self, x_t: torch.Tensor, eps: torch.Tensor, t: int) -> torch.Tensor:
        ab = float(self.alphas_cumprod[t])
        x0 = (x_t - math.sqrt(1 - ab) * eps) / math.sqrt(ab)
        return x0.clamp(-1.0, 1.0) if self.clip_sample else x0

    def ddim_step(self, x_t: torch.Tensor, eps: torch.Tensor, t: int, t_prev: int) -> torch.Tensor:
        return self.ddim_from_x0(self.predict_x0(x_t, eps, t), eps, t_prev)

    def ddim_from_x0(self, x0: torch.Tensor, eps: torch.Tensor, t_prev: int) -> torch.Tensor:
        ab_prev = self._alpha_prev(t_prev)
        return math.sqrt(ab_prev) * x0 + math.sqrt(1 - ab_prev) * eps

    def ddpm_step(
        self,
        x_t: torch.Tensor,
        eps: torch.Tensor,
        t: int,
        t_prev: int,
        generator: torch.Generator | None = None,
    ) -> torch.Tensor:
        return self.ddpm_from_x0(x_t, self.predict_x0(x_t, eps, t), t, t_prev, generator)

    def ddpm_from_x0(
        self,
        x_t: torch.Tensor,
        x0: torch.Tensor,
        t: int,
        t_prev: int,
        generator: torch.Generator | None = None,
    ) -> torch.Tensor:
        ab = float(self.alphas_cumprod[t])
        ab_prev = self._alpha_prev(t_prev)
        alpha = ab / ab_prev
        beta = 1 - alpha
        mean = (math.sqrt(ab_prev) * beta / (1 - ab)) * x0 + (
            math.sqrt(alpha) * (1 - ab_prev) / (1 - ab)
        ) * x_t
        if t == 0:
            return mean
        var = max((1 - ab_prev) / (1 - ab) * beta, 1e-20)
        z = _randn(x_t.shape, generator, x_t.device, x_t.dtype)
        return mean + math.sqrt(var) * z

    def sample(
        self,
        eps_model: EpsModel,
        shape: tuple[int, ...],
        num_inference_steps: int,
        method: str = "ddim",
        generator: torch.Generator | None = None,
        device: torch.device | str = "cpu",
        dtype: torch.dtype = torch.float32,
        guide: Guide | None = None,
    ) -> torch.Tensor:
        """Run the reverse process from N(0, I); `eps_model(x_t, t (B,))` predicts the noise.

        `guide(x̂0, i)` may replace the clean estimate of denoising step i (0 = the first)
        before the step uses it (constraint guidance); without one the steps are the plain ones.
        """
        if method not in ("ddim", "ddpm"):
            raise ValueError(f"unknown sampler {method!r} (ddim or ddpm)")
        x = _randn(shape, generator, torch.device(device), dtype)
        steps = self.timesteps(num_inference_steps)
        ratio = self.num_train_timesteps // num_inference_steps
        for i, t in enumerate(steps):
            t_batch = torch.full((shape[0],), t, device=device, dtype=torch.long)
            eps = eps_model(x, t_batch)
            if guide is not None:
                x0 = guide(self.predict_x0(x, eps, t), i)
                if method == "ddim":
                    x = self.ddim_from_x0(x0, eps, t - ratio)
                else:
                    x = self.ddpm_from_x0(x, x0, t, t - ratio, generator)
            elif method == "ddim":
                x = self.ddim_step(x, eps, t, t - ratio)
            else:
                x = self.ddpm_step(x, eps, t, t - ratio, generator)
        return x


def _randn(
    shape: tuple[int, ...], generator: torch.Generator | None, device: torch.device, dtype
) -> torch.Tensor:
    """Normal draws from `generator`'s device (a seeded CPU generator also serves CUDA)."""
    where = generator.device if generator is not None else device
    return torch.randn(shape, generator=generator, device=where, dtype=dtype).to(device)
