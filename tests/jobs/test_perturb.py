"""Ornstein-Uhlenbeck perturbation: the noise against its closed-form moments, eta = 0
reproducing the source exactly, and the perturb_dataset job over real physics."""

from __future__ import annotations

import numpy as np
import pytest

from worker.demos.perturb import ou_path, perturb_commands


def test_ou_variance_matches_closed_form():
    # dZ = -a Z dt + eta dW, Z0 = 0:  Var Z_t = eta^2 (1 - exp(-2 a t)) / (2 a)
    alpha, eta, dt, n, paths = 0.5, 0.01, 0.01, 400, 600
    rng = np.random.default_rng(0)
    active = np.ones(n, dtype=bool)
    Z = np.stack([ou_path(n, dt, alpha, eta, active, rng) for _ in range(paths)])  # (P, n, 6)
    t = dt * np.arange(1, n + 1)
    var_true = eta**2 * (1 - np.exp(-2 * alpha * t)) / (2 * alpha)
    var_emp = Z.var(axis=(0, 2))
    # 3600 samples per time: relative standard error of a variance ~ sqrt(2/3600) = 2.4 %
    assert np.allclose(var_emp[100:], var_true[100:], rtol=0.1)
    assert abs(Z.mean()) < 4 * eta * np.sqrt(t[-1] / (paths * 6))


def test_ou_is_frozen_outside_transport_and_zero_for_eta_zero():
    rng = np.random.default_rng(1)
    active = np.zeros(50, dtype=bool)
    active[10:30] = True
    Z = ou_path(50, 0.01, 0.01, 0.005, active, rng)
    assert np.all(Z[:10] == 0)
    assert np.all(Z[30:] == Z[29])  # held after transport: no jump when the grippers let go
    assert np.all(ou_path(50, 0.01, 0.01, 0.0, active, rng) == 0)


def test_perturbed_commands_move_only_the_perturbed_arm_by_the_noise():
    from worker.robot.kinematics import fk_world_batch
    from worker.sim.scene import Q_HOME

    q = np.tile(np.array(Q_HOME * 2), (40, 1))
    transport = np.zeros(40, dtype=bool)
    transport[5:] = True
    out = perturb_commands(q, transport, (1,), 0.01, 0.01, 0.01, np.random.default_rng(2))
    assert np.array_equal(out.q_cmd[:, :7], q[:, :7])  # the left arm is untouched
    assert out.ik_failures == 0
    X0 = fk_world_batch(q)[1]
    X1 = fk_world_batch(out.q_cmd)[1]
    dp = X1[:, :3, 3] - X0[:, :3, 3]
    assert np.allclose(dp, out.Z[:, 1, :3], atol=1e-9)  # the tool moved exactly by Z_pos


@pytest.fixture(scope="module")
def source_episode():
    from worker.demos.expert import Demonstrator, ExpertConfig
    from worker.sim.env import BimanualBoxEnv, EnvConfig

    env = BimanualBoxEnv(EnvConfig(cameras=None))
    ep = Demonstrator(env, ExpertConfig(images=False)).run(seed=21)
    yield env, ep
    env.close()


def test_eta_zero_regeneration_reproduces_the_source_exactly(source_episode):
    from worker.demos.perturb import regenerate

    env, ep = source_episode
    data, stream, attrs = regenerate(
        env, ep.data, ep.stream, ep.attrs, 0.0, 0.01, "both", np.random.default_rng(0), False
    )
    assert set(data) == set(ep.data)
    for key in ep.data:
        assert np.array_equal(data[key], ep.data[key]), key
    assert attrs["outcome"]["outcome"] == ep.attrs["outcome"]["outcome"]


def knot_data(q_cmd: np.ndarray, transport: np.ndarray, idx: np.ndarray) -> dict:
    """Noisy teleop-rate commands scored as a dataset would be (actions at the knots)."""
    return {"actions": q_cmd[idx], "joints": q_cmd[idx], "teleop_lock": transport[idx]}


def test_transport_error_matches_the_ou_closed_form():
    """Right arm perturbed, left arm still: the commanded X_LR position error at knot k is
    |Z(t_k) - Z(t_a)| exactly (a: the first transport knot), and its mean over paths is the
    chi-3 mean 2 sqrt(2/pi) sqrt(v) with v = s2(t) + s2(s) - 2 exp(-alpha (t - s)) s2(s) per
    component, s2(t) = eta^2 (1 - exp(-2 alpha t)) / (2 alpha) (OU from Z = 0)."""
    from worker.data.stats import episode_transport_error
    from worker.sim.scene import Q_HOME

    alpha, eta, dt, n, every, paths = 0.5, 0.005, 0.01, 300, 10, 120
    q = np.tile(np.array(Q_HOME * 2), (n, 1))
    transport = np.ones(n, dtype=bool)
    idx = np.arange(0, n, every)
    mask = np.append(transport[idx][1:], False)  # knots whose action is in transport
    scored, exact = [], []
    for seed in range(paths):
        out = perturb_commands(
            q, transport, (1,), eta=eta, alpha=alpha, dt=dt, rng=np.random.default_rng(seed)
        )
        assert out.ik_failures == 0
        err = episode_transport_error(knot_data(out.q_cmd, transport, idx))
        scored.append(err["commanded"]["pos_cm_mean"])
        Zk = out.Z[idx, 1, :3][mask]
        exact.append(100 * np.linalg.norm(Zk - Zk[0], axis=1).mean())
    scored, exact = np.array(scored), np.array(exact)
    assert np.allclose(scored, exact, rtol=0, atol=1e-7)  # the metric sees exactly the noise
    t = dt * (idx[mask] + 1)  # Z at stream index i has advanced i + 1 steps
    s0 = t[0]

    def var(x: np.ndarray | float) -> np.ndarray:
        return eta**2 * (1 - np.exp(-2 * alpha * np.asarray(x))) / (2 * alpha)

    v = var(t) + var(s0) - 2 * np.exp(-alpha * (t - s0)) * var(s0)
    expected = 100 * (2 * np.sqrt(2 / np.pi) * np.sqrt(v)).mean()
    se = scored.std(ddof=1) / np.sqrt(paths)
    assert abs(scored.mean() - expected) < 4 * se, (scored.mean(), expected, se)
    assert se < 0.1 * expected  # the check has the power to see a 40 % error


