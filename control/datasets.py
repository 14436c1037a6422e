"""Dataset bookkeeping that both the web app and the worker do: which episodes a subset takes
(one seeded rule, so the API and the store views agree) and the aggregate statistics stored
on a dataset row (Table I), from per-episode figures the worker computed."""

from __future__ import annotations

from collections import Counter
from collections.abc import Iterable, Sequence
from typing import Any, Literal

import numpy as np

from control.results import DatasetStats

SubsetMode = Literal["first", "random"]


def choose_subset(candidates: Sequence[int], n: int, mode: SubsetMode, seed: int = 0) -> list[int]:
    """`n` of `candidates` (in their order): the first n, or n drawn without replacement with
    `seed`, returned in candidate order. Raises ValueError when there are fewer than n."""
    if not 0 < n <= len(candidates):
        raise ValueError(f"n must be in [1, {len(candidates)}] (available episodes), got {n}")
    if mode == "first":
        return list(candidates[:n])
    pick = np.random.default_rng(seed).choice(len(candidates), size=n, replace=False)
    return [candidates[i] for i in sorted(pick)]


def dataset_stats(
    lengths: Sequence[int],
    outcomes: Iterable[str | None],
    per_episode_errors: Sequence[dict[str, Any]],
    policy_hz: float = 10.0,
) -> DatasetStats:
    """Aggregate stats of a dataset's episodes. Errors are means over episodes of each
    episode's mean transport error (the study's Table I convention); `per_episode_errors`
    are the worker's `episode_transport_error` dicts ({"commanded": …, "measured": …})."""
    lengths = np.asarray(lengths, dtype=float)
    stats: dict[str, Any] = {
        "episodes": int(lengths.size),
        "outcomes": dict(Counter(o for o in outcomes if o)),
        "length_mean": float(lengths.mean()) if lengths.size else None,
        "length_std": float(lengths.std()) if lengths.size else None,
        "duration_s_mean": float(lengths.mean() / policy_hz) if lengths.size else None,
    }
    for source in ("commanded", "measured"):
        rows = [e[source] for e in per_episode_errors if e.get(source)]
        prefix = "transport" if source == "commanded" else "measured_transport"
        for key, name in (("pos_cm_mean", "pos_err_cm"), ("rot_deg_mean", "rot_err_deg")):
            vals = np.array([r[key] for r in rows])
            stats[f"{prefix}_{name}_mean"] = float(vals.mean()) if vals.size else None
            stats[f"{prefix}_{name}_std"] = float(vals.std()) if vals.size else None
    return DatasetStats(**stats)
