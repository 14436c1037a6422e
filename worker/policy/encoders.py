"""Observation encoder: ResNet-18-style CNNs (GroupNorm, spatial-softmax pooling) per camera.

Plain torch (torchvision does not import beside this torch build). As in Diffusion Policy's
image configs: BatchNorm replaced by GroupNorm with channels // 16 groups (EMA and small batches
make BatchNorm statistics unreliable), robomimic-style spatial softmax (32 keypoints -> x, y)
followed by a linear layer, random crops in training and the centre crop in evaluation.
Images arrive as uint8 (..., H, W, 3) and are scaled to [0, 1] here.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence

import torch
import torch.nn.functional as F  # noqa: N812
from torch import nn


def _gn(channels: int) -> nn.GroupNorm:
    return nn.GroupNorm(max(channels // 16, 1), channels)


class BasicBlock(nn.Module):
    def __init__(self, c_in: int, c_out: int, stride: int) -> None:
        super().__init__()
        self.conv1 = nn.Conv2d(c_in, c_out, 3, stride, 1, bias=False)
        self.norm1 = _gn(c_out)
        self.conv2 = nn.Conv2d(c_out, c_out, 3, 1, 1, bias=False)
        self.norm2 = _gn(c_out)
        self.down: nn.Module = nn.Identity()
        if stride != 1 or c_in != c_out:
            self.down = nn.Sequential(nn.Conv2d(c_in, c_out, 1, stride, bias=False), _gn(c_out))

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        out = F.relu(self.norm1(self.conv1(x)))
        out = self.norm2(self.conv2(out))
        return F.relu(out + self.down(x))


class ResNet18Trunk(nn.Module):
    """ResNet-18 without the classifier: (N, 3, H, W) -> (N, 8 * width, H / 32, W / 32)."""

    def __init__(self, width: int = 64) -> None:
        super().__init__()
        self.stem = nn.Sequential(
            nn.Conv2d(3, width, 7, 2, 3, bias=False),
            _gn(width),
            nn.ReLU(),
            nn.MaxPool2d(3, 2, 1),
        )
        layers = []
        c_in = width
        for i, c in enumerate((width, 2 * width, 4 * width, 8 * width)):
            stride = 1 if i == 0 else 2
            layers += [BasicBlock(c_in, c, stride), BasicBlock(c, c, 1)]
            c_in = c
        self.layers = nn.Sequential(*layers)
        self.out_channels = c_in

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return self.layers(self.stem(x))


class SpatialSoftmax(nn.Module):
    """Keypoints as softmax-weighted mean image coordinates in [-1, 1]: (N, C, h, w) -> (N, 2K)."""

    def __init__(self, in_channels: int, num_keypoints: int = 32, temperature: float = 1.0) -> None:
        super().__init__()
        self.keypoints = nn.Conv2d(in_channels, num_keypoints, 1)
        self.temperature = temperature

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        feat = self.keypoints(x)
        N, K, h, w = feat.shape
        attn = torch.softmax(feat.reshape(N, K, h * w) / self.temperature, dim=-1)
        ys = torch.linspace(-1.0, 1.0, h, device=x.device, dtype=x.dtype)
        xs = torch.linspace(-1.0, 1.0, w, device=x.device, dtype=x.dtype)
        gy, gx = torch.meshgrid(ys, xs, indexing="ij")
        ex = attn @ gx.reshape(h * w, 1)
        ey = attn @ gy.reshape(h * w, 1)
        return torch.cat([ex, ey], dim=-1).reshape(N, 2 * K)


def crop_images(x: torch.Tensor, crop_hw: tuple[int, int], train: bool) -> torch.Tensor:
    """Random (train) or centre (eval) crop of (N, C, H, W); one offset per image."""
    N, C, H, W = x.shape
    ch, cw = crop_hw
    if (ch, cw) == (H, W):
        return x
    if not train:
        top, left = (H - ch) // 2, (W - cw) // 2
        return x[:, :, top : top + ch, left : left + cw]
    top = torch.randint(0, H - ch + 1, (N,), device=x.device)
    left = torch.randint(0, W - cw + 1, (N,), device=x.device)
    rows = (top[:, None] + torch.arange(ch, device=x.device)[None, :])[:, None, :, None]
    cols = (left[:, None] + torch.arange(cw, device=x.device)[None, :])[:, None, None, :]
    n = torch.arange(N, device=x.device)[:, None, None, None]
    c = torch.arange(C, device=x.device)[None, :, None, None]
    return x[n, c, rows, cols]


class ImageEncoder(nn.Module):
    """One camera: crop -> ResNet-18 trunk -> spatial softmax -> Linear(2K, feature_dim)."""

    def __init__(
        self,
        crop_hw: tuple[int, int],
        feature_dim: int = 64,
        num_keypoints: int = 32,
        width: int = 64,
    ) -> None:
        super().__init__()
        self.crop_hw = crop_hw
        self.trunk = ResNet18Trunk(width)
        self.pool = SpatialSoftmax(self.trunk.out_channels, num_keypoints)
        self.proj = nn.Linear(2 * num_keypoints, feature_dim)
        self.feature_dim = feature_dim

    def forward(self, img_uint8: torch.Tensor) -> torch.Tensor:
        # (N, H, W, 3) uint8 -> (N, feature_dim)
        x = img_uint8.permute(0, 3, 1, 2).float().div_(255.0)
        x = crop_images(x, self.crop_hw, self.training)
        return self.proj(self.pool(self.trunk(x)))


class ObsEncoder(nn.Module):
    """Observation window -> global condition (B, n_obs * (Σ camera features + Σ low-dim)).

    `lowdim_dims` maps low-dim keys to their (already normalized) widths; `cameras` lists the
    image keys; `shared` uses one CNN for every camera.
    """

    def __init__(
        self,
        lowdim_dims: Mapping[str, int],
        cameras: Sequence[str],
        n_obs_steps: int,
        image_hw: tuple[int, int] | None = None,
        crop_ratio: float = 0.9,
        feature_dim: int = 64,
        num_keypoints: int = 32,
        width: int = 64,
        shared: bool = False,
    ) -> None:
        super().__init__()
        self.lowdim_keys = list(lowdim_dims)
        self.cameras = list(cameras)
        self.n_obs_steps = n_obs_steps
        self.encoders = nn.ModuleDict()
        per_step = sum(lowdim_dims.values())
        if self.cameras:
            if image_hw is None:
                raise ValueError("image_hw is required when cameras are used")
            crop = (round(image_hw[0] * crop_ratio), round(image_hw[1] * crop_ratio))
            names = ["shared"] if shared else self.cameras
            for name in names:
                self.encoders[name] = ImageEncoder(crop, feature_dim, num_keypoints, width)
            per_step += feature_dim * len(self.cameras)
        self.shared = shared
        self.output_dim = per_step * n_obs_steps

    def forward(self, obs: Mapping[str, torch.Tensor]) -> torch.Tensor:
        """obs[key]: (B, n_obs, D) float for low-dim, (B, n_obs, H, W, 3) uint8 for cameras."""
        feats = []
        B = None
        for cam in self.cameras:
            img = obs[cam]
            B, To = img.shape[:2]
            enc = self.encoders["shared" if self.shared else cam]
            feats.append(enc(img.reshape(B * To, *img.shape[2:])).reshape(B, To, -1))
        for k in self.lowdim_keys:
            feats.append(obs[k])
        x = torch.cat(feats, dim=-1)  # (B, To, per_step)
        return x.reshape(x.shape[0], -1)