def test_transport_error_is_linear_in_eta(source_episode):
    """One arm perturbed: the same noise draw scaled by eta moves X_LR by exactly that scale."""
    from worker.data.stats import episode_transport_error

    _, ep = source_episode
    transport = np.asarray(ep.stream["lock"], dtype=bool)
    idx = np.searchsorted(ep.stream["t"], np.arange(len(ep.data["actions"])) / 10.0)
    idx = np.minimum(idx, len(ep.stream["q_cmd"]) - 1)
    errs = []
    for eta in (0.001, 0.005):
        out = perturb_commands(
            ep.stream["q_cmd"], transport, (1,), eta=eta, alpha=0.01, dt=0.01,
            rng=np.random.default_rng(3),
        )  # fmt: skip
        assert out.ik_failures == 0
        data = knot_data(out.q_cmd, transport, idx)
        errs.append(episode_transport_error(data)["commanded"]["pos_cm_mean"])
    assert errs[0] > 0
    assert errs[1] / errs[0] == pytest.approx(5.0, rel=1e-6)


def test_perturb_dataset_job_eta_zero_copies_and_reports(settings, queue, workers):
    from worker.data.store import EpisodeStore

    gen = queue.enqueue("generate_demos", {"name": "src", "n_episodes": 1, "seed": 8})
    assert workers.start("--exit-when-idle").wait(timeout=300) == 0
    assert queue.get(gen.id).state == "succeeded"
    src = queue.get(gen.id).result["dataset_id"]
    p0 = queue.enqueue("perturb_dataset", {"source_dataset_id": src, "name": "p0", "eta": 0.0})
    p1 = queue.enqueue(
        "perturb_dataset",
        {"source_dataset_id": src, "name": "p1", "eta": 0.001, "max_retries": 0},
    )
    assert workers.start("--exit-when-idle").wait(timeout=300) == 0
    j0, j1 = queue.get(p0.id), queue.get(p1.id)
    assert j0.state == "succeeded" and j1.state == "succeeded", (j0.error, j1.error)
    # seed 8 is a full success of the (deterministic) demonstrator
    assert queue.get(gen.id).result["stats"]["outcomes"] == {"I": 1}
    a = EpisodeStore.open(settings.data_dir / "datasets/job_000001/store.zarr")
    b = EpisodeStore.open(settings.data_dir / f"datasets/job_{p0.id:06d}/store.zarr")
    assert b.n_episodes == 1 and b.episode_attrs(0)["source_episode"] == 0
    for key in a.keys:
        assert np.array_equal(a.episode(0)[key], b.episode(0)[key]), key
    rep = j1.result["stats"]["perturbation"]
    assert j1.result["episodes"] + len(rep["dropped"]) == 1
    assert rep["regenerations"] == 1 and rep["skipped_unsuccessful_sources"] == []


def test_perturbation_runs_in_the_source_datasets_world(settings, queue, workers):
    """A dataset recorded with a firmer grip is perturbed with that grip: eta = 0 reproduces it."""
    from worker.data.store import EpisodeStore

    gen = queue.enqueue(
        "generate_demos", {"name": "firm", "n_episodes": 1, "seed": 8, "grip_force_n": 16.0}
    )
    assert workers.start("--exit-when-idle").wait(timeout=300) == 0
    src = queue.get(gen.id).result["dataset_id"]
    p0 = queue.enqueue("perturb_dataset", {"source_dataset_id": src, "name": "f0", "eta": 0.0})
    assert workers.start("--exit-when-idle").wait(timeout=300) == 0
    assert queue.get(p0.id).state == "succeeded", queue.get(p0.id).error
    a = EpisodeStore.open(settings.data_dir / f"datasets/job_{gen.id:06d}/store.zarr")
    b = EpisodeStore.open(settings.data_dir / f"datasets/job_{p0.id:06d}/store.zarr")
    assert b.n_episodes == 1
    for key in ("joints", "box_pose", "actions"):
        assert np.array_equal(a.episode(0)[key], b.episode(0)[key]), key
