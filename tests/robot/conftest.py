"""Shared fixtures for the robot kinematics tests (seeded, deterministic)."""

from __future__ import annotations

import numpy as np
import pytest

from worker.robot import model


@pytest.fixture(scope="session")
def pin_model():
    from worker.robot.pinocchio_model import BimanualPinocchio

    return BimanualPinocchio()


def random_q(rng: np.random.Generator, n: int) -> np.ndarray:
    """n uniform in-limit single-arm configurations (n, 7)."""
    return rng.uniform(model.Q_LO, model.Q_HI, (n, 7))
