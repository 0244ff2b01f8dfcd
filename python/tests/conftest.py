"""Shared fixtures: the built-in robots and seeded random states."""

from __future__ import annotations

import numpy as np
import pytest

import kraken


@pytest.fixture(scope="session", params=["lab_2dof", "kraken_7dof"])
def robot(request: pytest.FixtureRequest) -> kraken.Robot:
    return kraken.Robot.builtin(request.param)


def random_states(n: int, count: int, seed: int = 7) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """``count`` states of an ``n``-joint arm: angles within +-pi, rates +-2 rad/s,
    accelerations +-5 rad/s² (seeded)."""
    rng = np.random.default_rng(seed)
    q = rng.uniform(-np.pi, np.pi, (count, n))
    qd = rng.uniform(-2.0, 2.0, (count, n))
    qdd = rng.uniform(-5.0, 5.0, (count, n))
    return q, qd, qdd
