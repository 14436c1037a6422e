from __future__ import annotations

from pathlib import Path

import pytest
import torch

from worker.data.store import EpisodeStore
from worker.data.synthetic import fill_store

torch.set_num_threads(1)


@pytest.fixture(scope="session")
def synth_store(tmp_path_factory: pytest.TempPathFactory) -> EpisodeStore:
    """Five synthetic 60-step episodes (state keys), shared read-only by the policy tests."""
    path: Path = tmp_path_factory.mktemp("synth") / "ds"
    store = EpisodeStore.create(path, {"kind": "synthetic"})
    fill_store(store, 5, seed=0)
    return EpisodeStore.open(path)
