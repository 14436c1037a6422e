"""Evaluation trials on a multi-node Ray cluster (`ray.cluster_utils.Cluster`): removing the
node that runs a trial mid-run still yields every trial exactly once, identical to the local
pool's."""

from __future__ import annotations

import functools
import threading

import pytest
import ray
from ray.cluster_utils import Cluster

from control.world import DEFAULT_WORLD, WORLDS
from tests.conftest import wait_until
from tests.evaluation.stalling import StallOncePolicy
from tests.evaluation.test_ray_trials import CFG, _same_trials
from worker.evaluation.parallel import run_trials
from worker.evaluation.policies import policy_factory
from worker.evaluation.ray_trials import run_trials_ray
from worker.evaluation.rollout import trial_seed


@pytest.fixture
def two_node_cluster():
    """A head that runs no tasks (it holds the GCS: removing it ends the cluster) and two
    one-CPU worker nodes."""
    cluster = Cluster(initialize_head=True, head_node_args={"num_cpus": 0})
    nodes = [cluster.add_node(num_cpus=1) for _ in range(2)]
    ray.init(address=cluster.address, include_dashboard=False, log_to_driver=False)
    cluster.wait_for_nodes()
    yield cluster, nodes
    ray.shutdown()
    cluster.shutdown()


def test_removing_a_node_mid_run_still_yields_every_trial_once(two_node_cluster, tmp_path):
    cluster, nodes = two_node_cluster
    n, seed, victim = 4, 7, 1
    marker = tmp_path / "stalled"
    factory = functools.partial(StallOncePolicy, trial_seed(seed, victim), str(marker))
    removed: list[str] = []
    errors: list[BaseException] = []

    def remove_the_stalled_node() -> None:
        try:
            wait_until(marker.exists, timeout=120, interval=0.05, what="the stalled trial")
            node_id = marker.read_text().split()[1]
            node = next(x for x in nodes if x.node_id == node_id)
            cluster.remove_node(node, allow_graceful=False)
            removed.append(node_id)
        except BaseException as exc:  # noqa: BLE001 - ends the run below instead of a stall
            errors.append(exc)

    remover = threading.Thread(target=remove_the_stalled_node, daemon=True)
    remover.start()
    world = WORLDS[DEFAULT_WORLD]
    seen: list[int] = []
    (tmp_path / "ray" / "trials").mkdir(parents=True)
    out = run_trials_ray(factory, range(n), seed, world, CFG, tmp_path / "ray",
                         on_result=lambda r: seen.append(r.meta["index"]),
                         should_cancel=lambda: bool(errors))  # fmt: skip
    remover.join(timeout=5)
    assert not errors and len(removed) == 1  # the node running the stalled trial is gone

    def alive() -> set[str]:
        return {x["NodeID"] for x in ray.nodes() if x["Alive"]}

    # the GCS marks the node dead after its health checks fail: eventually, not at once
    wait_until(lambda: removed[0] not in alive(), timeout=120, what="the node marked dead")
    assert len(alive()) == 2  # the head and one worker node
    assert not out.cancelled
    assert out.restarts == 1  # the stalled trial was resubmitted to the other node, once
    assert sorted(seen) == list(range(n))  # every trial, exactly once
    (tmp_path / "local" / "trials").mkdir(parents=True)
    run_trials(policy_factory("hold"), range(n), seed, world, CFG, tmp_path / "local")
    _same_trials(tmp_path / "local", tmp_path / "ray", n)
