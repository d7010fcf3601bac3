"""The native batched vector env of ``DelFly-PositionHold-v0``: every sub-env's DelFly lives in
one MuJoCo model and the plant and task maths run once for the whole batch."""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np
from gymnasium.utils import seeding
from gymnasium.vector import AutoresetMode, VectorEnv
from gymnasium.vector.utils import batch_space

from ..plant.attitude import AttitudeGains
from ..plant.simulator import TunnelSimulator
from .kernels import (
    I_ATT_DEG,
    I_FLAP_HZ,
    I_POS_ERR,
    I_T_ALIVE,
    I_T_PIV,
    I_T_POSITION,
    I_T_THROTTLE,
    I_THROTTLE,
    I_TIME,
    I_VEL,
    I_VOLT,
    IB_BATTERY_EMPTY,
    IB_CRASHED,
    IB_NUMERICAL,
    IB_OUT_OF_BOUNDS,
    IB_PIV,
    N_INFO,
    N_INFO_FLAGS,
    apply_actions,
    fill_info,
    finish_vector_step,
    start_episodes,
)
from .position_hold import DelFlyPositionHoldEnv, make_task_batch

_NO_ROWS = np.zeros(0, dtype=np.int64)
_INFO_KEYS = (
    "position_error_m",
    "velocity_mps",
    "attitude_deg",
    "throttle_pct",
    "flap_frequency_hz",
    "battery_voltage_v",
    "sim_time_s",
    "piv_ready",
    "reward_terms",
    "out_of_bounds",
    "crashed",
    "battery_empty",
    "numerical_error",
)
_INFO_MASK_KEYS = tuple("_" + k for k in _INFO_KEYS)
_AUTORESET_MODES = {m.value: m for m in (AutoresetMode.NEXT_STEP, AutoresetMode.SAME_STEP)}


