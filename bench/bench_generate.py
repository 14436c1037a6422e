"""Dataset generation through the real job path (worker + sim + zarr store + DB).

Prints episodes/minute and store bytes per episode for image mode at the default 96x96
(4 cameras at 10 Hz) against state mode measured in the same run, plus the store's
random-access read rate of 2-step image windows from the generated data.
"""

from __future__ import annotations

import sys
import tempfile
import time
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(REPO))

from control.db import upgrade_to_head  # noqa: E402
from control.settings import Settings  # noqa: E402
from worker.data.store import EpisodeStore  # noqa: E402
from worker.loop import Worker  # noqa: E402

N = 3


def generate(worker: Worker, name: str, obs_mode: str) -> tuple[float, Path]:
    job = worker.queue.enqueue(
        "generate_demos", {"name": name, "n_episodes": N, "seed": 1, "obs_mode": obs_mode}
    )
    t0 = time.perf_counter()
    worker.run_forever(exit_when_idle=True)
    wall = time.perf_counter() - t0
    done = worker.queue.get(job.id)
    assert done.state == "succeeded", done.error
    return wall, worker.settings.data_dir / f"datasets/job_{job.id:06d}/store.zarr"


def du(path: Path) -> int:
    return sum(f.stat().st_size for f in path.rglob("*") if f.is_file())


def main() -> None:
    settings = Settings(data_dir=Path(tempfile.mkdtemp(prefix="clab-bench-gen-")))
    upgrade_to_head(settings.db_url)
    worker = Worker(settings, "bench")
    rows = {}
    for mode in ("state", "image"):
        wall, store = generate(worker, f"bench-{mode}", mode)
        rows[mode] = (wall, store)
        s = EpisodeStore.open(store)
        sim_s = s.episode_ends[-1] / 10.0
        print(
            f"{mode:5s}: {N} episodes in {wall:6.1f} s = {60 * N / wall:5.1f} episodes/min, "
            f"{sim_s / wall:4.2f}x real time, store {du(store) / N / 1e6:6.2f} MB/episode"
        )
    ratio = rows["image"][0] / rows["state"][0]
    print(f"image / state generation time: {ratio:.2f}x")
    s = EpisodeStore.open(rows["image"][1])
    cams = [k for k in s.keys if k.startswith("cam_")]
    rng = np.random.default_rng(0)
    n_rows = int(s.episode_ends[-1])
    t0 = time.perf_counter()
    reads = 200
    for _ in range(reads):
        i = int(rng.integers(0, n_rows - 2))
        for k in cams:
            s.array(k)[i : i + 2]
    dt = time.perf_counter() - t0
    print(f"random 2-step windows of {len(cams)} cameras: {reads / dt:7.1f} windows/s")


if __name__ == "__main__":
    main()
