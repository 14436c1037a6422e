"""Networks: shapes, parameter counts against the reference architecture, encoder pieces, and
a fixed-batch overfit.

Documented parameter counts (16-D actions, obs horizon 2):
- ConditionalUnet1D 256/512/1024, step embed 256, kernel 5, 8 groups, FiLM, 46-D state
  condition (DP low-dim config): 65,894,416
- `cpu` preset (64/128/256, embed 64, state): 4,259,344; `smoke` (64/128, embed 32): 1,034,992
- `paper` U-Net (512/1024/2048, embed 128, 544-D image condition): 263,374,992
- ResNet-18 trunk with GroupNorm: 11,176,512 (torchvision's 11,689,512 minus the 1000-way fc)
"""

from __future__ import annotations

import pytest
import torch

from worker.policy.encoders import ObsEncoder, ResNet18Trunk, SpatialSoftmax, crop_images
from worker.policy.nets import ConditionalUnet1D, count_parameters

torch.set_num_threads(1)


def reference_unet_count(inp: int, g: int, d: int, dims: tuple[int, ...], k: int) -> int:
    """Parameter count of diffusion_policy's ConditionalUnet1D(cond_predict_scale=True),
    added up layer by layer from its source (conv1d_components.py, conditional_unet1d.py)."""

    def conv_block(i: int, o: int) -> int:  # Conv1d + GroupNorm (Mish has none)
        return i * o * k + o + 2 * o

    def res_block(i: int, o: int, c: int) -> int:
        p = conv_block(i, o) + conv_block(o, o) + c * 2 * o + 2 * o
        return p + (i * o + o if i != o else 0)

    c = d + g
    p = d * 4 * d + 4 * d + 4 * d * d + d  # SinusoidalPosEmb -> Linear(d,4d) -> Linear(4d,d)
    all_dims = [inp, *dims]
    in_out = list(zip(all_dims[:-1], all_dims[1:], strict=True))
    for n, (i, o) in enumerate(in_out):
        p += res_block(i, o, c) + res_block(o, o, c)
        if n < len(in_out) - 1:
            p += o * o * 3 + o  # Downsample1d: Conv1d(dim, dim, 3, 2, 1)
    p += 2 * res_block(dims[-1], dims[-1], c)
    for i, o in reversed(in_out[1:]):
        p += res_block(2 * o, i, c) + res_block(i, i, c) + i * i * 4 + i  # ConvTranspose1d
    return p + conv_block(dims[0], dims[0]) + dims[0] * inp + inp


@pytest.mark.parametrize(
    ("dims", "embed", "cond", "expected"),
    [
        ((256, 512, 1024), 256, 46, 65_894_416),
        ((64, 128, 256), 64, 46, 4_259_344),
        ((64, 128), 32, 46, 1_034_992),
        ((512, 1024, 2048), 128, 544, 263_374_992),
        ((128, 256, 512), 256, 46, None),
    ],
)
def test_unet_parameter_count_matches_reference(dims, embed, cond, expected) -> None:
    with torch.device("meta"):
        net = ConditionalUnet1D(16, cond, dims, 5, 8, embed)
    n = count_parameters(net)
    assert n == reference_unet_count(16, cond, embed, dims, 5)
    if expected is not None:
        assert n == expected


def test_unet_shapes() -> None:
    net = ConditionalUnet1D(16, 46, (32, 64, 128), 5, 8, 32)
    out = net(torch.randn(3, 16, 16), torch.tensor([0, 5, 99]), torch.randn(3, 46))
    assert out.shape == (3, 16, 16)
    assert net(torch.randn(2, 16, 16), torch.tensor(7), torch.randn(2, 46)).shape == (2, 16, 16)
    with pytest.raises(ValueError, match="divisible"):
        net(torch.randn(1, 10, 16), torch.tensor([1]), torch.randn(1, 46))


def test_resnet18_trunk_count_and_shape() -> None:
    trunk = ResNet18Trunk()
    assert count_parameters(trunk) == 11_689_512 - (512 * 1000 + 1000)
    assert trunk(torch.randn(1, 3, 96, 96)).shape == (1, 512, 3, 3)
    assert not any(isinstance(m, torch.nn.BatchNorm2d) for m in trunk.modules())


