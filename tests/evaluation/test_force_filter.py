"""Older trial records (force sampled before the carried-alone filter) are recognised from their
arrays and their force summary recomputed over the held knots with the box off every board;
records of the current meter are kept and marked."""

from __future__ import annotations

import numpy as np
import pytest

from worker.evaluation.internal_force import (
    FILTER_CARRIED,
    FILTER_KNOTS,
    force_summary,
    on_board,
    predates_carried_filter,
    run_force,
    trial_force,
)
from worker.sim import layout


def _arrays(old: bool) -> dict[str, np.ndarray]:
    """12 knots: 0-1 free, 2-4 gripped on the table, 5-8 carried at 0.2 m, 9-11 pressed onto
    the target board. The older meter has finite (large) rows on the boards; the current one
    NaN there."""
    n = 12
    z = np.full(n, layout.BOX_HALF_Z)
    y = np.full(n, 0.6)
    z[5:9] = 0.2
    y[9:] = layout.SHELF_Y
    z[9:] = layout.target_top() + layout.BOX_HALF_Z
    box = np.zeros((n, 7))
    box[:, 1], box[:, 2], box[:, 6] = y, z, 1.0
    held = np.zeros(n, dtype=bool)
    held[2:12] = True
    f = np.full((n, 6), np.nan)
    f[5:9] = [4.0, 8.0, 3.0, 1.0, 0.1, 0.2]  # the carry
    if old:
        f[2:5] = [30.0, 60.0, 1.0, 50.0, 1.0, 2.0]  # pushing on the table
        f[9:12] = [120.0, 250.0, 1.0, 240.0, 3.0, 5.0]  # pressing onto the shelf
    pad = np.full((n, 2, 2), 16.0)
    wrench = np.zeros((n, 2, 6))
    wrench[:, :, 2] = 9.81
    return {"internal_force": f, "knot_held": held, "box_pose": box, "pad_normal": pad,
            "grip_wrench": wrench}  # fmt: skip


def test_boards_are_recognised_from_the_box_pose():
    a = _arrays(old=False)
    assert on_board(a["box_pose"]).tolist() == [True] * 5 + [False] * 4 + [True] * 3
    box = a["box_pose"].copy()
    box[9:, 1] = 0.6  # at the shelf's height but not under the tower: in the air
    assert not on_board(box)[9:].any()


def test_an_older_record_is_recomputed_over_the_carry_and_a_current_one_kept():
    old, new = _arrays(old=True), _arrays(old=False)
    assert predates_carried_filter(old) and not predates_carried_filter(new)
    stored = force_summary(old["internal_force"], old["knot_held"], old["pad_normal"],
                           old["grip_wrench"])  # fmt: skip
    stored.pop("filter")  # as the older code stored it
    assert stored["f_max"] == 250.0 and stored["n_knots"] == 10
    fixed = trial_force({"force": stored}, old)
    assert fixed["filter"] == FILTER_KNOTS
    # knot 5 starts on the table (its segment began there): left out with the boards
    assert fixed["n_knots"] == 3 and fixed["f_mean"] == pytest.approx(4.0)
    assert fixed["f_max"] == 8.0 and fixed["squeeze_max"] == 1.0
    current = force_summary(new["internal_force"], new["knot_held"], new["pad_normal"],
                            new["grip_wrench"])  # fmt: skip
    assert current["filter"] == FILTER_CARRIED and trial_force({"force": current}, new) is current
    unmarked = {k: v for k, v in current.items() if k != "filter"}
    assert trial_force({"force": unmarked}, new) == {**unmarked, "filter": FILTER_CARRIED}
    assert trial_force({"force": None}, new) is None
    assert run_force([fixed, current])["filter"] == f"mixed: {FILTER_CARRIED}, {FILTER_KNOTS}"
    assert run_force([current, current])["filter"] == FILTER_CARRIED
    assert run_force([])["filter"] is None
