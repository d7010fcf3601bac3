"""The native batched vector env of ``DelFly-PositionHold-v0``: every sub-env's DelFly lives in
one MuJoCo model and the plant and task maths run once for the whole batch."""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium import spaces
from gymnasium.utils import seeding
from gymnasium.vector import AutoresetMode, VectorEnv
from gymnasium.vector.utils import batch_space

from ..plant.attitude import AttitudeGains
from ..plant.config import PlantConfig
from ..plant.simulator import TunnelSimulator
from .core import PositionHoldCore
from .layout import INFO_KEYS, OBS_HIGH, OBS_LOW, ActionMap, info_dict
from .position_hold import check_actions, check_options, check_set_point, info_row

__all__ = ["DelFlyPositionHoldVectorEnv", "info_row"]

_NO_ROWS = np.zeros(0, dtype=np.int64)
_INFO_MASK_KEYS = tuple("_" + k for k in INFO_KEYS)
_AUTORESET_MODES = {m.value: m for m in (AutoresetMode.NEXT_STEP, AutoresetMode.SAME_STEP)}


class DelFlyPositionHoldVectorEnv(VectorEnv):
    """``num_envs`` copies of :class:`~delfly_gym.envs.DelFlyPositionHoldEnv` stepped as one batch.

    Each sub-env has its own random generator, seeded exactly as the single env's
    ``reset(seed=...)`` seeds its ``np_random``, and its own episode bookkeeping; sub-env ``i``
    reset with seed ``s`` flies the same trajectory, bit for bit, as the single env reset with
    seed ``s`` (and sub-env ``i``'s settings) under the same actions. ``reset(seed=s)`` seeds
    sub-env ``i`` with ``s + i`` (as Gymnasium's ``SyncVectorEnv``); a list gives one seed per
    sub-env.

    Args:
        num_envs: sub-envs, >= 1.
        autoreset_mode: ``"NextStep"`` (Gymnasium's default: the step after an episode's end
            resets that sub-env, returning its first observation with reward 0) or
            ``"SameStep"`` (reset within the ending step; the ended episode's last observation
            and info are in ``info["final_obs"]``, an object array, and ``info["final_info"]``,
            a vector info of the ended rows, laid out as Gymnasium's ``SyncVectorEnv`` does), or the
            :class:`gymnasium.vector.AutoresetMode` members.
        **env_kwargs: every argument of the single env except ``render_mode``. The per-vehicle
            settings (``wind_speed_mps``, ``domain_randomization``, ``turbulence_intensity``,
            ``initial_charge``, ``initial_voltage_v``, ``attitude_gains``) may also be a
            sequence of ``num_envs`` values, one per sub-env: e.g.
            ``wind_speed_mps=[0.8, 1.2, 2.0, 2.4] * 16`` trains on the four paper speeds in one
            batch.

    Info: arrays with a leading batch axis under the single env's keys (``reward_terms`` is a
    dict of arrays), each with its ``_key`` mask as Gymnasium's vector envs do.
    """

    metadata: dict[str, Any] = {"autoreset_mode": AutoresetMode.NEXT_STEP, "render_modes": []}  # noqa: RUF012

    def __init__(
        self, num_envs: int = 1, autoreset_mode: str | AutoresetMode = AutoresetMode.NEXT_STEP, **env_kwargs: Any
    ) -> None:
        if not (isinstance(num_envs, (int, np.integer)) and not isinstance(num_envs, bool) and num_envs >= 1):
            raise ValueError(f"num_envs must be an integer >= 1, got {num_envs!r}")
        mode = autoreset_mode if isinstance(autoreset_mode, AutoresetMode) else _AUTORESET_MODES.get(autoreset_mode)
        if mode not in (AutoresetMode.NEXT_STEP, AutoresetMode.SAME_STEP):
            raise ValueError(f"autoreset_mode must be 'NextStep' or 'SameStep', got {autoreset_mode!r}")
        if env_kwargs.get("render_mode") is not None:
            raise ValueError("the native vector env does not render; use gymnasium.make for rendering")
        env_kwargs.pop("render_mode", None)
        env_kwargs.pop("max_episode_steps", None)  # episodes end by episode_duration_s
        for k in ("render_width", "render_height"):
            env_kwargs.pop(k, None)
        self.core = PositionHoldCore(int(num_envs), per_row=True, **env_kwargs)
        self.num_envs = int(num_envs)
        self.autoreset_mode = mode
        self.metadata = {**self.metadata, "autoreset_mode": mode}
        self.single_action_space = spaces.Box(-1.0, 1.0, shape=(3,), dtype=np.float32)
        self.single_observation_space = spaces.Box(OBS_LOW, OBS_HIGH, dtype=np.float32)
        self.action_space = batch_space(self.single_action_space, self.num_envs)
        self.observation_space = batch_space(self.single_observation_space, self.num_envs)
        self._rngs: list[np.random.Generator | None] = [None] * self.num_envs
        self._seeds: list[int | None] = [None] * self.num_envs
        self._needs_reset = np.zeros(self.num_envs, dtype=bool)
        self._started = False  # reset() before the first step (afterwards sub-envs auto-reset)

    # -- the configuration ----------------------------------------------------------------------
    @property
    def config(self) -> PlantConfig:
        """Sub-env 0's plant configuration (:attr:`configs` has every sub-env's)."""
        return self.core.config

    @property
    def configs(self) -> list[PlantConfig]:
        """Each sub-env's plant configuration."""
        return list(self.core.configs)

    @property
    def wind_speeds_mps(self) -> np.ndarray:
        """(num_envs,) each sub-env's tunnel speed (m/s)."""
        return self.core.task.wind_speed_mps.copy()

    @property
    def sim(self) -> TunnelSimulator:
        """The plant (one vehicle per sub-env)."""
        return self.core.sim

    @property
    def action_map(self) -> ActionMap:
        return self.core.action_map

    @property
    def action_mode(self) -> str:
        return self.core.settings.action_mode

    # -- seeding and resets -----------------------------------------------------------------------
    @property
    def np_randoms(self) -> list[np.random.Generator]:
        """Each sub-env's generator (created unseeded on first use, like ``Env.np_random``)."""
        for i, r in enumerate(self._rngs):
            if r is None:
                self._rngs[i], self._seeds[i] = seeding.np_random()
        return self._rngs  # type: ignore[return-value]

    def _reset_rows(self, rows: np.ndarray, seeds: list[int | None], options: dict[str, Any]) -> None:
        """Reset sub-envs ``rows`` (int64): the plant in one compiled call, the task in another."""
        row_list = rows.tolist()
        rngs = self._rngs
        for i, seed in zip(row_list, seeds, strict=True):
            if seed is not None or rngs[i] is None:
                rngs[i], self._seeds[i] = seeding.np_random(seed)
        sp = None
        exact = False
        if options:
            if "set_point_m" in options:
                sp = check_set_point(options["set_point_m"], "options['set_point_m']", rows=self.num_envs)
            exact = bool(options.get("exact_trim", False))
        self.core.reset_rows(rows, [rngs[i] for i in row_list], exact_trim=exact, set_point_m=sp)
        self._needs_reset[rows] = False

    def reset(
        self, *, seed: int | list[int | None] | None = None, options: dict[str, Any] | None = None
    ) -> tuple[np.ndarray, dict[str, Any]]:
        """Reset every sub-env (or those in ``options["reset_mask"]``)."""
        options = dict(check_options(options, ("set_point_m", "exact_trim", "reset_mask")))
        mask = options.pop("reset_mask", None)
        if mask is None:
            rows = self.core.all_rows
        else:
            m = np.asarray(mask)
            if m.dtype != np.bool_ or m.shape != (self.num_envs,):
                raise ValueError(
                    f"options['reset_mask'] must be {self.num_envs} booleans (one per sub-env), got {mask!r}"
                )
            rows = np.flatnonzero(m)
        n = self.num_envs
        if seed is None:
            seeds: list[int | None] = [None] * len(rows)
        elif _is_seed(seed):
            seeds = [int(seed) + i for i in rows.tolist()] if mask is not None else [int(seed) + i for i in range(n)]
        else:
            listed = list(seed) if isinstance(seed, (list, tuple, np.ndarray)) else None
            if listed is None or len(listed) != n or not all(s is None or _is_seed(s) for s in listed):
                raise ValueError(f"seed must be a non-negative int, None, or a list of {n} of them, got {seed!r}")
            seeds = [None if listed[i] is None else int(listed[i]) for i in rows.tolist()]
        if len(rows):
            self._reset_rows(rows, seeds, options)
        self._started = True
        return self.core.task.obs.copy(), self._info()

    # -- stepping ---------------------------------------------------------------------------------
    def step(self, actions: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, dict[str, Any]]:
        if not self._started:
            raise gym.error.ResetNeeded("step() needs episodes: call reset() first")
        a = check_actions(actions, (self.num_envs, 3), "actions")
        # NEXT_STEP: sub-envs whose episode ended last step start over and ignore this action
        pending = self._needs_reset if self.autoreset_mode is AutoresetMode.NEXT_STEP else None
        held = np.flatnonzero(pending) if pending is not None else _NO_ROWS
        self.core.apply_actions(a)  # raises on a non-finite action before anything is reset
        if len(held):
            pending = pending.copy()
            self._reset_rows(held, [None] * len(held), {})
        out = self.core.advance(held, pending)
        obs = out.obs
        info = _info_dict(out.info, out.info_flags, masks=True)
        if self.autoreset_mode is AutoresetMode.SAME_STEP and out.done.any():
            done = out.done
            rows = np.flatnonzero(done)
            final_obs = np.full(self.num_envs, None, dtype=object)
            for i in rows.tolist():
                final_obs[i] = obs[i].copy()
            final_info = _masked(info, done)
            self._reset_rows(rows, [None] * len(rows), {})
            obs = self.core.task.obs.copy()
            _copy_rows(info, self._info(rows), rows)
            info["final_obs"], info["_final_obs"] = final_obs, done.copy()
            info["final_info"], info["_final_info"] = final_info, done.copy()
        elif self.autoreset_mode is AutoresetMode.NEXT_STEP:
            self._needs_reset = out.done.copy()
        return obs, out.reward, out.terminated, out.truncated, info

    def _info(self, rows: np.ndarray | None = None) -> dict[str, Any]:
        """The vector info (with its ``_key`` masks); with ``rows``, only those rows' values
        (no masks), for :func:`_copy_rows`. The arrays are views of one fresh buffer per call."""
        values, flags = self.core.info(rows)
        return _info_dict(values, flags, masks=rows is None)

    def set_attitude_gains(self, gains: AttitudeGains, indices: Sequence[int] | np.ndarray | None = None) -> None:
        """:meth:`DelFlyPositionHoldEnv.set_attitude_gains` for sub-envs ``indices`` (default:
        all): their on-board loops fly ``gains`` from the next step until their next reset."""
        self.sim.set_attitude_gains(gains, indices)

    def start_tracking_outage(self, duration_s: float, indices: Sequence[int] | np.ndarray | None = None) -> None:
        """:meth:`DelFlyPositionHoldEnv.start_tracking_outage` for sub-envs ``indices``
        (default: all)."""
        self.sim.start_tracking_outage(duration_s, indices)

    # -- conversions shared with the single env ---------------------------------------------------
    def command_to_action(self, **command: float) -> np.ndarray:
        """See :meth:`DelFlyPositionHoldEnv.command_to_action` (one action for every sub-env)."""
        return self.core.action_map.to_action(**command)

    def action_to_command(self, action: np.ndarray) -> dict[str, float]:
        return self.core.action_map.to_command(action)

    def trim_actions(self) -> np.ndarray:
        """(num_envs, 3) the action holding each sub-env's trim at its last reset."""
        return self.core.task.trim_action.copy()


