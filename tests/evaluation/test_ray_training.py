"""Training as a Ray task (worker/jobs/ray_training.py) on a local cluster: the same checkpoint
as training in this process, progress flowing back, and cancel saving a checkpoint."""

from __future__ import annotations

import pytest
import ray
import torch

from control.policy_config import make_config
from tests.conftest import wait_until
from worker.data.store import EpisodeStore
from worker.data.synthetic import fill_store
from worker.data.views import EpisodeView
from worker.jobs.ray_training import train_on_ray, train_resources
from worker.policy.checkpoint import list_checkpoints, read_checkpoint
from worker.policy.train import train_policy

STEPS = 12


@pytest.fixture(scope="module")
def local_ray():
    ray.init(num_cpus=2, include_dashboard=False, log_to_driver=False)
    yield
    ray.shutdown()


@pytest.fixture(scope="module")
def view(tmp_path_factory):
    path = tmp_path_factory.mktemp("synth") / "ds"
    fill_store(EpisodeStore.create(path, {"kind": "synthetic"}), 5, seed=0)
    return EpisodeView(EpisodeStore.open(path), [0, 1, 2, 4])


def _cfg(steps: int):
    return make_config("smoke", {"train.num_steps": steps, "train.val_every": steps,
                                 "train.checkpoint_every": 4, "train.batch_size": 8,
                                 "train.torch_threads": 1, "train.device": "cpu"})  # fmt: skip


def test_training_on_ray_equals_training_here(local_ray, view, tmp_path):
    cfg = _cfg(STEPS)
    progress: list[int] = []
    on_ray = train_on_ray("local", cfg, view, tmp_path / "ray", 7,
                          lambda step, total, m: progress.append(step), lambda: False)  # fmt: skip
    here = train_policy(cfg, view, tmp_path / "here", dataset_id=7)
    assert on_ray.status == here.status == "completed" and on_ray.step == here.step == STEPS
    assert (tmp_path / "ray") in on_ray.checkpoint.parents  # written where the head reads it
    assert progress and progress[-1] == STEPS and progress == sorted(progress)
    a, b = read_checkpoint(on_ray.checkpoint), read_checkpoint(here.checkpoint)
    assert a.meta["dataset_id"] == b.meta["dataset_id"] == 7
    sa, sb = a.state_dict("model"), b.state_dict("model")
    assert sa.keys() == sb.keys()
    for k in sa:
        torch.testing.assert_close(sa[k], sb[k], rtol=0, atol=0, msg=k)
    assert train_resources(cfg) == {"num_cpus": 1.0}  # this cluster has no GPU


def test_cancel_stops_training_after_a_checkpoint(local_ray, view, tmp_path):
    cfg = _cfg(100_000)  # would run for hours
    progress: list[int] = []
    result = train_on_ray("local", cfg, view, tmp_path, 7,
                          lambda step, total, m: progress.append(step),
                          lambda: len(progress) >= 2)  # fmt: skip
    assert result is None
    ckpts = list_checkpoints(tmp_path)
    assert ckpts, "the cancelled task saved no checkpoint"
    assert 0 < read_checkpoint(ckpts[-1]).step < 100_000
    wait_until(lambda: ray.available_resources().get("CPU") == 2.0, timeout=60,
               what="the cancelled training task to free its CPU")  # fmt: skip
