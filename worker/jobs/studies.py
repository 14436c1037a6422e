"""`study_subsets`: a study's nested subsets, drawn once every level has been perturbed.

The candidates are the source episodes kept at every level (perturbation keeps only successful
regenerations, so levels can differ); one permutation with the study's seed orders them, and
each size takes its first `size`, so a bigger cell contains the smaller and two cells of one size
differ only in their noise. A size larger than the candidates is a short cell: no dataset, a
reason in the result, and the cell's jobs are blocked with it (control/dag.py).
"""

from __future__ import annotations

from typing import Any

import numpy as np
from sqlalchemy import select

from control.datasets import make_subset
from control.db import session_scope
from control.job_kinds import StudySubsetsParams
from control.models import Dataset, Episode
from control.studies import cell_name
from worker.jobs.context import JobContext


def source_map(s, dataset_id: int) -> dict[int, Episode]:  # noqa: ANN001
    """Included episodes of a perturbed dataset keyed by the source episode they regenerate."""
    rows = s.scalars(
        select(Episode).where(Episode.dataset_id == dataset_id).order_by(Episode.index)
    )
    out = {}
    for e in rows:
        src = (e.attrs or {}).get("source_episode")
        if e.include and src is not None:
            out[int(src)] = e
    return out


def run_study_subsets(ctx: JobContext, params: StudySubsetsParams) -> dict[str, Any]:
    cells: dict[str, int | None] = {}
    reasons: dict[str, str] = {}
    with session_scope(ctx.sessions) as s:
        maps = [source_map(s, ds_id) for ds_id in params.level_dataset_ids]
        common = sorted(set.intersection(*(set(m) for m in maps)))
        order = [common[i] for i in np.random.default_rng(params.seed).permutation(len(common))]
        for size in params.sizes:
            chosen_src = sorted(order[:size])
            for level, ds_id, by_src in zip(
                params.levels, params.level_dataset_ids, maps, strict=True
            ):
                cell = cell_name(size, level)
                if size > len(common):
                    cells[cell] = None
                    reasons[f"cells.{cell}"] = (
                        f"cell {cell} is short: {len(common)} source episodes survive at every "
                        f"level, fewer than {size}"
                    )
                    continue
                name = f"{params.name}-{size}-{level}"
                existing = s.scalar(select(Dataset).where(Dataset.name == name))
                if existing is not None and existing.parent_id == ds_id:
                    cells[cell] = existing.id  # a retried job: the subset was made already
                    continue
                parent = s.get(Dataset, ds_id)
                subset = make_subset(
                    s, parent, [by_src[i] for i in chosen_src], name,
                    {"study": params.name, "size": size, "level": level, "seed": params.seed,
                     "source_episodes": chosen_src},
                )  # fmt: skip
                cells[cell] = subset.id
    ctx.progress(1.0, f"{len(common)} common source episodes", force=True)
    return {"cells": cells, "common": len(common), "reasons": reasons}
