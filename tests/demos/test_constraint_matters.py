"""The constraint must matter in this world: carries whose grippers hold a relative pose that
is off the grasp (2 cm stretch along the box + 5 deg about the approach axis, introduced
mid-air) fail more often than clean carries, over 20 seeded episodes each (real physics)."""

import math

import pytest

from worker.demos.batch import run_seeds


@pytest.mark.slow
def test_offset_carries_fail_more_often_than_clean_ones():
    seeds = list(range(2000, 2020))
    clean = run_seeds((seeds, "eval", 0.0, 0.0, None))
    off = run_seeds((seeds, "eval", 0.02, math.radians(5.0), None))
    fail_clean = sum(r["outcome"] not in ("I", "II") for r in clean)
    fail_off = sum(r["outcome"] not in ("I", "II") for r in off)
    print(f"failures: clean {fail_clean}/20, offset {fail_off}/20")
    assert fail_off >= fail_clean + 8
    assert fail_clean <= 2
