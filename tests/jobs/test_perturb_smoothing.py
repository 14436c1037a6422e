"""The low-pass on the perturbation's noise path (`smooth_path`): its step response against the
closed form, the drift it keeps against the filtered-random-walk variance, the jitter it removes,
and a smoothed perturbation that still moves the tool by exactly the (filtered) Z."""

from __future__ import annotations

import numpy as np

from worker.demos.perturb import ou_path, perturb_commands, smooth_path

DT, TAU = 0.01, 0.25


def test_step_response_is_the_critically_damped_closed_form():
    # two stages x -> y1 -> y2, each y <- y + a (u - y), a = 1 - exp(-dt / (tau / 2)):
    # for a unit step at k = 0, 1 - y2[k] = r^(k+1) (1 + (k+1) a), r = 1 - a, which samples the
    # continuous 1 - exp(-t / tau') (1 + t / tau') at t = (k+1) dt, tau' = tau / 2, up to
    # a ~ dt / tau'
    n = 400
    y = smooth_path(np.ones((n, 1)), DT, TAU)[:, 0]
    a = -np.expm1(-DT / (TAU / 2))
    k1 = np.arange(1, n + 1)
    assert np.allclose(1 - y, (1 - a) ** k1 * (1 + k1 * a), atol=1e-12)
    t = k1 * DT / (TAU / 2)
    assert np.max(np.abs((1 - y) - np.exp(-t) * (1 + t))) < 0.02
    assert abs(y[-1] - 1) < 1e-6  # unit gain at DC: a held Z is reached, not scaled


def test_a_path_that_is_zero_stays_exactly_zero_and_tau_zero_is_the_identity():
    rng = np.random.default_rng(3)
    active = np.zeros(600, dtype=bool)
    active[100:200] = True  # then 4 s (32 tau') of a held Z
    Z = ou_path(600, DT, 0.01, 0.005, active, rng)
    S = smooth_path(Z, DT, TAU)
    assert np.all(S[:100] == 0)  # before transport the commands stay bit for bit the source's
    assert np.abs(S[-1] - Z[-1]).max() < 1e-9  # settles on the held value: no lasting offset
    assert np.array_equal(smooth_path(Z, DT, 0.0), Z)


def test_the_drift_is_kept_to_the_filtered_random_walk_variance():
    # Z a random walk (alpha = 0) of diffusion eta: e = S - Z is stationary with
    # Var e = eta^2 dt sum_k r^(2k) (1 + k a)^2 (the step response above, summed), which is
    # 0.625 eta^2 tau in continuous time; so the filtered path stays within ~0.4 eta of the
    # drift while the drift itself grows as eta sqrt(t)
    eta, n, paths = 0.01, 1000, 200
    rng = np.random.default_rng(4)
    active = np.ones(n, dtype=bool)
    err, raw_inc, smooth_inc = [], [], []
    for _ in range(paths):
        Z = ou_path(n, DT, 0.0, eta, active, rng)
        S = smooth_path(Z, DT, TAU)
        err.append((S - Z)[300:])
        raw_inc.append(np.diff(Z, axis=0))
        smooth_inc.append(np.diff(S, axis=0))
    a = -np.expm1(-DT / (TAU / 2))
    k = np.arange(1, 5000)
    var_e = eta**2 * DT * np.sum((1 - a) ** (2 * k) * (1 + k * a) ** 2)
    assert abs(var_e / (0.625 * eta**2 * TAU) - 1) < 0.1  # the discrete sum near the continuous
    assert abs(np.concatenate(err).var() / var_e - 1) < 0.08
    # the jitter: per-tick steps of the command shrink several-fold
    assert np.concatenate(raw_inc).std() > 5 * np.concatenate(smooth_inc).std()


def test_a_smoothed_perturbation_moves_the_tool_by_the_filtered_noise():
    from worker.robot.kinematics import fk_world_batch
    from worker.sim.scene import Q_HOME

    q = np.tile(np.array(Q_HOME * 2), (120, 1))
    transport = np.zeros(120, dtype=bool)
    transport[20:] = True
    raw = perturb_commands(q, transport, (1,), 0.01, 0.01, DT, np.random.default_rng(2))
    out = perturb_commands(q, transport, (1,), 0.01, 0.01, DT, np.random.default_rng(2), TAU)
    assert np.allclose(out.Z[:, 1], smooth_path(raw.Z[:, 1], DT, TAU), atol=1e-15)
    assert np.array_equal(out.q_cmd[:20], q[:20])  # zero noise, the recorded command
    dp = fk_world_batch(out.q_cmd)[1][:, :3, 3] - fk_world_batch(q)[1][:, :3, 3]
    assert np.allclose(dp, out.Z[:, 1, :3], atol=1e-9)
