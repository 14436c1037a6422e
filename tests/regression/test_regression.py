"""Behaviour regression: the episode loop reproduces the pre-refactor episodes bit for bit.

Each fixture (tests/regression/README.md) is regenerated here through today's code with the
recipe's seeds and inputs; every data and stream array must be identical (values, dtype,
shape), and so must the attrs and the stored transport error.

One deliberate change: a teleop recording's `cmd_lock_error_max` is now computed like a
scripted episode's, as FK of the commanded joints against the X_LR latched at engage
(`worker.episode.recorder`); the old teleop recorder took the TransformLock's own error,
the same quantity in other round-off (both are ~4e-16 m). The test checks the new value against
that definition on the fixture's own joint commands.
"""

from __future__ import annotations

import json

import numpy as np
import pytest

from tests.regression.record_fixtures import FIXTURES, _jsonable, teleop_episode

SCRIPTED = {"scripted_seed0.npz": (0, 9.0), "scripted_seed7.npz": (7, 16.0)}
PERTURBED = {"perturbed_eta0.0025.npz": 0.0025, "perturbed_eta0.npz": 0.0}
PERTURB_SOURCE = (7, 16.0)


def _attrs(a: dict) -> dict:
    return json.loads(json.dumps(a, sort_keys=True, default=_jsonable))


def _load(name: str) -> dict:
    with np.load(FIXTURES / name, allow_pickle=False) as f:
        return {k: f[k] for k in f.files}


def assert_same_arrays(fx: dict, data: dict, stream: dict) -> None:
    fx_data = {k for k in fx if "/" not in k and not k.endswith("_json")}
    fx_stream = {k.split("/", 1)[1] for k in fx if k.startswith("stream/")}
    assert set(data) == fx_data
    assert set(stream) == fx_stream
    for part, got, prefix in (("data", data, ""), ("stream", stream, "stream/")):
        for k, v in got.items():
            ref, v = fx[prefix + k], np.asarray(v)
            assert (v.dtype, v.shape) == (ref.dtype, ref.shape), f"{part}[{k}]"
            np.testing.assert_array_equal(v, ref, err_msg=f"{part}[{k}]")


def assert_same_episode(name: str, data: dict, stream: dict, attrs: dict) -> None:
    from worker.data.stats import episode_transport_error

    fx = _load(name)
    assert_same_arrays(fx, data, stream)
    assert _attrs(attrs) == json.loads(str(fx["attrs_json"]))
    assert _attrs(episode_transport_error(data)) == json.loads(str(fx["transport_error_json"]))


# ---- scripted demonstrations -----------------------------------------------------------------


def scripted_episode(seed: int, grip_force_n: float):  # noqa: ANN201
    """The recipe's `equivalent`: state mode, 96 px cameras configured but not rendered."""
    from worker.demos.expert import Demonstrator, ExpertConfig
    from worker.sim.cameras import CameraConfig
    from worker.sim.env import BimanualBoxEnv, EnvConfig
    from worker.sim.gripper import GripperSpec
    from worker.sim.scene import SceneConfig

    scene = SceneConfig(gripper=GripperSpec(finger_force=grip_force_n))
    env = BimanualBoxEnv(EnvConfig(scene=scene, cameras=CameraConfig(width=96, height=96)))
    try:
        return Demonstrator(env, ExpertConfig(images=False)).run(seed=seed, distribution="train")
    finally:
        env.close()


@pytest.fixture(scope="module")
def scripted():
    return {name: scripted_episode(*args) for name, args in SCRIPTED.items()}


@pytest.mark.parametrize("name", sorted(SCRIPTED))
def test_scripted_episode_is_unchanged(scripted, name):
    ep = scripted[name]
    assert_same_episode(name, ep.data, ep.stream, ep.attrs)


# ---- OU-perturbed regeneration ---------------------------------------------------------------


@pytest.mark.parametrize("name", sorted(PERTURBED))
def test_perturbed_regeneration_is_unchanged(scripted, name):
    from worker.demos.perturb import regenerate
    from worker.sim.cameras import CameraConfig
    from worker.sim.env import BimanualBoxEnv, EnvConfig
    from worker.sim.gripper import GripperSpec
    from worker.sim.scene import SceneConfig

    src = scripted[f"scripted_seed{PERTURB_SOURCE[0]}.npz"]
    scene = SceneConfig(gripper=GripperSpec(finger_force=PERTURB_SOURCE[1]))
    env = BimanualBoxEnv(EnvConfig(scene=scene, cameras=CameraConfig()))  # the job's env_like
    try:
        rng = np.random.default_rng([0, 0, 0])  # [job seed, source index, attempt]
        out = regenerate(
            env, src.data, src.stream, src.attrs, PERTURBED[name], 0.01, "both", rng, False
        )
    finally:
        env.close()
    assert_same_episode(name, *out)


# ---- teleop through the real viser GUI (record_fixtures' script, new intent accessor) --------


def test_teleop_episode_is_unchanged():
    from worker.data.stats import episode_transport_error
    from worker.robot.geometry import pose_error
    from worker.robot.kinematics import X_LR

    ep, _, _ = teleop_episode(intent=lambda session: session.intent())
    fx = _load("teleop_ws.npz")
    assert_same_arrays(fx, ep.data, ep.stream)
    assert _attrs(episode_transport_error(ep.data)) == json.loads(str(fx["transport_error_json"]))
    got, ref = _attrs(ep.attrs), json.loads(str(fx["attrs_json"]))
    new_err, old_err = got.pop("cmd_lock_error_max"), ref.pop("cmd_lock_error_max")
    assert got == ref
    # the deliberate change: FK of the commanded joints vs the latch, from the fixture's q_cmd
    q, locked = fx["stream/q_cmd"], np.flatnonzero(fx["stream/lock"])
    latch = X_LR(q[locked[0] - 1])  # latched from the command in force at engage
    err = np.array([pose_error(latch, X_LR(q[k])) for k in locked], dtype=float)
    assert new_err == {"pos": float(err[:, 0].max()), "rot": float(err[:, 1].max())}
    for key in ("pos", "rot"):
        assert abs(new_err[key] - old_err[key]) < 1e-16
