"""Noise schedule and samplers against closed forms (Nichol & Dhariwal; Ho et al.; Song et al.)."""

from __future__ import annotations

import math

import numpy as np
import pytest
import torch

from worker.policy.diffusion import NoiseSchedule

torch.set_num_threads(1)


def _f(u: float, s: float = 0.008) -> float:
    return math.cos((u + s) / (1 + s) * math.pi / 2) ** 2


def test_alphas_cumprod_closed_form() -> None:
    sched = NoiseSchedule(100)
    T = 100
    want = np.array([_f((t + 1) / T) / _f(0.0) for t in range(T - 1)])
    np.testing.assert_allclose(sched.alphas_cumprod[: T - 1], want, rtol=1e-12, atol=1e-15)
    assert sched.betas[-1] == pytest.approx(0.999)  # capped: ᾱ(1) = 0
    assert np.all(np.diff(sched.alphas_cumprod) < 0)


def test_add_noise_closed_form() -> None:
    sched = NoiseSchedule(100)
    x0 = torch.randn(3, 16, 16, dtype=torch.float64)
    eps = torch.randn(3, 16, 16, dtype=torch.float64)
    t = torch.tensor([0, 42, 99])
    out = sched.add_noise(x0, eps, t)
    for i, ti in enumerate(t.tolist()):
        ab = _f((ti + 1) / 100) / _f(0.0) if ti < 99 else sched.alphas_cumprod[99]
        np.testing.assert_allclose(out[i], math.sqrt(ab) * x0[i] + math.sqrt(1 - ab) * eps[i])


def test_timesteps() -> None:
    sched = NoiseSchedule(100)
    assert sched.timesteps(10) == list(range(90, -1, -10))
    assert sched.timesteps(16) == list(range(90, -1, -6))
    assert sched.timesteps(100) == list(range(99, -1, -1))


# ---- one step on a known Gaussian: data x0 ~ N(mu, s2), the exact noise predictor is
# ε*(x_t) = √(1-ᾱ) (x_t - √ᾱ mu) / v_t with v_t = ᾱ s2 + 1 - ᾱ  (E[ε | x_t], Gaussian algebra)
MU, S2 = 0.3, 0.25


def _exact_eps(sched: NoiseSchedule):
    ac = sched.alphas_cumprod

    def eps(x: torch.Tensor, t: torch.Tensor) -> torch.Tensor:
        ab = float(ac[int(t[0])])
        return math.sqrt(1 - ab) * (x - math.sqrt(ab) * MU) / (ab * S2 + 1 - ab)

    return eps


def test_ddim_step_is_the_posterior_mean_map() -> None:
    sched = NoiseSchedule(100, clip_sample=False)
    t, tp = 60, 50
    ab, abp = sched.alphas_cumprod[t], sched.alphas_cumprod[tp]
    x_t = torch.linspace(-3, 3, 101, dtype=torch.float64)
    eps = _exact_eps(sched)(x_t, torch.tensor([t]))
    got = sched.ddim_step(x_t, eps, t, tp)
    v = ab * S2 + 1 - ab
    gain = (math.sqrt(abp * ab) * S2 + math.sqrt((1 - abp) * (1 - ab))) / v
    want = math.sqrt(abp) * MU + gain * (x_t - math.sqrt(ab) * MU)
    np.testing.assert_allclose(got, want, rtol=1e-12, atol=1e-12)


def test_ddpm_step_moments_on_a_gaussian() -> None:
    sched = NoiseSchedule(100, clip_sample=False)
    t = 40
    ab, abp = sched.alphas_cumprod[t], sched.alphas_cumprod[t - 1]
    v = ab * S2 + 1 - ab
    g = torch.Generator().manual_seed(0)
    n = 400_000
    x_t = math.sqrt(ab) * MU + math.sqrt(v) * torch.randn(n, generator=g, dtype=torch.float64)
    out = sched.ddpm_step(x_t, _exact_eps(sched)(x_t, torch.tensor([t])), t, t - 1, g)
    # Ho et al. eq. 7 with x̂0 = E[x0 | x_t] = mu + √ᾱ s2 (x_t - √ᾱ mu) / v
    beta = 1 - ab / abp
    c0 = math.sqrt(abp) * beta / (1 - ab)
    ct = math.sqrt(1 - beta) * (1 - abp) / (1 - ab)
    var_tilde = (1 - abp) / (1 - ab) * beta
    slope = c0 * math.sqrt(ab) * S2 / v + ct
    want_mean = math.sqrt(abp) * MU
    want_var = slope**2 * v + var_tilde
    assert float(out.mean()) == pytest.approx(want_mean, abs=4 * math.sqrt(want_var / n))
    assert float(out.var()) == pytest.approx(want_var, rel=0.01)


