"""`python -m worker curvature`: the Kretschmann scalar along one recorded episode."""

from __future__ import annotations

import argparse
import json
import sys

import numpy as np

from control.db import make_engine, make_session_factory, session_scope
from control.settings import Settings
from control.vocab import ACTIONS, TELEOP_LOCK


def _cmd_curvature(args: argparse.Namespace) -> int:
    from worker.analysis.trajectory import episode_curvature
    from worker.data.catalog import DatasetUnavailable, open_dataset

    settings = Settings()
    engine = make_engine(settings.db_url)
    try:
        with session_scope(make_session_factory(engine)) as s:
            _, view, rows = open_dataset(s, settings.data_dir, args.dataset, included_only=False)
            pos = [e.index for e in rows].index(args.episode)
            data = view.episode(pos, keys=[ACTIONS, TELEOP_LOCK])
    except (DatasetUnavailable, ValueError) as err:
        print(f"error: dataset {args.dataset} episode {args.episode}: {err}", file=sys.stderr)
        return 2
    finally:
        engine.dispose()
    out = episode_curvature(np.asarray(data[ACTIONS])[:, :14], data[TELEOP_LOCK])
    out["t"] = (np.arange(len(out["K"])) / 10.0).tolist()
    text = json.dumps(out)
    if args.out:
        with open(args.out, "w") as f:
            f.write(text)
    else:
        K = np.asarray(out["K"])[np.asarray(out["locked"])]
        print(json.dumps({"samples": len(out["K"]), "locked": int(K.size),
                          "K_mean_locked": float(K.mean()) if K.size else None,
                          "K_max_locked": float(K.max()) if K.size else None}))  # fmt: skip
    return 0


def add_analysis_commands(sub: argparse._SubParsersAction) -> None:
    cv = sub.add_parser("curvature", help="Kretschmann scalar along a recorded episode")
    cv.add_argument("--dataset", type=int, required=True)
    cv.add_argument("--episode", type=int, required=True, help="episode index in the dataset")
    cv.add_argument("--out", default=None, help="write the full series as JSON here")
    cv.set_defaults(func=_cmd_curvature)
