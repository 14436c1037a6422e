"""The CLI mirrors the forms: same validation (clear messages, exit 2), same jobs."""

from __future__ import annotations

import json

from tests.conftest import json_out, worker_cli


def test_generate_inline_then_curvature_along_the_episode(settings):
    r = worker_cli(
        settings.data_dir, "datasets", "generate", "--name", "cli", "--n", "1", "--inline"
    )
    assert r.returncode == 0, r.stderr
    result = json_out(r.stdout)
    assert result["episodes"] == 1
    ds = result["dataset_id"]
    c = worker_cli(settings.data_dir, "curvature", "--dataset", str(ds), "--episode", "0")
    assert c.returncode == 0, c.stderr
    out = json_out(c.stdout)
    assert out["locked"] > 10 and out["K_mean_locked"] > 0
    summary = settings.data_dir / f"datasets/job_{1:06d}/store.zarr/artifacts/000000/summary.json"
    plotted = json.loads(summary.read_text())
    assert len(plotted["K"]) == len(plotted["t"]) and min(plotted["K"]) > 0


def test_cli_bad_input_names_the_field(settings):
    r = worker_cli(settings.data_dir, "datasets", "generate", "--name", "x", "--n", "0")
    assert r.returncode == 2 and "n_episodes" in r.stderr
    r = worker_cli(settings.data_dir, "datasets", "perturb", "--source", "9", "--name", "p",
             "--eta", "0.001")  # fmt: skip
    assert r.returncode == 2 and "source_dataset_id" in r.stderr
    r = worker_cli(settings.data_dir, "train", "--dataset", "1", "--set", "train.nope=3")
    assert r.returncode == 2 and "train.nope" in r.stderr
    r = worker_cli(settings.data_dir, "curvature", "--dataset", "4", "--episode", "0")
    assert r.returncode == 2 and "dataset 4" in r.stderr