class DelFlyPositionHoldVectorEnv(VectorEnv):
    """``num_envs`` copies of :class:`~delfly_gym.envs.DelFlyPositionHoldEnv` stepped as one batch.

    Each sub-env has its own random generator, seeded exactly as the single env's
    ``reset(seed=...)`` seeds its ``np_random``, and its own episode bookkeeping; sub-env ``i``
    reset with seed ``s`` flies the same trajectory, bit for bit, as the single env reset with
    seed ``s`` under the same actions. ``reset(seed=s)`` seeds sub-env ``i`` with ``s + i`` (as
    Gymnasium's ``SyncVectorEnv``); a list gives one seed per sub-env.

    Args:
        num_envs: sub-envs, >= 1.
        autoreset_mode: ``"NextStep"`` (Gymnasium's default: the step after an episode's end
            resets that sub-env, returning its first observation with reward 0) or
            ``"SameStep"`` (reset within the ending step; the ended episode's last observation
            and info are in ``info["final_obs"]``, an object array, and ``info["final_info"]``,
            a vector info of the ended rows, laid out as Gymnasium's ``SyncVectorEnv`` does), or the
            :class:`gymnasium.vector.AutoresetMode` members.
        **env_kwargs: every argument of the single env except ``render_mode``.

    Info: arrays with a leading batch axis under the single env's keys (``reward_terms`` is a
    dict of arrays), each with its ``_key`` mask as Gymnasium's vector envs do.
    """

    metadata: dict[str, Any] = {"autoreset_mode": AutoresetMode.NEXT_STEP, "render_modes": []}  # noqa: RUF012

    def __init__(
        self, num_envs: int = 1, autoreset_mode: str | AutoresetMode = AutoresetMode.NEXT_STEP, **env_kwargs: Any
    ) -> None:
        if not (isinstance(num_envs, (int, np.integer)) and num_envs >= 1):
            raise ValueError(f"num_envs must be an integer >= 1, got {num_envs!r}")
        mode = autoreset_mode if isinstance(autoreset_mode, AutoresetMode) else _AUTORESET_MODES.get(autoreset_mode)
        if mode not in (AutoresetMode.NEXT_STEP, AutoresetMode.SAME_STEP):
            raise ValueError(f"autoreset_mode must be 'NextStep' or 'SameStep', got {autoreset_mode!r}")
        if env_kwargs.get("render_mode") is not None:
            raise ValueError("the native vector env does not render; use gymnasium.make for rendering")
        env_kwargs.pop("render_mode", None)
        env_kwargs.pop("max_episode_steps", None)  # episodes end by episode_duration_s
        # one single env validates the arguments and provides the conversions
        self.template = DelFlyPositionHoldEnv(**env_kwargs)
        t = self.template
        self.num_envs = int(num_envs)
        self.autoreset_mode = mode
        self.metadata = {**self.metadata, "autoreset_mode": mode}
        self.config = t.config
        self.action_mode = t.action_mode
        self.single_action_space = t.action_space
        self.single_observation_space = t.observation_space
        self.action_space = batch_space(self.single_action_space, self.num_envs)
        self.observation_space = batch_space(self.single_observation_space, self.num_envs)
        self.sim = TunnelSimulator(self.config, num_vehicles=self.num_envs)
        self.task = make_task_batch(self.num_envs, self.config, t.safety_box_m, t.reward_weights, t.episode_duration_s)
        self._rngs: list[np.random.Generator | None] = [None] * self.num_envs
        self._seeds: list[int | None] = [None] * self.num_envs
        self._needs_reset = np.zeros(self.num_envs, dtype=bool)
        self._all = np.arange(self.num_envs, dtype=np.int64)
        self._trim_actions = np.zeros((self.num_envs, 3), dtype=np.float32)
        self._throttle = np.zeros(self.num_envs)

    # -- seeding and resets -----------------------------------------------------------------------
    @property
    def np_randoms(self) -> list[np.random.Generator]:
        """Each sub-env's generator (created unseeded on first use, like ``Env.np_random``)."""
        for i, r in enumerate(self._rngs):
            if r is None:
                self._rngs[i], self._seeds[i] = seeding.np_random()
        return self._rngs  # type: ignore[return-value]

    def _reset_rows(self, rows: np.ndarray, seeds: list[int | None], options: dict[str, Any]) -> None:
        """Reset sub-envs ``rows`` (int64): the plant in one compiled call, the task in two."""
        row_list = rows.tolist()
        rngs = self._rngs
        for i, seed in zip(row_list, seeds, strict=True):
            if seed is not None or rngs[i] is None:
                rngs[i], self._seeds[i] = seeding.np_random(seed)
        if options:
            if "set_point_m" in options:
                sp = np.asarray(options["set_point_m"], dtype=np.float64)
                if sp.shape not in ((3,), (self.num_envs, 3)) or not np.all(np.isfinite(sp)):
                    raise ValueError("options['set_point_m'] must be three finite numbers (or one row per env)")
                self.task.set_point[rows] = sp if sp.shape == (3,) else sp[rows]
            exact = bool(options.get("exact_trim", False))
        else:
            exact = False
        init = self.sim.reset_vehicles(
            rows, [rngs[i] for i in row_list], position_offset_m=self.template.initial_offset_m, exact_trim=exact
        )
        task = self.task
        start_episodes(
            rows,
            init,
            self.config.drive.offset_hz,
            self.action_mode == "attitude",
            self._trim_actions,
            self._needs_reset,
            self.sim.state,
            self.sim.link,
            task.set_point,
            task.scalars,
            task.obs,
            task.errors,
            task.n_steps,
            task.prev_action,
            task.throttle_pct,
            task.terms,
            task.flags,
            task.piv,
            task.terminated,
            task.truncated,
            task.reward,
        )

    def reset(
        self, *, seed: int | list[int | None] | None = None, options: dict[str, Any] | None = None
    ) -> tuple[np.ndarray, dict[str, Any]]:
        """Reset every sub-env (or those in ``options["reset_mask"]``)."""
        options = dict(options or {})
        mask = options.pop("reset_mask", None)
        rows = self._all if mask is None else np.flatnonzero(np.asarray(mask, dtype=bool))
        if seed is None:
            seeds: list[int | None] = [None] * len(rows)
        elif isinstance(seed, (int, np.integer)):
            seeds = [int(seed) + i for i in range(len(rows))]
        else:
            seeds = list(seed)
            if len(seeds) != self.num_envs:
                raise ValueError(f"seed must be an int or a list of {self.num_envs} seeds, got {len(seeds)}")
            seeds = [seeds[i] for i in rows.tolist()]
        self._reset_rows(rows, seeds, options)
        return self.task.obs.copy(), self._info()

    # -- stepping ---------------------------------------------------------------------------------
    def step(self, actions: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, dict[str, Any]]:
        a = (
            actions
            if isinstance(actions, np.ndarray) and actions.dtype.kind == "f"
            else np.asarray(actions, np.float64)
        )
        if a.shape != (self.num_envs, 3):
            raise ValueError(f"actions must have shape ({self.num_envs}, 3), got {np.shape(actions)}")
        task, sim = self.task, self.sim
        # NEXT_STEP: sub-envs whose episode ended last step start over and ignore this action
        pending = self._needs_reset if self.autoreset_mode is AutoresetMode.NEXT_STEP else None
        held = np.flatnonzero(pending) if pending is not None else _NO_ROWS
        bad = apply_actions(a, task.actions, self._throttle, sim.cmd, self.action_mode == "attitude")
        if bad >= 0:
            raise ValueError(f"actions must be finite, got {a[bad]} in row {bad}")
        if len(held):
            pending = pending.copy()
            self._reset_rows(held, [None] * len(held), {})
        sim.step(hold=pending if len(held) else None)
        n = self.num_envs
        obs = np.empty((n, task.obs.shape[1]), dtype=np.float32)
        reward = np.empty(n)
        terminated = np.empty(n, dtype=bool)
        truncated = np.empty(n, dtype=bool)
        done = np.empty(n, dtype=bool)
        buf = np.empty((n, N_INFO))
        flags = np.empty((n, N_INFO_FLAGS), dtype=np.bool_)
        n_done = finish_vector_step(
            sim.summary(),
            sim.state,
            sim.link,
            self._throttle,
            held,
            self._trim_actions,
            *task.step_arrays(),
            task.throttle_pct,
            obs,
            reward,
            terminated,
            truncated,
            done,
            buf,
            flags,
        )
        info = _info_dict(buf, flags, masks=True)
        if self.autoreset_mode is AutoresetMode.SAME_STEP and n_done:
            rows = np.flatnonzero(done)
            final_obs = np.full(self.num_envs, None, dtype=object)
            for i in rows.tolist():
                final_obs[i] = obs[i].copy()
            final_info = _masked(info, done)
            self._reset_rows(rows, [None] * len(rows), {})
            obs = task.obs.copy()
            _copy_rows(info, self._info(rows), rows)
            info["final_obs"], info["_final_obs"] = final_obs, done.copy()
            info["final_info"], info["_final_info"] = final_info, done.copy()
        elif self.autoreset_mode is AutoresetMode.NEXT_STEP:
            self._needs_reset = done
        return obs, reward, terminated, truncated, info

    def _info(self, rows: np.ndarray | None = None) -> dict[str, Any]:
        """The vector info (with its ``_key`` masks); with ``rows``, only those rows' values
        (no masks), for :func:`_copy_rows`. The arrays are views of one fresh buffer per call."""
        r = self._all if rows is None else rows
        task = self.task
        c = self.config
        buf = np.empty((len(r), N_INFO))
        flags = np.empty((len(r), N_INFO_FLAGS), dtype=np.bool_)
        fill_info(
            self.sim.summary(),
            self.sim.state,
            task.set_point,
            task.throttle_pct,
            task.terms,
            task.flags,
            task.piv,
            c.battery,
            c.fixed_voltage_v,
            r,
            buf,
            flags,
        )
        return _info_dict(buf, flags, masks=rows is None)

    def set_attitude_gains(self, gains: AttitudeGains, indices: Sequence[int] | np.ndarray | None = None) -> None:
        """:meth:`DelFlyPositionHoldEnv.set_attitude_gains` for sub-envs ``indices`` (default:
        all): their on-board loops fly ``gains`` from the next step until their next reset."""
        self.sim.set_attitude_gains(gains, indices)

    # -- conversions shared with the single env ---------------------------------------------------
    def command_to_action(self, **command: float) -> np.ndarray:
        """See :meth:`DelFlyPositionHoldEnv.command_to_action` (one action for every sub-env)."""
        return self.template.command_to_action(**command)

    def action_to_command(self, action: np.ndarray) -> dict[str, float]:
        return self.template.action_to_command(action)

    def trim_actions(self) -> np.ndarray:
        """(num_envs, 3) the action holding each sub-env's trim at its last reset."""
        return self._trim_actions.copy()

    def close_extras(self, **kwargs: Any) -> None:
        self.template.close()


