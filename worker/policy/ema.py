"""Exponential moving average of the weights, as Diffusion Policy's EMAModel.

decay(step) = clamp(1 - (1 + step) ** -power, 0, max_decay): an average that forgets the
random initialisation quickly and settles to max_decay (0.9999) late in training. The EMA
copy is what evaluation and inference use.
"""

from __future__ import annotations

import copy

import torch
from torch import nn


class EMA:
    def __init__(self, model: nn.Module, power: float = 0.75, max_decay: float = 0.9999) -> None:
        self.model = copy.deepcopy(model).eval().requires_grad_(False)
        self.power = power
        self.max_decay = max_decay
        self.step = 0

    def decay(self, step: int) -> float:
        return min(max(1.0 - (1.0 + step) ** -self.power, 0.0), self.max_decay)

    @torch.no_grad()
    def update(self, model: nn.Module) -> None:
        d = self.decay(self.step)
        ema_params = dict(self.model.named_parameters())
        for name, p in model.named_parameters():
            ema_params[name].mul_(d).add_(p.detach(), alpha=1.0 - d)
        ema_bufs = dict(self.model.named_buffers())
        for name, b in model.named_buffers():
            ema_bufs[name].copy_(b)
        self.step += 1
