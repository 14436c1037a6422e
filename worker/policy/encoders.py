"""Observation encoder: small CNNs (GroupNorm, spatial-softmax pooling) per camera or shared.

Plain torch (torchvision does not import beside this torch build). As in Diffusion Policy's
image configs: BatchNorm replaced by GroupNorm with channels // 16 groups (EMA and small batches
make BatchNorm statistics unreliable), robomimic-style spatial softmax (32 keypoints -> x, y)
followed by a linear layer, random crops in training and the centre crop in evaluation.
Images arrive as uint8 (..., H, W, 3) and are scaled to [0, 1] here. Two trunks: the
ResNet-18 of DP (`resnet18`), and a 4-layer conv-GN-ReLU stack (`conv`) cheap enough to train
four cameras on a CPU; an optional area downsample (`resize`) before the crop trades detail
for a ~(H / resize)^2 cheaper trunk while datasets keep their stored resolution.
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


class ConvTrunk(nn.Module):
    """Four 3x3 conv-GN-ReLU layers, strides 2, 2, 2, 1: (N, 3, H, W) -> (N, 8 width, H/8, W/8).

    The last layer keeps stride 1 so the spatial softmax still sees a usable grid (8x8 from a
    64-px crop) where a ResNet-18 would be down to 2x2.
    """

    def __init__(self, width: int = 16) -> None:
        super().__init__()
        layers: list[nn.Module] = []
        c_in = 3
        for c, stride in zip((width, 2 * width, 4 * width, 8 * width), (2, 2, 2, 1), strict=True):
            layers += [nn.Conv2d(c_in, c, 3, stride, 1, bias=False), _gn(c), nn.ReLU()]
            c_in = c
        self.layers = nn.Sequential(*layers)
        self.out_channels = c_in

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return self.layers(x)


TRUNKS: dict[str, type[ResNet18Trunk] | type[ConvTrunk]] = {
    "resnet18": ResNet18Trunk,
    "conv": ConvTrunk,
}


def resized_hw(image_hw: tuple[int, int], resize: int) -> tuple[int, int]:
    """(H, W) after area-downsampling to height `resize` (aspect kept); 0 keeps the size."""
    H, W = image_hw
    if resize == 0 or resize == H:
        return H, W
    if resize > H:
        raise ValueError(f"encoder.resize {resize} exceeds the image height {H}")
    return resize, max(1, round(W * resize / H))


def area_resize(x: torch.Tensor, hw: tuple[int, int]) -> torch.Tensor:
    """Area downsample of (N, C, H, W) to `hw`: each output pixel is the mean of its input
    cell (PyTorch's adaptive average pooling: floor/ceil cell bounds where H / h is not whole)."""
    H, W = x.shape[-2:]
    if hw == (H, W):
        return x
    if H % hw[0] == 0 and W % hw[1] == 0 and H // hw[0] == W // hw[1]:
        return F.avg_pool2d(x, H // hw[0])  # the same means, ~2x faster than adaptive pooling
    return F.interpolate(x, size=hw, mode="area")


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
    top = torch.randint(0, H - ch + 1, (N,)).tolist()
    left = torch.randint(0, W - cw + 1, (N,)).tolist()
    # one slice per image: ~5-10x faster on a CPU than an advanced-indexing gather
    crops = [
        x[i, :, a : a + ch, b : b + cw] for i, (a, b) in enumerate(zip(top, left, strict=True))
    ]
    return torch.stack(crops)


class ImageEncoder(nn.Module):
    """One camera: [area resize] -> crop -> trunk -> spatial softmax -> Linear(2K, feature_dim)."""

    def __init__(
        self,
        crop_hw: tuple[int, int],
        feature_dim: int = 64,
        num_keypoints: int = 32,
        width: int = 64,
        trunk: str = "resnet18",
        resize_hw: tuple[int, int] | None = None,
    ) -> None:
        super().__init__()
        self.crop_hw = crop_hw
        self.resize_hw = resize_hw
        if trunk not in TRUNKS:
            raise ValueError(f"unknown trunk {trunk!r}; choose from {sorted(TRUNKS)}")
        self.trunk = TRUNKS[trunk](width)
        self.pool = SpatialSoftmax(self.trunk.out_channels, num_keypoints)
        self.proj = nn.Linear(2 * num_keypoints, feature_dim)
        self.feature_dim = feature_dim

    def forward(self, img_uint8: torch.Tensor) -> torch.Tensor:
        # (N, H, W, 3) uint8 -> (N, feature_dim)
        x = img_uint8.permute(0, 3, 1, 2).float().div_(255.0)
        if self.resize_hw is not None:
            x = area_resize(x, self.resize_hw)
        x = crop_images(x, self.crop_hw, self.training)
        return self.proj(self.pool(self.trunk(x)))


class ObsEncoder(nn.Module):
    """Observation window -> global condition (B, n_obs * (Σ camera features + Σ low-dim)).

    `lowdim_dims` maps low-dim keys to their (already normalized) widths; `cameras` lists the
    image keys; `shared` uses one CNN for every camera; `resize` (0: off) area-downsamples
    each image to that height before the crop; `trunk` is a key of `TRUNKS`.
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
        trunk: str = "resnet18",
        resize: int = 0,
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
            hw = resized_hw(image_hw, resize)
            crop = (round(hw[0] * crop_ratio), round(hw[1] * crop_ratio))
            names = ["shared"] if shared else self.cameras
            for name in names:
                self.encoders[name] = ImageEncoder(
                    crop,
                    feature_dim,
                    num_keypoints,
                    width,
                    trunk=trunk,
                    resize_hw=hw if hw != tuple(image_hw) else None,
                )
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
