"""The connector's target-jump guard against the commands the tool itself produces.

A rollout of the scripted baseline (and of any policy trained on its demonstrations) gives
`apply` one target per policy tick; the guard must pass every one of them, or a hardware
rollout ends at its first fast wrist turn. The eval seeds below are the first trials of a run
with seed 0, the ones the hardware rollout tests replay.
"""

from __future__ import annotations

import numpy as np
import pytest

from control.vocab import ACTIONS
from control.world import DEFAULT_WORLD, WORLDS
from worker.hardware.lcm_robot import LcmRobotConfig
from worker.hardware.safety import check_jump


@pytest.fixture(scope="module")
def demonstrator():
    from worker.demos.expert import Demonstrator, ExpertConfig
    from worker.sim.world import make_env

    world = WORLDS[DEFAULT_WORLD]
    demo = Demonstrator(
        make_env(world, images=False), ExpertConfig(policy_hz=world.rates.policy_hz, images=False)
    )
    yield demo
    demo.env.close()


@pytest.mark.parametrize("index", [0, 3, 5])
def test_scripted_demo_targets_pass_the_jump_guard(demonstrator, index: int) -> None:
    from worker.evaluation.rollout import trial_seed
    from worker.sim.env import sample_box_pose

    seed = trial_seed(0, index)
    box = sample_box_pose(np.random.default_rng(seed), "eval")
    actions = np.asarray(demonstrator.run(seed=seed, box=box).data[ACTIONS], dtype=float)
    max_jump = LcmRobotConfig().max_target_jump
    for prev, new in zip(actions[:-1], actions[1:], strict=True):
        check_jump(prev[:14], new[:14], max_jump)  # raises TargetJumpError on a refusal
    # The demos do move fast: the guard is not passing them by being far above their steps.
    assert np.abs(np.diff(actions[:, :14], axis=0)).max() > 0.5 * max_jump
