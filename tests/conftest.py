import os

os.environ.setdefault("MUJOCO_GL", "egl")

import gymnasium as gym
import numpy as np
import pytest

import delfly_gym  # noqa: F401
from delfly_gym import DISTURBANCES_OFF, ENV_ID


@pytest.fixture
def quiet_env():
    """The env with every disturbance off."""
    env = gym.make(ENV_ID, **DISTURBANCES_OFF).unwrapped
    yield env
    env.close()


@pytest.fixture
def rng():
    return np.random.default_rng(1234)