def _exact_moments(sched: NoiseSchedule, method: str, steps: int) -> tuple[float, float]:
    """Mean and variance of the sampler's output, propagated in closed form: with the exact
    Gaussian predictor every step is affine in x_t, x' = a x_t + b (+ σ z), from x_T ~ N(0, 1)."""
    ac = sched.alphas_cumprod
    ratio = 100 // steps
    m, var = 0.0, 1.0
    for t in range(ratio * (steps - 1), -1, -ratio):
        ab = ac[t]
        abp = ac[t - ratio] if t - ratio >= 0 else 1.0
        v = ab * S2 + 1 - ab

        def step(x: float, ab=ab, abp=abp, v=v) -> float:
            e = math.sqrt(1 - ab) * (x - math.sqrt(ab) * MU) / v
            x0 = (x - math.sqrt(1 - ab) * e) / math.sqrt(ab)
            if method == "ddim":
                return math.sqrt(abp) * x0 + math.sqrt(1 - abp) * e
            beta = 1 - ab / abp
            return (
                math.sqrt(abp) * beta / (1 - ab) * x0
                + math.sqrt(1 - beta) * (1 - abp) / (1 - ab) * x
            )

        b = step(0.0)
        a = step(1.0) - b
        noise = 0.0
        if method == "ddpm" and t > 0:
            noise = (1 - abp) / (1 - ab) * (1 - ab / abp)
        m, var = a * m + b, a * a * var + noise
    return m, var


@pytest.mark.parametrize(
    ("method", "steps", "std_tol"), [("ddpm", 100, 0.06), ("ddim", 10, 0.15), ("ddim", 16, 0.15)]
)
def test_samplers_on_a_gaussian(method: str, steps: int, std_tol: float) -> None:
    sched = NoiseSchedule(100, clip_sample=False)
    g = torch.Generator().manual_seed(1)
    n = 200_000
    x = sched.sample(_exact_eps(sched), (n,), steps, method, g, dtype=torch.float64)
    m, var = _exact_moments(sched, method, steps)
    assert float(x.mean()) == pytest.approx(m, abs=4 * math.sqrt(var / n))
    assert float(x.var()) == pytest.approx(var, rel=0.015)
    # and the sampled distribution is close to the data's N(0.3, 0.5^2): DDPM's fixed-small
    # variance makes it a few percent narrow; DDIM's "leading" steps start at t = 90 from
    # N(0, 1) and takes coarse steps: a few hundredths off in mean, ~13 % narrow
    assert m == pytest.approx(MU, abs=0.03)
    assert math.sqrt(var) == pytest.approx(math.sqrt(S2), rel=std_tol)


def test_samplers_return_a_point_mass_exactly() -> None:
    sched = NoiseSchedule(100)
    x0 = torch.rand(4, 16, 16, dtype=torch.float64) * 2 - 1
    ac = sched.alphas_cumprod

    def eps(x: torch.Tensor, t: torch.Tensor) -> torch.Tensor:
        ab = float(ac[int(t[0])])
        return (x - math.sqrt(ab) * x0) / math.sqrt(1 - ab)

    for method, n in [("ddim", 10), ("ddim", 16), ("ddpm", 100)]:
        out = sched.sample(
            eps, x0.shape, n, method, torch.Generator().manual_seed(0), dtype=torch.float64
        )
        np.testing.assert_allclose(out, x0, atol=1e-9)


def test_clip_sample_bounds_x0() -> None:
    sched = NoiseSchedule(100, clip_sample=True)
    x = torch.full((5,), 50.0)
    assert float(sched.predict_x0(x, torch.zeros(5), 10).max()) == 1.0
