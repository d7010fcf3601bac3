"""Residual learning on top of a cascade: the policy adds a bounded correction to the cascade's
action, ``a = clip(a_cascade + scale * a_policy, -1, 1)``. The cascade is the paper's (the
default) or one with a table of gains per tunnel speed (``base_gains``: the tuned cascade's, as
recorded in the run's config when it was trained, so that a later re-tuning does not change a
trained policy's base).

While the tracking link is silent (the newest sample older than the cascade's
``stale_after_s``, 0.25 s: a WiFi outage) the correction is held at its last value computed on
a fresh sample, as the cascade holds its equilibrium: a correction computed from a stale
position, or one dropped all at once, can otherwise steer the vehicle out of the test section
(both seen in evaluation before this rule).
"""

from __future__ import annotations

from typing import Any

import numpy as np
from stable_baselines3.common.vec_env import VecEnv, VecEnvWrapper

from baselines import CascadeController
from baselines.paper_tables import CascadeGains
from delfly_gym.envs.layout import O_AGE

DEFAULT_RESIDUAL_SCALE = 0.2

#: A table of cascade gains per tunnel speed as stored in a run's config and a portable policy:
#: ``{"0.8": {"k_px": ..., ...}, "1.2": {...}}`` (speeds as strings, JSON's keys)
BaseGains = dict[str, dict[str, float]]


def check_base_gains(base_gains: Any) -> BaseGains | None:
    """``base_gains`` as a plain table (None: the paper's gains), checked.

    Raises:
        ValueError: not None or a non-empty mapping of tunnel speeds to complete gain sets.
    """
    if base_gains is None:
        return None
    if not isinstance(base_gains, dict) or not base_gains:
        raise ValueError(f"base_gains must be None or a table speed -> gains, got {base_gains!r}")
    table: BaseGains = {}
    for speed, gains in base_gains.items():
        try:
            v = float(speed)
            g = CascadeGains(**gains)
        except (TypeError, ValueError) as exc:
            raise ValueError(f"base_gains[{speed!r}] is not a tunnel speed with a complete gain set: {exc}") from exc
        table[f"{v:g}"] = {k: float(x) for k, x in vars(g).items()}
    return table


def base_controller(env: Any, base_gains: BaseGains | None = None) -> CascadeController:
    """The cascade a residual policy corrects: the paper's (``base_gains`` None) or the cascade
    flying the table's gains for each row's tunnel speed (chosen as the tuned cascade chooses)."""
    if base_gains is None:
        return CascadeController(env)
    import functools

    from baselines.tuning import select_gains

    table = {float(v): CascadeGains(**g) for v, g in check_base_gains(base_gains).items()}
    return CascadeController(env, gains=functools.partial(select_gains, table))


def tuned_base_gains() -> BaseGains:
    """The shipped tuned cascade's gains as a base-gains table (``train.py --residual-base tuned``)."""
    from baselines.tuning import tuned_gain_table

    return check_base_gains({f"{v:g}": vars(g) for v, g in tuned_gain_table().items()})


OBS_AGE = O_AGE  # the observation's sample-age entry


def combine(base_action: np.ndarray, policy_action: np.ndarray, scale: float) -> np.ndarray:
    """The action flown: the baseline's plus ``scale`` times the policy's, clipped to [-1, 1]."""
    correction = scale * np.asarray(policy_action, dtype=np.float64)
    return np.clip(np.asarray(base_action) + correction, -1.0, 1.0).astype(np.float32)


class CorrectionHold:
    """Holds each row's last correction while its tracking sample is stale."""

    def __init__(self, stale_after_s: float) -> None:
        self.stale_after_s = float(stale_after_s)
        self.last: np.ndarray | None = None

    def reset(self, rows: np.ndarray | None = None) -> None:
        if rows is None or self.last is None:
            self.last = None
        else:
            self.last[np.asarray(rows, dtype=bool)] = 0.0

    def __call__(self, observation: np.ndarray, policy_action: np.ndarray) -> np.ndarray:
        obs = np.atleast_2d(np.asarray(observation))
        act = np.atleast_2d(np.asarray(policy_action, dtype=np.float64))
        if self.last is None or self.last.shape != act.shape:
            self.last = np.zeros_like(act)
        fresh = obs[:, OBS_AGE] <= self.stale_after_s
        self.last[fresh] = act[fresh]
        out = self.last.copy()
        return out.reshape(np.shape(policy_action))


class ResidualVecEnv(VecEnvWrapper):
    """An SB3 ``VecEnv`` whose actions are corrections to the cascade baseline's.

    Args:
        venv: the vector env (the native one through :class:`delfly_gym.sb3.SB3VecEnv`).
        env: the env the cascade is built for: the native vector env itself (its rows may fly
            different tunnel speeds), or a single env of the same configuration.
        scale: the correction's bound in action units, (0, 2].
        base_gains: the cascade's gains per tunnel speed (None: the paper's), see
            :func:`base_controller`.
    """

    def __init__(
        self, venv: VecEnv, env: Any, scale: float = DEFAULT_RESIDUAL_SCALE, base_gains: BaseGains | None = None
    ) -> None:
        if not (isinstance(scale, (int, float)) and 0.0 < scale <= 2.0):
            raise ValueError(f"scale must be in (0, 2], got {scale!r}")
        super().__init__(venv)
        self.scale = float(scale)
        self.controller = base_controller(env, base_gains)
        self.hold = CorrectionHold(self.controller.stale_after_s)
        self._obs: np.ndarray | None = None
        self._starts = np.ones(self.num_envs, dtype=bool)

    def reset(self) -> np.ndarray:
        self._obs = self.venv.reset()
        self._starts = np.ones(self.num_envs, dtype=bool)
        self.hold.reset()
        return self._obs

    def step_async(self, actions: np.ndarray) -> None:
        if self._obs is None:
            raise RuntimeError("reset() the env before stepping it")
        base, _ = self.controller.predict(self._obs, episode_start=self._starts)
        self.hold.reset(self._starts)
        self.venv.step_async(combine(base, self.hold(self._obs, actions), self.scale))

    def step_wait(self) -> tuple[np.ndarray, np.ndarray, np.ndarray, list[dict[str, Any]]]:
        obs, rewards, dones, infos = self.venv.step_wait()
        self._obs = obs
        self._starts = np.asarray(dones, dtype=bool).copy()
        return obs, rewards, dones, infos
