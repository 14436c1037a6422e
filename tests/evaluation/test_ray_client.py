"""CLAB_RAY_ADDRESS=ray://host:port (Ray Client, the `ray` extra's grpcio): a local head with
a client server on a free loopback port, the scripted-baseline evaluation through it, trial
for trial the same as the local pool's."""

from __future__ import annotations

import pytest
import ray
from ray.cluster_utils import Cluster

from control.settings import Settings
from tests.conftest import free_port
from tests.evaluation.test_ray_trials import _same_trials
from worker.evaluation.evaluate import evaluate
from worker.evaluation.policies import policy_factory
from worker.evaluation.ray_trials import ray_trial_runner
from worker.evaluation.rollout import RolloutConfig


@pytest.fixture
def client_address(monkeypatch: pytest.MonkeyPatch):
    """A two-CPU head bound to 127.0.0.1 whose client server listens on a free port (the
    Cluster owns its processes: shutting it down stops them, nothing else on the machine).

    The client server's per-client driver resolves the GCS address 127.0.0.1 to the machine's
    routable IP, where a loopback-bound GCS is not listening (it then waits for it forever);
    Ray's switch for single-machine clusters keeps loopback as the node IP in every process
    the head starts."""
    monkeypatch.setenv("RAY_ENABLE_WINDOWS_OR_OSX_CLUSTER", "0")
    port = free_port()
    cluster = Cluster(
        initialize_head=True,
        head_node_args={
            "num_cpus": 2,
            "node_ip_address": "127.0.0.1",
            "ray_client_server_port": port,
            "include_dashboard": False,
        },
    )
    try:
        yield f"ray://127.0.0.1:{port}"
    finally:
        ray.shutdown()
        cluster.shutdown()


def test_scripted_baseline_through_ray_client_equals_the_local_pool(client_address, tmp_path):
    address = Settings(ray_address=client_address, data_dir=tmp_path).ray_address
    assert address == client_address
    n, seed = 3, 11
    cfg = RolloutConfig(time_limit=20.0)  # long enough for the demonstrator to finish
    pool = evaluate(policy_factory("scripted"), n, seed, 2, tmp_path / "pool", config=cfg)
    on_ray = evaluate(policy_factory("scripted"), n, seed, 2, tmp_path / "ray", config=cfg,
                      runner=ray_trial_runner(address))  # fmt: skip
    assert ray.util.client.ray.is_connected()  # the trials really went through the client
    assert on_ray.status == pool.status == "completed" and on_ray.n_done == n
    assert [t["outcome"] for t in on_ray.trials] == [t["outcome"] for t in pool.trials]
    assert on_ray.outcomes["counts"] == pool.outcomes["counts"]
    assert on_ray.outcomes["counts"]["I"] >= 1  # the demonstrator really succeeded somewhere
    assert on_ray.error_table == pool.error_table and on_ray.restarts == 0
    _same_trials(tmp_path / "pool", tmp_path / "ray", n)
