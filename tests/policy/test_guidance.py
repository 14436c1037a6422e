"""Constraint guidance of the sampler (worker/policy/guidance.py): exactly plain sampling at
scale 0, a residual that falls with the scale on a fixed noise seed, the schedule, the held-knot
mask, and residuals that agree with the evaluation's numpy constraint error."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from control.policy_config import make_config
from worker.evaluation.constraint import knot_errors
from worker.policy.guidance import ConstraintGuidance, GuidanceConfig, guided_steps
from worker.policy.normalize import LinearNormalizer
from worker.policy.policy import DiffusionPolicy, ObsActionSpec
from worker.robot.kinematics import X_LR

Q_CARRY = np.array([0.9347, 0.498, -1.6479, -1.4393, 0.5026, 1.7229, -2.2114,
                    -0.9367, 0.4846, 1.6337, -1.4393, -0.489, 1.7162, 2.1989])  # fmt: skip
SPEC = ObsActionSpec((("joints", 14), ("prev_grip", 2), ("box_pose", 7)), ())


def _policy(grip: tuple[float, float] = (0.6, 1.0)) -> tuple[DiffusionPolicy, dict]:
    """An untrained smoke-preset policy whose action range is +-0.2 rad around a carry."""
    rng = np.random.default_rng(0)
    n = 400
    acts = np.concatenate(
        [Q_CARRY + rng.uniform(-0.2, 0.2, (n, 14)), rng.uniform(*grip, (n, 2))], axis=1
    )
    obs = {"joints": acts[:, :14], "prev_grip": acts[:, 14:], "box_pose": rng.normal(size=(n, 7))}
    torch.manual_seed(0)
    pol = DiffusionPolicy(
        make_config("smoke"), SPEC, LinearNormalizer.fit({"actions": acts, **obs})
    )
    o = {k: torch.as_tensor(v[:2][None], dtype=torch.float32) for k, v in obs.items()}
    return pol.eval(), o


def _sample(pol, o, guidance=None, sampler="ddim"):  # noqa: ANN001, ANN202
    return pol.predict_action(o, sampler=sampler, generator=torch.Generator().manual_seed(7),
                              guidance=guidance)  # fmt: skip


@pytest.mark.parametrize("sampler", ["ddim", "ddpm"])
def test_scale_zero_is_plain_sampling(sampler):
    pol, o = _policy()
    plain = _sample(pol, o, sampler=sampler)
    g = ConstraintGuidance(GuidanceConfig(scale=0.0), X_LR(Q_CARRY))
    assert torch.equal(_sample(pol, o, g, sampler), plain)


def test_open_grippers_are_not_guided():
    pol, o = _policy(grip=(0.0, 0.3))
    g = ConstraintGuidance(GuidanceConfig(scale=0.1), X_LR(Q_CARRY))
    assert torch.equal(_sample(pol, o, g), _sample(pol, o))


@pytest.mark.parametrize("schedule", ["all", "late"])
def test_residual_falls_with_the_scale(schedule):
    pol, o = _policy()
    X_ref = X_LR(Q_CARRY)
    losses = []
    for scale in (0.0, 0.003, 0.01, 0.03, 0.1):
        g = ConstraintGuidance(GuidanceConfig(scale=scale, schedule=schedule), X_ref)
        losses.append(float(g.loss(_sample(pol, o, g if scale else None))))
    assert all(b < a for a, b in zip(losses, losses[1:], strict=False)), losses
    assert losses[-1] < 0.2 * losses[0]


def test_residuals_match_the_evaluation_error():
    rng = np.random.default_rng(1)
    q = Q_CARRY + rng.normal(0, 0.02, (5, 14))
    a = torch.as_tensor(np.concatenate([q, np.ones((5, 2))], axis=1)[None])
    g = ConstraintGuidance(GuidanceConfig(scale=1.0), X_LR(Q_CARRY))
    dp, w = g.residuals(a)
    e_p, e_r = knot_errors(Q_CARRY, q)
    np.testing.assert_allclose(dp.norm(dim=-1)[0].numpy(), e_p, atol=1e-12)
    np.testing.assert_allclose(w.norm(dim=-1)[0].numpy(), e_r, atol=1e-9)


def test_batched_kinematics_match_the_autodiff_route():
    from worker.analysis.constraint_autodiff import X_LR_torch as X_LR_ref_route
    from worker.analysis.constraint_autodiff import so3_log_smooth
    from worker.policy.guidance import X_LR_torch, so3_log_batch

    rng = np.random.default_rng(2)
    q = Q_CARRY + rng.normal(0, 0.5, (6, 14))
    R, p = X_LR_torch(torch.as_tensor(q))
    for k in range(6):
        X = X_LR_ref_route(q[k])
        np.testing.assert_allclose(R[k].numpy(), X[:3, :3], atol=1e-14)
        np.testing.assert_allclose(p[k].numpy(), X[:3, 3], atol=1e-14)
    w = so3_log_batch(R)
    for k in range(6):
        np.testing.assert_allclose(w[k].numpy(), so3_log_smooth(R[k]).numpy(), atol=1e-14)


def test_schedules():
    assert guided_steps("all", 4) == {0, 1, 2, 3}
    assert guided_steps("late", 5) == {2, 3, 4}
    assert guided_steps("last", 5) == {4}
    with pytest.raises(ValueError):
        guided_steps("early", 5)
    with pytest.raises(ValueError):
        GuidanceConfig(scale=-1.0)