def test_spatial_softmax_finds_the_peak() -> None:
    ss = SpatialSoftmax(2, num_keypoints=2)
    with torch.no_grad():
        ss.keypoints.weight.copy_(torch.eye(2)[:, :, None, None] * 50.0)
        ss.keypoints.bias.zero_()
    x = torch.zeros(1, 2, 5, 9)
    x[0, 0, 1, 8] = 1.0  # row 1 of 5 -> y = -0.5; col 8 of 9 -> x = 1
    x[0, 1, 4, 0] = 1.0  # y = 1, x = -1
    out = ss(x).reshape(2, 2)
    torch.testing.assert_close(out, torch.tensor([[1.0, -0.5], [-1.0, 1.0]]), atol=1e-6, rtol=0)


def test_crops() -> None:
    x = torch.arange(2 * 3 * 10 * 12, dtype=torch.float32).reshape(2, 3, 10, 12)
    centre = crop_images(x, (8, 8), train=False)
    assert torch.equal(centre, x[:, :, 1:9, 2:10])
    torch.manual_seed(0)
    tops = set()
    for _ in range(20):
        out = crop_images(x, (8, 8), train=True)
        for n in range(2):
            corner = int(out[n, 0, 0, 0]) - n * 3 * 10 * 12  # value = n*360 + row*12 + col
            top, left = divmod(corner, 12)
            assert torch.equal(out[n], x[n, :, top : top + 8, left : left + 8])
            tops.add((top, left))
    assert len(tops) > 3


def test_obs_encoder_dims() -> None:
    state = ObsEncoder({"joints": 14, "prev_grip": 2, "box_pose": 7}, [], 2)
    assert state.output_dim == 46
    obs = {
        "joints": torch.randn(4, 2, 14),
        "prev_grip": torch.randn(4, 2, 2),
        "box_pose": torch.randn(4, 2, 7),
    }
    assert state(obs).shape == (4, 46)
    cams = ["cam_front", "cam_side", "cam_wrist_left", "cam_wrist_right"]
    img = ObsEncoder({"joints": 14, "prev_grip": 2}, cams, 2, image_hw=(32, 32))
    assert img.output_dim == 2 * (4 * 64 + 16) == 544
    assert len(img.encoders) == 4
    shared = ObsEncoder({"joints": 14}, cams, 2, image_hw=(32, 32), shared=True)
    assert len(shared.encoders) == 1
    o = {c: torch.randint(0, 256, (3, 2, 32, 32, 3), dtype=torch.uint8) for c in cams}
    o["joints"] = torch.randn(3, 2, 14)
    assert shared.eval()(o).shape == (3, shared.output_dim)


def test_fixed_batch_overfit_drops_loss_tenfold(tmp_path) -> None:
    from control.policy_config import make_config
    from worker.data.sampler import PolicyWindowDataset, WindowSpec
    from worker.data.store import EpisodeStore
    from worker.data.synthetic import fill_store
    from worker.policy.policy import DiffusionPolicy, ObsActionSpec
    from worker.policy.train import fit_normalizer

    store = EpisodeStore.create(tmp_path / "ds")
    fill_store(store, 3, seed=0)
    cfg = make_config("smoke")
    spec = ObsActionSpec.from_source(store, cfg)
    torch.manual_seed(0)
    from worker.data.views import select

    policy = DiffusionPolicy(cfg, spec, fit_normalizer(select(store, range(3)), spec))
    ds = PolicyWindowDataset(store, WindowSpec(("joints", "prev_grip", "box_pose")))
    batch = torch.utils.data.default_collate([ds[i] for i in range(0, len(ds), 6)][:16])
    g = torch.Generator().manual_seed(0)
    noise = torch.randn(batch["action"].shape, generator=g)
    t = torch.randint(0, 100, (len(batch["action"]),), generator=g)
    opt = torch.optim.AdamW(policy.parameters(), lr=1e-3)
    first = None
    for _ in range(120):
        loss = policy.compute_loss(batch, noise, t)
        first = first if first is not None else float(loss.detach())
        opt.zero_grad()
        loss.backward()
        opt.step()
    with torch.no_grad():
        final = float(policy.compute_loss(batch, noise, t))
    assert final < first / 10, (first, final)
