"""Residual learning on top of the paper's cascade: the policy adds a bounded correction to the
baseline's action, ``a = clip(a_cascade + scale * a_policy, -1, 1)``."""

from __future__ import annotations

from typing import Any

import numpy as np
from stable_baselines3.common.vec_env import VecEnv, VecEnvWrapper

from baselines import CascadeController

DEFAULT_RESIDUAL_SCALE = 0.2


def combine(base_action: np.ndarray, policy_action: np.ndarray, scale: float) -> np.ndarray:
    """The action flown: the baseline's plus ``scale`` times the policy's, clipped to [-1, 1]."""
    return np.clip(np.asarray(base_action) + scale * np.asarray(policy_action), -1.0, 1.0).astype(np.float32)


class ResidualVecEnv(VecEnvWrapper):
    """An SB3 ``VecEnv`` whose actions are corrections to the cascade baseline's.

    Args:
        venv: the vector env (the native one through :class:`delfly_gym.sb3.SB3VecEnv`).
        env: a single env of the same configuration, for the controller's conversions.
        scale: the correction's bound in action units, (0, 2].
    """

    def __init__(self, venv: VecEnv, env: Any, scale: float = DEFAULT_RESIDUAL_SCALE) -> None:
        if not (isinstance(scale, (int, float)) and 0.0 < scale <= 2.0):
            raise ValueError(f"scale must be in (0, 2], got {scale!r}")
        super().__init__(venv)
        self.scale = float(scale)
        self.controller = CascadeController(env)
        self._obs: np.ndarray | None = None
        self._starts = np.ones(self.num_envs, dtype=bool)

    def reset(self) -> np.ndarray:
        self._obs = self.venv.reset()
        self._starts = np.ones(self.num_envs, dtype=bool)
        return self._obs

    def step_async(self, actions: np.ndarray) -> None:
        if self._obs is None:
            raise RuntimeError("reset() the env before stepping it")
        base, _ = self.controller.predict(self._obs, episode_start=self._starts)
        self.venv.step_async(combine(base, actions, self.scale))

    def step_wait(self) -> tuple[np.ndarray, np.ndarray, np.ndarray, list[dict[str, Any]]]:
        obs, rewards, dones, infos = self.venv.step_wait()
        self._obs = obs
        self._starts = np.asarray(dones, dtype=bool).copy()
        return obs, rewards, dones, infos
