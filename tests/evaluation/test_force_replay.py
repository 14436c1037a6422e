"""The trial replay tints the box by the internal force at the shown step (green at 0 N to red
at the scale), hides the tint where the grippers do not carry the box alone, and says the
value in the panel."""

from __future__ import annotations

import numpy as np

from worker.teleop.force_overlay import SCALE_N, force_colour


def test_force_colour_runs_green_to_red():
    assert force_colour(0.0) == (40, 200, 80)
    assert force_colour(SCALE_N) == force_colour(5 * SCALE_N) == (230, 40, 40)
    mid = force_colour(SCALE_N / 2)
    assert mid == (135, 120, 60)


def test_trial_replay_tints_the_box_by_the_force_at_each_step():
    from worker.jobs.teleop import start_viser
    from worker.teleop.replay import EpisodeReplay, trial_replay_data

    n = 6
    box = np.tile([0.0, 0.6, 0.2, 0.0, 0.0, 0.0, 1.0], (n, 1)).astype(np.float32)
    f = np.full((n, 6), np.nan, dtype=np.float32)
    f[2] = [1.0, 2.0, 0.0, 0.0, 0.0, 0.0]  # barely any
    f[3] = [15.0, 40.0, 30.0, 0.0, 1.0, 2.0]  # beyond the scale: red
    command = np.zeros((n, 16))
    command[:, 14:] = 1.0
    arrays = {"t": np.arange(n) / 10, "joints": np.zeros((n, 14)), "command": command,
              "box_pose": box, "opening": np.full((n, 2), 0.08, np.float32),
              "internal_force": f}  # fmt: skip
    server, _ = start_viser((18480, 18499))
    r = EpisodeReplay(server, trial_replay_data(arrays), {"outcome": {"outcome": "I"}}, "trial")
    try:
        shell = r.force.shell
        assert shell.name.startswith(f"{r.mirror.root}/b{r.scene.box}/l0/")  # moves with the box
        r.show(0)
        assert not shell.visible and "do not carry" in r.force.text.content
        r.show(2)
        assert shell.visible and tuple(shell.color) == force_colour(2.0)
        assert "peak 2.0 N" in r.force.text.content
        r.show(3)
        assert shell.visible and tuple(shell.color) == (230, 40, 40)
        assert "peak 40.0 N, mean 15.0 N" in r.force.text.content
        r.show(5)
        assert not shell.visible
    finally:
        server.stop()
        r.close()
