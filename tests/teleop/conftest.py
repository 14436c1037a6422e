from __future__ import annotations

import pytest


@pytest.fixture
def env():
    from worker.sim.env import BimanualBoxEnv, EnvConfig

    e = BimanualBoxEnv(EnvConfig(cameras=None))
    e.reset(seed=3)
    yield e
    e.close()


@pytest.fixture
def session(env):
    from worker.teleop.session import TeleopSession

    return TeleopSession(env)
