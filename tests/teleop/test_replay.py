"""Replay places the recorded configuration: the viser link frames match FK of the recorded
joints (ground truth from the URDF chain), and the time slider / play controls drive it."""

from __future__ import annotations

import numpy as np
import pytest

from tests.conftest import wait_until
from tests.teleop.viser_client import ViserClient


@pytest.fixture
def episode(session):
    from worker.robot.sew import psi

    session.record_start()
    session.set_psi(0, psi(session.q[:7]) + 0.6)
    session.set_grip(1, 1.0)
    for _ in range(150):
        session.step()
    return session.record_stop()


@pytest.fixture
def replay(episode):
    from worker.jobs.teleop import start_viser
    from worker.teleop.replay import EpisodeReplay

    server, url = start_viser((18440, 18459))
    r = EpisodeReplay(server, episode.data, episode.attrs, "test")
    client = ViserClient(url)
    wait_until(lambda: server.get_clients(), timeout=10, what="client connect")
    yield r, client
    client.close()
    server.stop()
    r.close()


def link7_world(q7: np.ndarray, arm: int) -> np.ndarray:
    from worker.robot import model
    from worker.robot.kinematics import link_frames

    return (model.X_WB[arm] @ link_frames(q7)[7])[:3, 3]


def test_slider_places_recorded_configuration(replay, episode):
    r, client = replay
    q = episode.data["joints"]
    assert r.T == len(q) == 15
    client.set_gui(r.slider._impl.uuid, 12)
    wait_until(lambda: r.slider.value == 12, timeout=10, what="slider update")
    r.tick(0.03)
    assert r._shown == 12
    for arm, body in enumerate(r.scene.arms):
        frame = r.mirror.frames[(body, 6)]  # PyBullet link 6 = URDF link_7
        assert np.allclose(frame.position, link7_world(q[12, 7 * arm : 7 * arm + 7], arm),
                           atol=1e-6)  # fmt: skip
    box = r.mirror.frames[(r.scene.box, -1)]
    assert np.allclose(box.position, episode.data["box_pose"][12, :3], atol=1e-9)


def test_play_advances_at_speed_and_stops_at_end(replay):
    r, client = replay
    client.set_gui(r.speed._impl.uuid, "2")
    client.set_gui(r.play._impl.uuid, True)
    wait_until(lambda: r.play.value and r.speed.value == "2", timeout=10, what="play")
    r.tick(0.25)  # 0.25 s at 2x = 0.5 s = 5 steps at 10 Hz
    assert r._shown == 5
    for _ in range(20):
        r.tick(0.25)
    assert r._shown == r.T - 1 and not r.play.value


def test_trial_replay_highlights_the_chunk_in_force(episode):
    from worker.jobs.teleop import start_viser
    from worker.robot.kinematics import fk_world
    from worker.teleop.replay import EpisodeReplay, trial_replay_data

    d = episode.data
    N1, C, H = len(d["joints"]), 3, 16
    rng = np.random.default_rng(0)
    chunks = np.repeat(d["actions"][None, :1], C * H, axis=1).reshape(C, H, 16).copy()
    chunks[:, :, :14] += rng.normal(0, 0.05, (C, H, 14))
    arrays = {
        "t": np.arange(N1) / 10, "joints": d["joints"], "command": d["actions"],
        "box_pose": d["box_pose"].astype(np.float32), "opening": np.full((N1, 2), 0.11, np.float32),
        "chunk_t": np.array([0.1, 0.5, 0.9]), "chunks": chunks.astype(np.float32),
        "chunk_pos_cm": rng.uniform(0, 2, (C, H)).astype(np.float32),
    }  # fmt: skip
    server, _ = start_viser((18460, 18479))
    r = EpisodeReplay(server, trial_replay_data(arrays), {"outcome": {"outcome": "IV"}}, "trial")
    try:
        assert r.chunk_at(0) == -1 and not r.current_chunk.visible
        r.show(7)  # t = 0.7 s: the chunk predicted at 0.5 s is in force
        assert r.chunk_at(7) == 1 and r.current_chunk.visible
        Xl, Xr = fk_world(chunks[1, 3, :14].astype(np.float32).astype(float))
        pts = r.current_chunk.points  # left segments first, then right; segment 3 starts at knot 3
        assert np.allclose(pts[3, 0], Xl[:3, 3], atol=1e-6)
        assert np.allclose(pts[H - 1 + 3, 0], Xr[:3, 3], atol=1e-6)
        # fingers placed from the recorded opening (2 x joint value)
        s = r.scene
        assert np.allclose(s.finger_openings(), 0.055, atol=1e-9)
    finally:
        server.stop()
        r.close()
