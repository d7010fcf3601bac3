"""Training-only reward shaping: a penalty on throttle activity.

The env's own throttle term charges each step's throttle change, which a policy barely notices
(a 3 % throttle oscillation at 2 Hz costs under 0.01 per step against a PIV-ready reward of
1). The evaluation, like the paper, reports the throttle's standard deviation, so training
charges what that figure measures: the throttle flown minus its own running mean,

    r_smooth = -weight * min(((u - u_ema) / scale_pct) ** 2, cap),

with ``u`` the throttle command in percent (read back from the observation's previous-action
entry, so residual and whole-action policies are charged alike) and ``u_ema`` its exponential
mean over ``time_constant_s``. The term is added to the env's reward and reported in
``info["throttle_smoothing_reward"]``.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np
from stable_baselines3.common.vec_env import VecEnv, VecEnvWrapper

from delfly_gym.envs.layout import A_THROTTLE, O_PREV_ACTION, THROTTLE_CENTER_PCT, THROTTLE_HALF_RANGE_PCT

OBS_THROTTLE = O_PREV_ACTION + A_THROTTLE  # the observation's previous-throttle-action entry


def throttle_pct(observation: np.ndarray) -> np.ndarray:
    """The throttle command last flown (%), from a batch of observations."""
    return THROTTLE_CENTER_PCT + THROTTLE_HALF_RANGE_PCT * np.asarray(observation, dtype=np.float64)[:, OBS_THROTTLE]


def smoothing_penalty(
    throttle: np.ndarray, mean: np.ndarray, weight: float, scale_pct: float, cap: float
) -> np.ndarray:
    """``-weight * min(((throttle - mean) / scale_pct)^2, cap)`` (both in %)."""
    return -weight * np.minimum(((throttle - mean) / scale_pct) ** 2, cap)


class ThrottleSmoothingReward(VecEnvWrapper):
    """Adds :func:`smoothing_penalty` to a ``VecEnv``'s rewards.

    Args:
        venv: the training env (after the residual wrapper, if any).
        weight: penalty weight, >= 0 (0 leaves the rewards as they are).
        scale_pct: throttle deviation (%) that costs ``weight``, > 0.
        time_constant_s: the running mean's time constant, > 0.
        control_dt_s: the env's control period, > 0.
        cap: the largest charged squared deviation in units of ``scale_pct``, > 0.
    """

    def __init__(
        self,
        venv: VecEnv,
        weight: float,
        scale_pct: float = 1.0,
        time_constant_s: float = 2.0,
        control_dt_s: float = 1.0 / 30.0,
        cap: float = 4.0,
    ) -> None:
        for name, value, lo_ok in (
            ("weight", weight, True),
            ("scale_pct", scale_pct, False),
            ("time_constant_s", time_constant_s, False),
            ("control_dt_s", control_dt_s, False),
            ("cap", cap, False),
        ):
            if not (math.isfinite(value) and (value >= 0.0 if lo_ok else value > 0.0)):
                raise ValueError(f"{name} must be finite and {'>= 0' if lo_ok else '> 0'}, got {value!r}")
        super().__init__(venv)
        self.weight = float(weight)
        self.scale_pct = float(scale_pct)
        self.cap = float(cap)
        self.alpha = min(1.0, control_dt_s / time_constant_s)
        self.mean = np.zeros(self.num_envs)

    def reset(self) -> np.ndarray:
        obs = self.venv.reset()
        self.mean = throttle_pct(obs)
        return obs

    def step_wait(self) -> tuple[np.ndarray, np.ndarray, np.ndarray, list[dict[str, Any]]]:
        obs, rewards, dones, infos = self.venv.step_wait()
        flown = throttle_pct(obs)
        for i in np.flatnonzero(dones):  # obs holds the next episode's start there
            flown[i] = throttle_pct(infos[i]["terminal_observation"][None])[0]
        self.mean += self.alpha * (flown - self.mean)
        penalty = smoothing_penalty(flown, self.mean, self.weight, self.scale_pct, self.cap)
        rewards = np.asarray(rewards, dtype=np.float64) + penalty
        for i, info in enumerate(infos):
            info["throttle_smoothing_reward"] = float(penalty[i])
        starts = throttle_pct(obs)
        self.mean[dones] = starts[np.asarray(dones, dtype=bool)]
        return obs, rewards.astype(np.float32), dones, infos
