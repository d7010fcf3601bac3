"""Residual learning on top of a base controller: the policy adds a bounded correction to the
base's action, ``a = clip(a_base + scale * a_policy, -1, 1)``. The base is a cascade (``base=
"cascade"``): the paper's (the default) or one with a table of gains per tunnel speed
(``base_gains``: the tuned cascade's, as recorded in the run's config when it was trained, so
that a later re-tuning does not change a trained policy's base); or the trim alone (``base=
"trim"``, :class:`TrimBase`): each episode's trim action held constant, no feedback at all, so
that a policy with ``scale`` 1 flies the whole action from scratch, centred where the vehicle
flies instead of at the action space's middle (pitch 45 deg and 50 % throttle, from which a
fresh network falls out of the section within a second).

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
from delfly_gym.plant.checks import is_real_number

DEFAULT_RESIDUAL_SCALE = 0.2
#: the scale on the trim base: the policy commands the whole action's range around the trim
TRIM_SCALE = 1.0

#: the bases a residual policy may correct (see the module docstring)
RESIDUAL_BASES = ("cascade", "trim")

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


class TrimBase:
    """The trim action of each row's episode, held constant: a base without feedback.

    A vector env (the native one, or a wrapper of it) fixes each row's trim action when it
    resets the row (``trim_actions()``), so the base reads it at every call: it changes exactly
    when an episode starts, whichever auto-reset mode the env runs (under Gymnasium's default
    next-step mode the row resets one step after it reported its end). The single env computes
    its trim at the present voltage (``trim_action()``), so there the base keeps the value it
    read at the episode's start (``episode_start``, or the first call after :meth:`reset`):
    the trim pitch, zero heading and the trim throttle at the start voltage. It has the
    cascade's ``reset()`` / ``predict()`` and ``stale_after_s``, so the residual machinery and
    the evaluation fly it as they fly a cascade.

    Args:
        env: the env whose trims it reads (a single env, the native vector env, or a wrapper of
            either).
        stale_after_s: sample age beyond which the tracking link counts as silent (the
            correction is held then, as for a cascade), (0, 10] s.
    """

    name = "trim"

    def __init__(self, env: Any, stale_after_s: float = 0.25) -> None:
        core = getattr(env, "unwrapped", env)
        if not (hasattr(core, "trim_actions") or hasattr(core, "trim_action")):
            raise ValueError(f"env must be a DelFly env with trim_action() or trim_actions(), got {env!r}")
        if not (is_real_number(stale_after_s) and 0.0 < stale_after_s <= 10.0):
            raise ValueError(f"stale_after_s must be a number in (0, 10] s, got {stale_after_s!r}")
        self.env = core
        self.stale_after_s = float(stale_after_s)
        self._vector = hasattr(core, "trim_actions")
        self._held: np.ndarray | None = None  # the single env's trim of its episode

    def _current(self) -> np.ndarray:
        if self._vector:
            return np.asarray(self.env.trim_actions(), dtype=np.float32).reshape(-1, 3)
        return np.asarray(self.env.trim_action(), dtype=np.float32).reshape(1, 3)

    def reset(self, index: Any = None) -> None:
        """Start afresh: the single env's trim is read again at the next prediction (a vector
        env's rows are always read afresh; ``index`` is accepted for the cascade's signature)."""
        self._held = None

    def predict(
        self,
        observation: np.ndarray,
        state: Any = None,
        episode_start: np.ndarray | None = None,
        deterministic: bool = True,
    ) -> tuple[np.ndarray, Any]:
        """The trim actions, shaped as the observations' rows."""
        rows = np.atleast_2d(np.asarray(observation)).shape[0]
        if self._vector:
            action = self._current()
        else:
            starts = np.asarray(episode_start, dtype=bool).reshape(-1) if episode_start is not None else None
            if self._held is None or (starts is not None and starts.any()):
                self._held = self._current()
            action = self._held.copy()
        if action.shape[0] != rows:
            raise ValueError(f"observation has {rows} rows, the env {action.shape[0]}")
        return (action[0] if np.ndim(observation) == 1 else action), state


def check_base(base: Any, base_gains: Any = None) -> str:
    """``base`` checked: one of :data:`RESIDUAL_BASES`, and no gain table for the trim."""
    if base not in RESIDUAL_BASES:
        raise ValueError(f"residual base must be one of {RESIDUAL_BASES}, got {base!r}")
    if base == "trim" and base_gains is not None:
        raise ValueError("base_gains are a cascade's: the 'trim' base takes none")
    return base


def base_controller(env: Any, base_gains: BaseGains | None = None, base: str = "cascade") -> Any:
    """The base a residual policy corrects: the trim alone (``base="trim"``), the paper's
    cascade (``base_gains`` None) or the cascade flying the table's gains for each row's
    tunnel speed (chosen as the tuned cascade chooses)."""
    if check_base(base, base_gains) == "trim":
        return TrimBase(env)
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
        base: ``"cascade"`` (default) or ``"trim"`` (:class:`TrimBase`).
    """

    def __init__(
        self,
        venv: VecEnv,
        env: Any,
        scale: float = DEFAULT_RESIDUAL_SCALE,
        base_gains: BaseGains | None = None,
        base: str = "cascade",
    ) -> None:
        if not (is_real_number(scale) and 0.0 < scale <= 2.0):
            raise ValueError(f"scale must be in (0, 2], got {scale!r}")
        super().__init__(venv)
        self.scale = float(scale)
        self.base = base
        self.controller = base_controller(env, base_gains, base)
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
