"""A training task on a cluster with a GPU asks for it (docs/SCALE.md): a `Cluster` whose one
worker node declares a GPU (Ray schedules on declared resources, so a CPU machine can declare
one; torch then finds no CUDA there and trains on the CPU) runs the task holding that GPU,
while a config pinned to the CPU asks for CPUs only."""

from __future__ import annotations

import pytest
import ray
from ray.cluster_utils import Cluster

from control.policy_config import make_config
from worker.data.store import EpisodeStore
from worker.data.synthetic import fill_store
from worker.data.views import EpisodeView
from worker.jobs.ray_training import train_on_ray, train_resources

STEPS = 12


@pytest.fixture
def gpu_cluster():
    """A head that runs no tasks, a one-CPU node and a one-CPU node with one declared GPU."""
    cluster = Cluster(initialize_head=True, head_node_args={"num_cpus": 0})
    cluster.add_node(num_cpus=1)
    cluster.add_node(num_cpus=1, num_gpus=1)
    ray.init(address=cluster.address, include_dashboard=False, log_to_driver=False)
    cluster.wait_for_nodes()
    yield cluster
    ray.shutdown()
    cluster.shutdown()


def _cfg(device: str):
    return make_config("smoke", {"train.num_steps": STEPS, "train.val_every": STEPS,
                                 "train.checkpoint_every": 4, "train.batch_size": 8,
                                 "train.torch_threads": 1, "train.device": device})  # fmt: skip


def test_training_task_holds_the_clusters_gpu(gpu_cluster, tmp_path):
    path = tmp_path / "ds"
    fill_store(EpisodeStore.create(path, {"kind": "synthetic"}), 5, seed=0)
    view = EpisodeView(EpisodeStore.open(path), [0, 1, 2, 4])
    cfg = _cfg("auto")
    assert ray.cluster_resources().get("GPU") == 1.0
    assert train_resources(cfg) == {"num_gpus": 1.0, "num_cpus": 1.0}
    assert train_resources(_cfg("cpu")) == {"num_cpus": 1.0}  # pinned to the CPU: no GPU asked
    free_gpus: list[float] = []  # the cluster's free GPUs each time progress comes back
    result = train_on_ray(
        "local", cfg, view, tmp_path / "run", 7,
        lambda step, total, m: free_gpus.append(ray.available_resources().get("GPU", 0.0)),
        lambda: False,
    )  # fmt: skip
    assert result.status == "completed" and result.step == STEPS
    assert free_gpus and all(g == 0.0 for g in free_gpus)  # the task held the one GPU
