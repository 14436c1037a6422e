"""Outcome classifier: pure checks on constructed records, and real-physics episodes where a
gripper is opened on purpose (the verdict must agree with the contacts PyBullet reported)."""

import numpy as np
import pytest

from control.vocab import Outcome
from worker.demos.expert import Demonstrator, ExpertConfig
from worker.sim import layout
from worker.sim.env import BimanualBoxEnv, EnvConfig
from worker.sim.outcome import EarlyStop, EpisodeRecord, classify
from worker.sim.scene import BoxPose2D

BOX = BoxPose2D(0.02, 0.6, 0.05)


def _record(z, holds, on_target, dt=0.1):
    n = len(z)
    pose = np.zeros((n, 7))
    pose[:, 1] = layout.SHELF_Y
    pose[:, 2] = z
    pose[:, 6] = 1.0
    return EpisodeRecord(np.arange(n) * dt, np.asarray(holds, bool), pose, np.asarray(on_target))


REST = layout.BOX_HALF_Z
SHELF = layout.target_top() + layout.BOX_HALF_Z


def test_classify_constructed_records():
    both, none = [True, True], [False, False]
    # never lifted
    r = _record([REST] * 10, [both] * 10, [False] * 10)
    assert classify(r).outcome == Outcome.FULL_FAILURE
    # lifted and placed, both held throughout
    r = _record([REST, 0.2, 0.4, SHELF, SHELF], [both] * 4 + [none], [0, 0, 0, 1, 1])
    v = classify(r)
    assert v.outcome == Outcome.FULL_SUCCESS and v.t_lift == pytest.approx(0.1)
    assert v.t_placed == pytest.approx(0.3)
    # right lost it for 0.3 s mid-air, still placed -> II with the right timestamp
    holds = [both, both, [True, False], [True, False], [True, False], [True, False], both, none]
    r = _record([REST, 0.2, 0.3, 0.35, 0.4, 0.45, SHELF, SHELF], holds, [0] * 6 + [1, 1])
    v = classify(r)
    assert v.outcome == Outcome.SINGLE_GRIPPER
    assert v.t_contact_lost == [None, pytest.approx(0.2)]
    # lifted then dropped back on the table -> III
    r = _record([REST, 0.2, 0.3, REST, REST], [both, both, both, none, none], [0] * 5)
    assert classify(r).outcome == Outcome.BOX_DROP


def test_contact_flicker_shorter_than_debounce_is_ignored():
    both = [True, True]
    holds = [both, both, [True, False], both, both, [False, False]]
    r = _record([REST, 0.2, 0.3, 0.4, SHELF, SHELF], holds, [0, 0, 0, 0, 1, 1], dt=0.04)
    assert classify(r).outcome == Outcome.FULL_SUCCESS


def test_early_stop_rules():
    """Decided at placed-and-released, dropped-and-quiet (settle_s each) or off the table."""
    on_table = np.array([0.0, 0.6, layout.BOX_HALF_Z, 0, 0, 0, 1.0])
    lifted = on_table.copy()
    lifted[2] += 0.1
    shelf = np.array([0.0, layout.SHELF_Y, layout.target_top() + layout.BOX_HALF_Z, 0, 0, 0, 1])
    both, none = np.array([True, True]), np.array([False, False])
    d = EarlyStop(settle_s=1.0)
    assert all(d.update(0.1 * i, none, on_table, False) is None for i in range(30))  # never lifted
    d.update(3.0, both, lifted, False)
    assert d.update(3.1, none, on_table, False) is None
    assert d.update(4.0, none, on_table, False) is None
    assert d.update(4.1, none, on_table, False) == "box dropped"
    d = EarlyStop(settle_s=1.0)
    d.update(1.0, both, lifted, False)
    assert d.update(2.0, both, shelf, True) is None  # still held: not decided
    assert d.update(2.1, none, shelf, True) is None
    assert d.update(3.1, none, shelf, True) == "placed and released"
    assert EarlyStop(settle_s=1.0).update(0.0, none, np.array([0, 0, -0.2, 0, 0, 0, 1.0]), False)


@pytest.fixture(scope="module")
def expert():
    env = BimanualBoxEnv(EnvConfig(cameras=None))
    yield Demonstrator(env, ExpertConfig(images=False))
    env.close()


def _open_during(phase: str, arms: tuple[int, ...], frac: float = 0.4):
    """Stream edit: from `frac` of the way through `phase` on, keep the given grippers open."""

    def edit(s):
        idx = np.flatnonzero(s.phase == phase)
        k0 = idx[int(frac * len(idx))]
        for a in arms:
            s.grip[k0:, a] = 0.0
        edit.t_open = float(s.t[k0])
        return s

    return edit


def test_clean_carry_is_full_success(expert):
    ep = expert.run(0, box=BOX)
    assert ep.outcome == "I", ep.attrs["outcome"]
    rec = expert.env.monitor.record()
    o = ep.attrs["outcome"]
    held = (rec.t >= o["t_lift"]) & (rec.t < o["t_placed"])
    assert rec.holds[held].mean() > 0.98  # both grippers really touched it all the way
    assert rec.on_target[-1]


def test_one_gripper_opened_mid_carry(expert):
    edit = _open_during("carry", (1,))
    ep = expert.run(0, box=BOX, edit=edit)
    o = ep.attrs["outcome"]
    rec = expert.env.monitor.record()
    assert o["outcome"] in ("II", "III"), o
    t_lost = o["t_contact_lost"][1]
    assert t_lost is not None and t_lost >= edit.t_open
    after = rec.t > t_lost + 0.3
    assert not rec.holds[after, 1].any()  # the right gripper never held it again
    assert (o["outcome"] == "II") == bool(rec.on_target[-1])


def test_both_grippers_opened_mid_air_is_box_drop(expert):
    ep = expert.run(0, box=BOX, edit=_open_during("carry", (0, 1)))
    assert ep.outcome == "III", ep.attrs["outcome"]
    rec = expert.env.monitor.record()
    assert rec.box_pose[-1, 2] < 0.1  # it fell to the table
    assert not rec.on_target[-1]


def test_no_grasp_is_full_failure(expert):
    def never_close(s):
        s.grip[:] = 0.0
        return s

    ep = expert.run(0, box=BOX, edit=never_close)
    assert ep.outcome == "IV", ep.attrs["outcome"]
    assert expert.env.monitor.record().box_pose[:, 2].max() < layout.BOX_HALF_Z + 0.01


@pytest.mark.parametrize("tilt_deg, placed", [(5.0, True), (15.0, False)])
def test_verdict_and_early_stop_agree_on_placed(tilt_deg, placed):
    """One set of conditions: a box lying on the board tilted past max_tilt is neither placed
    for the verdict nor for the early stop."""
    n = 30
    z = np.r_[REST, 0.2, 0.4, np.full(n - 3, SHELF)]
    r = _record(z, [[True, True]] * 3 + [[False, False]] * (n - 3), [0, 0, 0] + [1] * (n - 3))
    half = np.deg2rad(tilt_deg) / 2
    r.box_pose[3:, 3], r.box_pose[3:, 6] = np.sin(half), np.cos(half)  # about W x
    assert (classify(r).outcome == Outcome.FULL_SUCCESS) == placed
    stop = EarlyStop(settle_s=1.0)
    samples = zip(r.t, r.holds, r.box_pose, r.on_target, strict=True)
    reasons = [stop.update(t, h, p, o) for t, h, p, o in samples]
    assert ("placed and released" in reasons) == placed
