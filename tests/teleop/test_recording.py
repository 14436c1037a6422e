"""A recorded teleop episode lands in a teleop dataset with the scripted demos' schema."""

from __future__ import annotations

import threading

import numpy as np
import pytest

LEFT, RIGHT = 0, 1


@pytest.fixture
def ctx(settings, queue):
    from worker.jobs.context import JobContext

    return JobContext(0, "test", queue, settings, threading.Event())


def test_recorded_episode_appears_in_dataset(session, env, ctx, settings):
    from control.db import session_scope
    from control.models import Dataset, Episode
    from control.world import WORLDS
    from worker.data.store import EpisodeStore
    from worker.jobs.teleop import save_teleop_episode

    session.set_grip(RIGHT, 0.5)
    session.step()
    session.record_start()
    cmds = []  # the command in force after each tick (joints from IK / lock, grippers)
    X = session.intent_pose(LEFT)
    for k in range(100):  # 1.0 s at 100 Hz
        if k == 30:
            session.set_lock(True, LEFT)
        if k == 70:
            session.set_lock(False)
        if k == 40:
            X[:3, 3] += [0.0, 0.0, 0.05]
            session.set_target(LEFT, X)
        session.step()
        cmds.append(env.command.copy())
    ep = session.record_stop()
    assert not session.status().recording

    ds_id, idx = save_teleop_episode(ctx, "my-teleop", ep, None, WORLDS["tight-9N"])
    ds_id2, idx2 = save_teleop_episode(
        ctx, "my-teleop", ep, None, WORLDS["tight-9N"]
    )  # same dataset, appended
    assert (ds_id2, idx2) == (ds_id, idx + 1)
    with session_scope(ctx.sessions) as s:
        ds = s.get(Dataset, ds_id)
        assert ds.kind == "teleop"
        rows = sorted(ds.episodes, key=lambda e: e.index)
        assert [e.length for e in rows] == [10, 10]  # knots at t = 0, 0.1, ..., 0.9 s
        assert isinstance(rows[0], Episode)
        path = settings.data_dir / ds.store_path
        ((on, off),) = rows[0].attrs["lock_intervals"]
        assert on == pytest.approx(0.3, abs=1 / 240) and off == pytest.approx(0.7, abs=1 / 240)
    store = EpisodeStore.open(path)
    data = store.episode(idx)
    assert data["actions"].shape == (10, 16)
    # action k is the command in force at t_{k+1}: after tick 10 k + 9
    expected = np.stack([cmds[10 * k + 9] for k in range(10)])
    assert np.array_equal(data["actions"], expected)
    assert np.array_equal(data["actions"][:, 15], np.full(10, 0.5))
    assert list(data["teleop_lock"]) == [False] * 3 + [True] * 4 + [False] * 3
    # same keys as a scripted state-mode episode
    scripted = {"actions", "joints", "prev_grip", "box_pose", "teleop_p_WG", "teleop_quat_WG",
                "teleop_psi", "teleop_lock", "teleop_control_arm", "teleop_grip"}  # fmt: skip
    assert set(data) == scripted
    attrs = store.episode_attrs(idx)
    assert attrs["outcome"]["outcome"] == "IV"  # the box was never lifted
    assert attrs["cmd_lock_error_max"]["pos"] <= 1e-10


def test_discard_and_box_reset_refused_while_recording(session):
    session.record_start()
    for _ in range(5):
        session.step()
    with pytest.raises(RuntimeError, match="recording"):
        session.reset_box()
    session.record_discard()
    assert not session.status().recording
    with pytest.raises(RuntimeError, match="not recording"):
        session.record_stop()