def _info_dict(buf: np.ndarray, flags: np.ndarray, masks: bool) -> dict[str, Any]:
    """The vector info as views of the buffers :func:`~delfly_gym.envs.kernels.fill_info`
    fills, with Gymnasium's ``_key`` masks (all rows) if ``masks``."""
    info: dict[str, Any] = {
        "position_error_m": buf[:, I_POS_ERR : I_POS_ERR + 3],
        "velocity_mps": buf[:, I_VEL : I_VEL + 3],
        "attitude_deg": buf[:, I_ATT_DEG : I_ATT_DEG + 3],
        "throttle_pct": buf[:, I_THROTTLE],
        "flap_frequency_hz": buf[:, I_FLAP_HZ],
        "battery_voltage_v": buf[:, I_VOLT],
        "sim_time_s": buf[:, I_TIME],
        "piv_ready": flags[:, IB_PIV],
        "reward_terms": {
            "piv": buf[:, I_T_PIV],
            "alive": buf[:, I_T_ALIVE],
            "position": buf[:, I_T_POSITION],
            "throttle": buf[:, I_T_THROTTLE],
        },
        "out_of_bounds": flags[:, IB_OUT_OF_BOUNDS],
        "crashed": flags[:, IB_CRASHED],
        "battery_empty": flags[:, IB_BATTERY_EMPTY],
        "numerical_error": flags[:, IB_NUMERICAL],
    }
    if masks:
        mask = _all_rows_mask(len(buf))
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


def info_row(info: dict[str, Any], i: int) -> dict[str, Any]:
    """The single-env info of row ``i`` of a vector info."""
    out: dict[str, Any] = {}
    for k, v in info.items():
        if k.startswith("_"):
            continue
        if isinstance(v, dict):
            out[k] = info_row(v, i)
        elif v.ndim == 1:
            out[k] = v[i].item()
        else:
            out[k] = v[i].copy()
    return out


def _copy_rows(dst: dict[str, Any], src: dict[str, Any], rows: np.ndarray) -> None:
    """Write ``src``, the info of ``rows`` only, into those rows of the vector info ``dst``."""
    for k, v in src.items():
        if isinstance(v, dict):
            _copy_rows(dst[k], v, rows)
        else:
            dst[k][rows] = v
