"""Stable-Baselines3 on the native vector env.

:class:`SB3VecEnv` presents :class:`~delfly_gym.envs.vector_position_hold.DelFlyPositionHoldVectorEnv`
as an SB3 ``VecEnv`` with the auto-reset semantics SB3 expects: when a sub-env's episode ends,
``step_wait`` returns ``done=True``, the first observation of the next episode, and the last one
of the ended episode in ``infos[i]["terminal_observation"]`` (``infos[i]["TimeLimit.truncated"]``
tells a time-out from a termination). Seeds set by ``seed()`` and options set by
``set_options()`` apply at the next ``reset()``, as for SB3's own vector envs.

    from stable_baselines3 import PPO
    from delfly_gym.sb3 import make_sb3_vec_env

    venv = make_sb3_vec_env(num_envs=16, seed=0, wind_speed_mps=1.2)
    PPO("MlpPolicy", venv).learn(100_000)
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np
from gymnasium.vector import AutoresetMode
from stable_baselines3.common.vec_env.base_vec_env import VecEnv, VecEnvIndices

from .envs.position_hold import check_actions, info_row
from .envs.vector_position_hold import DelFlyPositionHoldVectorEnv

_INFO_KEYS = ("position_error_m", "piv_ready", "out_of_bounds", "crashed", "battery_empty", "numerical_error")


class SB3VecEnv(VecEnv):
    """An SB3 ``VecEnv`` over the native batched vector env (which must auto-reset in the same
    step: ``autoreset_mode="SameStep"``)."""

    def __init__(self, venv: DelFlyPositionHoldVectorEnv) -> None:
        if not isinstance(venv, DelFlyPositionHoldVectorEnv):
            raise ValueError(f"venv must be a DelFlyPositionHoldVectorEnv, got {type(venv).__name__}")
        if venv.autoreset_mode is not AutoresetMode.SAME_STEP:
            raise ValueError("venv must use autoreset_mode='SameStep' (SB3 resets in the ending step)")
        self.venv = venv
        self.render_mode = None
        super().__init__(venv.num_envs, venv.single_observation_space, venv.single_action_space)
        self._actions: np.ndarray | None = None

    def reset(self) -> np.ndarray:
        seeds = self._seeds if any(s is not None for s in self._seeds) else None
        options = self._options[0] if self._options and self._options[0] else None
        obs, info = self.venv.reset(seed=seeds, options=options)
        self.reset_infos = [{k: info[k][i] for k in _INFO_KEYS} for i in range(self.num_envs)]
        self._reset_seeds()
        self._reset_options()
        return obs

    def step_async(self, actions: np.ndarray) -> None:
        self._actions = check_actions(actions, (self.num_envs, 3), "actions").astype(np.float32, copy=False)

    def step_wait(self) -> tuple[np.ndarray, np.ndarray, np.ndarray, list[dict[str, Any]]]:
        if self._actions is None:
            raise RuntimeError("step_wait() called without step_async()")
        obs, reward, terminated, truncated, info = self.venv.step(self._actions)
        self._actions = None
        dones = terminated | truncated
        infos: list[dict[str, Any]] = [{k: info[k][i] for k in _INFO_KEYS} for i in range(self.num_envs)]
        if dones.any():
            for i in np.flatnonzero(dones).tolist():
                infos[i]["terminal_observation"] = info["final_obs"][i]
                infos[i]["TimeLimit.truncated"] = bool(truncated[i] and not terminated[i])
                infos[i]["final_info"] = info_row(info["final_info"], i)
        return obs, reward.astype(np.float32), dones, infos

    def close(self) -> None:
        self.venv.close()

    # -- attribute access ------------------------------------------------------------------------
    def _indices(self, indices: VecEnvIndices) -> list[int]:
        if indices is None:
            return list(range(self.num_envs))
        rows = [indices] if isinstance(indices, (int, np.integer)) else list(indices)
        for i in rows:
            if not (isinstance(i, (int, np.integer)) and 0 <= i < self.num_envs):
                raise ValueError(f"indices must be in [0, {self.num_envs - 1}], got {indices!r}")
        return [int(i) for i in rows]

    def get_attr(self, attr_name: str, indices: VecEnvIndices = None) -> list[Any]:
        """Sub-env ``i``'s value of an attribute: per sub-env for ``config`` and
        ``wind_speed_mps``, else the vector env's (shared) value."""
        rows = self._indices(indices)
        if attr_name == "render_mode":
            return [None for _ in rows]
        if attr_name == "config":
            configs = self.venv.configs
            return [configs[i] for i in rows]
        if attr_name == "wind_speed_mps":
            speeds = self.venv.wind_speeds_mps
            return [float(speeds[i]) for i in rows]
        value = getattr(self.venv, attr_name)
        return [value for _ in rows]

    def set_attr(self, attr_name: str, value: Any, indices: VecEnvIndices = None) -> None:
        self._indices(indices)
        raise AttributeError(
            f"cannot set {attr_name!r}: the native vector env's settings are fixed at construction; build a new one "
            "(per-sub-env settings: sequences of num_envs values, e.g. wind_speed_mps=[0.8, 1.2, ...])"
        )

    def env_method(
        self, method_name: str, *method_args: Any, indices: VecEnvIndices = None, **method_kwargs: Any
    ) -> list:
        """Call a method of the vector env for sub-envs ``indices``: ``set_attitude_gains``
        once with those indices, other methods (conversions shared by every sub-env) once per
        index."""
        rows = self._indices(indices)
        fn = getattr(self.venv, method_name)
        if method_name == "set_attitude_gains":
            fn(*method_args, indices=rows, **method_kwargs)
            return [None for _ in rows]
        return [fn(*method_args, **method_kwargs) for _ in rows]

    def env_is_wrapped(self, wrapper_class: type, indices: VecEnvIndices = None) -> list[bool]:
        return [False for _ in self._indices(indices)]

    def get_images(self) -> Sequence[np.ndarray | None]:
        return [None for _ in range(self.num_envs)]


def make_sb3_vec_env(num_envs: int = 8, seed: int | None = None, **env_kwargs: Any) -> SB3VecEnv:
    """An SB3 ``VecEnv`` of ``num_envs`` sub-envs in one batch; ``seed`` seeds sub-env ``i``
    with ``seed + i`` at the first reset (as SB3's ``make_vec_env``). ``env_kwargs``: the
    vector env's, per-sub-env sequences included (``wind_speed_mps=[0.8, 1.2, 2.0, 2.4] * 4``)."""
    venv = SB3VecEnv(
        DelFlyPositionHoldVectorEnv(num_envs=num_envs, autoreset_mode=AutoresetMode.SAME_STEP, **env_kwargs)
    )
    if seed is not None:
        venv.seed(seed)
    return venv


__all__ = ["SB3VecEnv", "make_sb3_vec_env"]
