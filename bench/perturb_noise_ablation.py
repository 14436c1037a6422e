"""What in the OU perturbation drops a grasp: one regeneration (no retry) of each full-success
source of a dataset, with the noise path as sampled, low-passed at several time constants, or
with only its position or only its rotation part.

    .venv/bin/python bench/perturb_noise_ablation.py --data-dir DIR --dataset ID \\
        [--eta 0.005] [--n 20] [--variants white,pos,rot,smooth:0.05,smooth:0.25,smooth:1]

One JSON line per source and a summary per variant: kept (outcome I), the outcome counts and
the commanded transport error of the regenerations (docs/WORLD.md, "What drops a perturbed
grasp"). Seeds are [0, source, 0] for every variant, so variants see the same noise draw.
"""

from __future__ import annotations

import argparse
import json
import statistics
import sys
from collections import Counter
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path
from unittest import mock

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from control.datasets import store_index  # noqa: E402
from control.db import make_engine, make_session_factory, session_scope  # noqa: E402
from worker.data import artifacts  # noqa: E402
from worker.data.catalog import open_dataset  # noqa: E402
from worker.data.stats import episode_transport_error  # noqa: E402
from worker.demos import perturb  # noqa: E402
from worker.jobs.datasets import _thumbnail_world, stored_world  # noqa: E402
from worker.sim.world import make_env  # noqa: E402


@contextmanager
def only_part(part: str | None) -> Iterator[None]:
    """Within the block, the sampled OU path keeps only its position ("pos") or rotation
    ("rot") part; None leaves it as sampled."""
    if part is None:
        yield
        return
    sample = perturb.ou_path
    zero = slice(3, 6) if part == "pos" else slice(0, 3)

    def masked(*args, **kwargs) -> np.ndarray:  # noqa: ANN002, ANN003
        Z = sample(*args, **kwargs)
        Z[:, zero] = 0.0
        return Z

    with mock.patch.object(perturb, "ou_path", masked):
        yield


def parse_variant(text: str) -> tuple[str, float, str | None]:
    """ "white" | "pos" | "rot" | "smooth:<tau s>" -> (label, smoothing_s, part)."""
    if text.startswith("smooth:"):
        return text, float(text.split(":", 1)[1]), None
    if text in ("white", "pos", "rot"):
        return text, 0.0, None if text == "white" else text
    raise SystemExit(f"--variants: unknown variant {text!r} (white, pos, rot, smooth:<tau>)")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--data-dir", type=Path, required=True)
    ap.add_argument("--dataset", type=int, required=True, help="the source dataset's id")
    ap.add_argument("--eta", type=float, default=0.005)
    ap.add_argument("--alpha", type=float, default=0.01)
    ap.add_argument("--n", type=int, default=20, help="first N sources of the dataset")
    ap.add_argument("--variants", default="white,pos,rot,smooth:0.05,smooth:0.25,smooth:1")
    args = ap.parse_args()
    variants = [parse_variant(v.strip()) for v in args.variants.split(",") if v.strip()]
    db = args.data_dir / "constraint_lab.db"
    if not db.exists():
        raise SystemExit(f"--data-dir: no database at {db}")
    sessions = make_session_factory(make_engine(f"sqlite:///{db}"))
    with session_scope(sessions) as s:
        ds, view, rows = open_dataset(s, args.data_dir, args.dataset)
        indices = [store_index(e) for e in rows][: args.n]
        world = stored_world(ds)
    store = view.parent
    env = make_env(_thumbnail_world(world))
    try:
        for label, tau, part in variants:
            rows_out = []
            with only_part(part):
                for si in indices:
                    attrs = store.episode_attrs(si)
                    if (attrs.get("outcome") or {}).get("outcome") != "I":
                        continue
                    data, stream = store.episode(si), artifacts.load_stream(store.path, si)
                    rng = np.random.default_rng([0, si, 0])
                    out, _, out_attrs = perturb.regenerate(
                        env, data, stream, attrs, args.eta, args.alpha, "both", rng, False, tau
                    )
                    err = episode_transport_error(out)["commanded"] or {}
                    row = {"variant": label, "eta": args.eta, "source": si,
                           "outcome": out_attrs["outcome"]["outcome"],
                           "pos_cm": err.get("pos_cm_mean"),
                           "rot_deg": err.get("rot_deg_mean")}  # fmt: skip
                    rows_out.append(row)
                    print(json.dumps(row), flush=True)
            counts = Counter(r["outcome"] for r in rows_out)
            print(json.dumps({"summary": label, "eta": args.eta, "kept": counts.get("I", 0),
                              "n": len(rows_out), "outcomes": dict(sorted(counts.items())),
                              "pos_cm": statistics.fmean(r["pos_cm"] for r in rows_out),
                              "rot_deg": statistics.fmean(r["rot_deg"] for r in rows_out)}),
                  flush=True)  # fmt: skip
    finally:
        env.close()


if __name__ == "__main__":
    main()
