"""Dataset bookkeeping that both the web app and the worker do: which episodes a subset takes
(one seeded rule, so the API and the store views agree) and the aggregate statistics stored
on a dataset row (Table I), from per-episode figures the worker computed."""

from __future__ import annotations

from collections import Counter
from collections.abc import Iterable, Sequence
from typing import Any, Literal

import numpy as np
from sqlalchemy.orm import Session

from control.models import Dataset, Episode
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


def store_index(ep: Episode) -> int:
    """Row of this episode in the zarr store its dataset points at."""
    return int(ep.attrs.get("store_index", ep.index))


def subset_stats(episodes: Sequence[Episode]) -> DatasetStats:
    """Counts, lengths and Table I errors of the chosen episodes (not the parent's)."""
    return dataset_stats(
        [e.length for e in episodes],
        [e.outcome_manual or e.outcome_auto for e in episodes],
        [(e.attrs or {}).get("transport_error") or {} for e in episodes],
    )


def make_subset(
    s: Session, parent: Dataset, chosen: Sequence[Episode], name: str, params: dict[str, Any]
) -> Dataset:
    """A subset view of `parent` holding `chosen` (in that order), with its own stats; the
    rows point at the parent's store, so nothing is copied."""
    subset = Dataset(
        name=name,
        kind="subset",
        parent_id=parent.id,
        store_path=parent.store_path,
        params=params,
        world=parent.world,
    )
    s.add(subset)
    s.flush()
    for i, ep in enumerate(chosen):
        s.add(
            Episode(
                dataset_id=subset.id,
                index=i,
                length=ep.length,
                seed=ep.seed,
                outcome_auto=ep.outcome_auto,
                outcome_manual=ep.outcome_manual,
                tags=list(ep.tags),
                note=ep.note,
                attrs={**ep.attrs, "parent_episode_id": ep.id, "store_index": store_index(ep)},
            )
        )
    stats = subset_stats(chosen).model_copy(update={"derived_from": parent.id})
    subset.stats = stats.model_dump(mode="json")
    s.flush()
    return subset