def _is_seed(seed: Any) -> bool:
    return isinstance(seed, (int, np.integer)) and not isinstance(seed, (bool, np.bool_)) and seed >= 0


def _info_dict(values: np.ndarray, flags: np.ndarray, masks: bool) -> dict[str, Any]:
    """The vector info as views of the arrays :meth:`PositionHoldCore.info` fills, with
    Gymnasium's ``_key`` masks (all rows) if ``masks``."""
    info = info_dict(values, flags)
    if masks:
        mask = _all_rows_mask(len(values))
        for k in _INFO_MASK_KEYS:
            info[k] = mask
    return info


_MASKS: dict[int, np.ndarray] = {}


def _all_rows_mask(n: int) -> np.ndarray:
    """A read-only all-True mask of ``n`` rows, shared by every info (it never changes)."""
    mask = _MASKS.get(n)
    if mask is None:
        mask = np.ones(n, dtype=bool)
        mask.flags.writeable = False
        _MASKS[n] = mask
    return mask


def _masked(info: dict[str, Any], rows: np.ndarray) -> dict[str, Any]:
    """A copy of a vector info holding only ``rows`` (zeros elsewhere, ``_key`` masks =
    ``rows``), as Gymnasium's vector envs lay out ``info["final_info"]``."""
    out: dict[str, Any] = {}
    for k, v in info.items():
        if k.startswith("_"):
            continue
        if isinstance(v, dict):
            out[k] = _masked(v, rows)
        else:
            a = np.zeros_like(v)
            a[rows] = v[rows]
            out[k] = a
        out["_" + k] = rows.copy()
    return out


def _copy_rows(dst: dict[str, Any], src: dict[str, Any], rows: np.ndarray) -> None:
    """Write ``src``, the info of ``rows`` only, into those rows of the vector info ``dst``."""
    for k, v in src.items():
        if isinstance(v, dict):
            _copy_rows(dst[k], v, rows)
        else:
            dst[k][rows] = v
