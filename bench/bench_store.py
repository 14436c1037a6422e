"""Episode store: size per episode, append time, random-access training-window throughput.

    .venv/bin/python bench/bench_store.py [--episodes N]

Synthetic episodes (60 steps at 10 Hz, 4 cameras at 96x96 plus the state keys). Window reads
follow training: 16-step action windows with the first 2 observation frames; the baseline is
the same windows cut from arrays already in memory, measured in the same run.
"""

from __future__ import annotations

import argparse
import os
import shutil
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
import torch

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from control.vocab import CAMERA_NAMES as CAMERAS  # noqa: E402
from worker.data.sampler import PolicyWindowDataset, SequenceSampler, WindowSpec  # noqa: E402
from worker.data.store import EpisodeStore  # noqa: E402
from worker.data.synthetic import episode  # noqa: E402

STATE = ("joints", "prev_grip", "box_pose")


def _rate(fn, n: int) -> float:
    fn(0)
    t0 = time.perf_counter()
    for i in range(n):
        fn(i)
    return n / (time.perf_counter() - t0)


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--episodes", type=int, default=20)
    args = ap.parse_args()
    torch.set_num_threads(1)
    root = Path(tempfile.mkdtemp(prefix="bench_store_"))
    try:
        store = EpisodeStore.create(root / "ds")
        rng = np.random.default_rng(0)
        eps = [episode(rng, cameras=CAMERAS, image_hw=(96, 96)) for _ in range(args.episodes)]
        raw = sum(v.nbytes for d, _ in eps for v in d.values())
        t0 = time.perf_counter()
        for d, a in eps:
            store.append_episode(d, a)
        append_s = (time.perf_counter() - t0) / len(eps)
        size = store.nbytes_on_disk()
        T = len(eps[0][0]["actions"])
        print(
            f"{args.episodes} episodes x {T} steps, 4 cameras 96x96 "
            f"(load average {os.getloadavg()[0]:.1f} on {os.cpu_count()} cores)"
        )
        print(
            f"store size per episode: {size / len(eps) / 1e6:.2f} MB on disk "
            f"({raw / len(eps) / 1e6:.2f} MB raw, {raw / size:.1f}x compression)"
        )
        print(f"append: {append_s * 1e3:.0f} ms per episode")

        reader = EpisodeStore.open(root / "ds")
        keys = [*STATE, *CAMERAS, "actions"]
        first_k = {k: 2 for k in (*STATE, *CAMERAS)}
        lazy = SequenceSampler(reader, 16, 1, 7, keys, first_k)
        order = np.random.default_rng(1).permutation(len(lazy))
        n = min(400, len(lazy))
        zarr_rate = _rate(lambda i: lazy.sample_sequence(int(order[i])), n)
        # baseline: identical windows from arrays already in memory
        mem = {k: reader.array(k)[: reader.n_steps] for k in keys}

        class _Mem:
            n_episodes = reader.n_episodes
            episode_range = reader.episode_range
            keys = reader.keys

            @staticmethod
            def array(k: str) -> np.ndarray:
                return mem[k]

        in_mem = SequenceSampler(_Mem(), 16, 1, 7, keys, first_k)
        mem_rate = _rate(lambda i: in_mem.sample_sequence(int(order[i])), n)
        print(
            f"random windows (image + state), one process: {zarr_rate:8.0f} samples/s from zarr,"
            f" {mem_rate:8.0f} from memory (zarr at {zarr_rate / mem_rate:.2f}x of memory)"
        )
        state_only = SequenceSampler(reader, 16, 1, 7, [*STATE, "actions"], first_k)
        st_rate = _rate(lambda i: state_only.sample_sequence(int(order[i])), n)
        print(f"random windows (state only, low-dim held in memory): {st_rate:8.0f} samples/s")

        spec = WindowSpec(obs_keys=(*STATE, *CAMERAS))
        ds = PolicyWindowDataset(reader, spec)
        for workers in (0, 2):
            loader = torch.utils.data.DataLoader(
                ds,
                batch_size=64,
                shuffle=True,
                num_workers=workers,
                generator=torch.Generator().manual_seed(0),
            )
            it = iter(loader)
            next(it)
            t0 = time.perf_counter()
            count = 0
            for _ in range(5):
                count += len(next(it)["action"])
            rate = count / (time.perf_counter() - t0)
            print(f"DataLoader batch 64, {workers} workers: {rate:8.0f} samples/s (image mode)")
            del it
    finally:
        shutil.rmtree(root, ignore_errors=True)


if __name__ == "__main__":
    main()
