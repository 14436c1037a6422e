"""The elbow walk goes the long way round when the short way crosses the band of elbow angles
the arm cannot reach at its pose (it used to stop at the band's edge, held, although the long
way reached the slider's angle). Ground truth: the analytic IK's feasibility at each angle."""

from __future__ import annotations

import math

import numpy as np
import pytest

from tests.teleop.test_held_status import ARM, IN_BAND, LEFT, RIGHT, solvable
from worker.robot.kinematics import fk_world
from worker.robot.sew import psi

DEG = math.pi / 180.0


def band_edges(session, arm: int) -> tuple[float, float]:
    """The unreachable band [lo, hi] (rad) of `arm`'s elbow at its pose, scanned at 0.5 deg."""
    X = fk_world(session.q)[arm]
    grid = np.arange(-180.0, 180.0, 0.5) * DEG
    bad = [p for p in grid if not solvable(arm, X, p)]
    assert bad and max(bad) - min(bad) < 200 * DEG  # one band, not wrapping through +-180
    return min(bad), max(bad)


def walk(session, arm: int, target: float, ticks: int) -> list[float]:
    """Set the elbow slider to `target`; the commanded elbow angle after each tick."""
    session.set_psi(arm, target)
    seen = []
    for _ in range(ticks):
        session.step()
        seen.append(psi(session.q[ARM[arm]]))
    return seen


def test_long_way_round_when_the_short_way_crosses_the_band(session) -> None:
    lo, hi = band_edges(session, LEFT)  # the start pose's band: about [-159, -21] deg
    assert lo < IN_BAND < hi
    above, below = hi + 6 * DEG, lo - 6 * DEG  # reachable, just past each edge
    walk(session, LEFT, above, 400)
    assert psi(session.q[ARM[LEFT]]) == pytest.approx(above, abs=1e-9)
    # From just above the band to just below it: the short way (through the band) is 150 deg,
    # the long way (through 90 and 180 deg) 210 deg.
    assert math.remainder(below - above, 2 * math.pi) < 0  # the short way goes down, into it
    seen = walk(session, LEFT, below, 500)  # 3.7 rad at 1 rad/s: 370 ticks of 10 ms
    assert psi(session.q[ARM[LEFT]]) == pytest.approx(below, abs=1e-9)
    assert session.status().ok
    inside = [p for p in seen if lo <= p <= hi]
    assert inside == []  # never commanded into the band
    assert max(seen) > 179 * DEG or min(seen) < -179 * DEG  # it went round through 180 deg
    assert session.elbow_resets == [0, 0]


def test_a_target_inside_the_band_still_holds_at_the_near_edge(session) -> None:
    lo, hi = band_edges(session, LEFT)
    start = psi(session.q[ARM[LEFT]])
    seen = walk(session, LEFT, IN_BAND, 300)
    st = session.status()
    assert not st.ok and st.arms[LEFT].startswith("held: left arm")
    held = psi(session.q[ARM[LEFT]])
    near = hi if math.remainder(IN_BAND - start, 2 * math.pi) < 0 else lo
    assert held == pytest.approx(near, abs=1.5 * DEG)  # the short way's edge, no swing round
    assert all(abs(math.remainder(p - start, 2 * math.pi)) <= abs(
        math.remainder(near - start, 2 * math.pi)) + 1e-6 for p in seen)  # fmt: skip


def test_short_way_when_it_is_clear(session) -> None:
    start = psi(session.q[ARM[RIGHT]])
    target = start + 40 * DEG
    seen = walk(session, RIGHT, target, 100)
    assert psi(session.q[ARM[RIGHT]]) == pytest.approx(math.remainder(target, 2 * math.pi))
    assert np.all(np.diff(np.unwrap(seen)) >= -1e-12)  # monotonic: straight there
    assert session.status().ok
