"""The one core of ``DelFly-PositionHold``: the task over a batch of rows, each row an episode
of one vehicle. The single env is the core with one row, the native vector env the core with
N rows plus the auto-reset bookkeeping; both return what the same kernels computed.

The core holds the validated configuration (:class:`TaskSettings` and one
:class:`~delfly_gym.plant.config.PlantConfig` per row), the simulator, the task arrays
(:class:`~delfly_gym.envs.kernels.TaskArrays`) and the :class:`~delfly_gym.envs.layout.ActionMap`.
It knows nothing of Gymnasium's API: seeding, spaces and auto-reset are the envs' business.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any

import numba
import numpy as np

from ..metrics import PIV_THRESHOLD_M, PIV_WINDOW_S
from ..plant.attitude import AttitudeGains
from ..plant.config import PER_VEHICLE_FIELDS, PlantConfig
from ..plant.dynamics import S_VOLT, P
from ..plant.simulator import TunnelSimulator
from .kernels import (
    PlantView,
    StepOutput,
    TaskArrays,
    TaskParams,
    apply_actions,
    fill_info,
    finish_step,
    new_step_output,
    observe,
    start_episodes,
    trim_actions,
)
from .layout import ACTION_MODES, DEFAULT_REWARD_WEIGHTS, N_INFO, N_INFO_FLAGS, N_OBS, REWARD_TERMS, ActionMap

_NO_ROWS = np.zeros(0, dtype=np.int64)
_ENTRY_POINTS: dict[tuple, Any] = {}


def _arg_key(a: Any) -> Any:
    if isinstance(a, np.ndarray):
        layout = "C" if a.flags.c_contiguous else "F" if a.flags.f_contiguous else "A"
        return (a.dtype, a.ndim, layout, a.flags.writeable)
    return type(a)


def _call_typed(kernel: Any, varying: tuple, *args: Any) -> Any:
    """``kernel(*args)`` through the machine code compiled for these argument types, skipping
    numba's per-call dispatch (about 5 us per call with the named bundles). ``varying``: the
    arguments whose types may change between calls (arrays from outside the core); the others
    must be the core's own arrays and bundles, whose types it fixes. Resolved once per key:
    each varying array's dtype, rank, layout and writeability."""
    key = (kernel, *map(_arg_key, varying))
    entry = _ENTRY_POINTS.get(key)
    if entry is None:
        result = kernel(*args)  # compiles or loads from the cache, and checks the types
        sig = tuple(numba.typeof(a) for a in args)
        _ENTRY_POINTS[key] = kernel.overloads[sig].entry_point
        return result
    return entry(*args)


# the env's own keyword arguments (the rest go to PlantConfig)
TASK_KWARGS = ("action_mode", "episode_duration_s", "initial_offset_m", "safety_box_m", "reward_weights")


def _is_number(value: Any) -> bool:
    return isinstance(value, (int, float, np.integer, np.floating)) and not isinstance(value, (bool, np.bool_))


@dataclass(frozen=True)
class TaskSettings:
    """The task's settings, validated.

    Attributes:
        action_mode: ``"attitude"`` or ``"actuator"``.
        episode_duration_s: truncation time, [0.1, 3600] s.
        initial_offset_m: the start's uniform position offset per axis, [0, 0.5] m.
        safety_box_m: the test section's half-widths (x, y, z), (0.05, 5] m each.
        reward_weights: weights of the reward's terms (piv, alive, position, throttle), >= 0.
    """

    action_mode: str = "attitude"
    episode_duration_s: float = 60.0
    initial_offset_m: float = 0.05
    safety_box_m: tuple[float, float, float] = (1.0, 1.2, 1.2)
    reward_weights: dict[str, float] = field(default_factory=lambda: dict(DEFAULT_REWARD_WEIGHTS))

    def __post_init__(self) -> None:
        if self.action_mode not in ACTION_MODES:
            raise ValueError(f"action_mode must be 'attitude' or 'actuator', got {self.action_mode!r}")
        d = self.episode_duration_s
        if not (_is_number(d) and 0.1 <= d <= 3600.0):
            raise ValueError(f"episode_duration_s must be in [0.1, 3600], got {d!r}")
        o = self.initial_offset_m
        if not (_is_number(o) and 0.0 <= o <= 0.5):
            raise ValueError(f"initial_offset_m must be in [0, 0.5], got {o!r}")
        try:
            given_box = tuple(self.safety_box_m)
            box = np.asarray(given_box, dtype=np.float64) if all(map(_is_number, given_box)) else np.zeros(0)
        except (TypeError, ValueError):
            box = np.zeros(0)
        if box.shape != (3,) or not np.all(np.isfinite(box)) or np.any(box <= 0.05) or np.any(box > 5.0):
            raise ValueError(f"safety_box_m must be three half-widths in (0.05, 5] m, got {self.safety_box_m!r}")
        weights = dict(DEFAULT_REWARD_WEIGHTS)
        given = self.reward_weights if self.reward_weights is not None else {}
        if not isinstance(given, dict):
            raise ValueError(f"reward_weights must be a dict of {sorted(weights)}, got {given!r}")
        for k, v in given.items():
            if k not in weights:
                raise ValueError(f"reward_weights keys must be among {sorted(weights)}, got {k!r}")
            if not (_is_number(v) and math.isfinite(v) and v >= 0.0):
                raise ValueError(f"reward_weights[{k!r}] must be finite and >= 0, got {v!r}")
            weights[k] = float(v)
        object.__setattr__(self, "episode_duration_s", float(d))
        object.__setattr__(self, "initial_offset_m", float(o))
        object.__setattr__(self, "safety_box_m", tuple(float(x) for x in box))
        object.__setattr__(self, "reward_weights", weights)


def split_kwargs(kwargs: dict[str, Any]) -> tuple[dict[str, Any], dict[str, Any]]:
    """(task kwargs, plant kwargs) of an env's keyword arguments; unknown names raise."""
    unknown = set(kwargs) - set(TASK_KWARGS) - set(PlantConfig.__dataclass_fields__)
    if unknown:
        raise ValueError(f"unknown arguments {sorted(unknown)}")
    task = {k: v for k, v in kwargs.items() if k in TASK_KWARGS}
    plant = {k: v for k, v in kwargs.items() if k not in TASK_KWARGS}
    return task, plant


def row_configs(num_rows: int, plant_kwargs: dict[str, Any], per_row: bool) -> list[PlantConfig]:
    """One :class:`PlantConfig` per row. With ``per_row``, each setting of
    :data:`~delfly_gym.plant.config.PER_VEHICLE_FIELDS` may be a sequence of ``num_rows``
    values (row i flies the i-th); equal rows share one configuration object."""
    columns: dict[str, list[Any]] = {}
    if per_row:
        for k in PER_VEHICLE_FIELDS:
            v = plant_kwargs.get(k)
            if isinstance(v, (list, tuple, np.ndarray)):
                values = list(np.asarray(v).tolist()) if isinstance(v, np.ndarray) else list(v)
                if len(values) != num_rows:
                    raise ValueError(f"{k} must be one value or a sequence of num_envs = {num_rows}, got {len(values)}")
                columns[k] = values
    shared = {k: v for k, v in plant_kwargs.items() if k not in columns}
    configs: dict[tuple, PlantConfig] = {}
    out = []
    for i in range(num_rows):
        own = {k: col[i] for k, col in columns.items()}
        key = tuple((k, id(v) if isinstance(v, AttitudeGains) else v) for k, v in own.items())
        cfg = configs.get(key)
        if cfg is None:
            try:
                cfg = PlantConfig(**shared, **own)
            except TypeError as exc:  # a wrong type for a dataclass field
                raise ValueError(str(exc)) from exc
            configs[key] = cfg
        out.append(cfg)
    return out


class PositionHoldCore:
    """The task of holding a DelFly at the set-point, for ``num_rows`` episodes at once.

    Args:
        num_rows: rows (episodes flown side by side), >= 1.
        per_row: whether the settings of
            :data:`~delfly_gym.plant.config.PER_VEHICLE_FIELDS` may be given per row
            (sequences of ``num_rows``; the vector env).
        **kwargs: the env's keyword arguments (:class:`TaskSettings`' fields and
            :class:`~delfly_gym.plant.config.PlantConfig`'s).

    Raises:
        ValueError: an unknown or invalid argument, naming it.
    """

    def __init__(self, num_rows: int = 1, per_row: bool = False, **kwargs: Any) -> None:
        if not (_is_number(num_rows) and int(num_rows) == num_rows and num_rows >= 1):
            raise ValueError(f"num_envs must be an integer >= 1, got {num_rows!r}")
        n = self.num_rows = int(num_rows)
        task_kwargs, plant_kwargs = split_kwargs(kwargs)
        self.settings = TaskSettings(**task_kwargs)
        self.configs = row_configs(n, plant_kwargs, per_row)
        self.config = self.configs[0]
        c = self.config
        self.action_map = ActionMap(self.settings.action_mode, math.degrees(c.servo.limit_rad))
        self.sim = TunnelSimulator(self.configs)
        s = self.settings
        window = max(1, int(round(PIV_WINDOW_S * c.control_rate_hz)))
        self.params = TaskParams(
            np.asarray(s.safety_box_m, dtype=np.float64),
            np.array([s.reward_weights[k] for k in REWARD_TERMS]),
            PIV_THRESHOLD_M,
            c.battery_params.critical_voltage_v,
            bool(c.battery),
            c.fixed_voltage_v,
            c.control_dt_s,
            s.episode_duration_s,
            s.action_mode == "attitude",
            c.drive.offset_hz,
        )
        self.task = TaskArrays(
            set_point=np.zeros((n, 3)),
            wind_speed_mps=np.array([cfg.wind_speed_mps for cfg in self.configs], dtype=np.float64),
            actions=np.zeros((n, 3)),
            prev_action=np.zeros((n, 3), dtype=np.float32),
            throttle_pct=np.zeros(n),
            trim_action=np.zeros((n, 3), dtype=np.float32),
            errors=np.zeros((n, window, 3)),
            n_steps=np.zeros(n, dtype=np.int64),
            obs=np.zeros((n, N_OBS), dtype=np.float32),
            reward=np.zeros(n),
            terms=np.zeros((n, len(REWARD_TERMS))),
            flags=np.zeros((n, 4), dtype=np.bool_),
            piv=np.zeros(n, dtype=np.bool_),
            terminated=np.zeros(n, dtype=np.bool_),
            truncated=np.zeros(n, dtype=np.bool_),
        )
        self.all_rows = np.arange(n, dtype=np.int64)
        # the simulator's arrays, the same for its life (pickling keeps the shared references);
        # the summary as it stands: the kernels that need it fresh go through ``plant``
        self._plant = PlantView(self.sim._summary, self.sim.state, self.sim.link)

    @property
    def plant(self) -> PlantView:
        """The simulator's arrays the task reads, the true-state summary brought up to date."""
        self.sim.summary()
        return self._plant

    # -- episodes ---------------------------------------------------------------------------------
    def reset_rows(
        self,
        rows: np.ndarray,
        rngs: Sequence[np.random.Generator],
        exact_trim: bool = False,
        set_point_m: np.ndarray | None = None,
    ) -> None:
        """Start new episodes in ``rows`` (int64), row ``rows[j]`` drawing from ``rngs[j]``:
        the plant in one compiled call, the task in another. ``set_point_m``: (3,) or
        (num_rows, 3), from this episode on."""
        if set_point_m is not None:
            self.task.set_point[rows] = set_point_m if set_point_m.shape == (3,) else set_point_m[rows]
        init = self.sim.reset_vehicles(
            rows, rngs, position_offset_m=self.settings.initial_offset_m, exact_trim=exact_trim
        )
        _call_typed(start_episodes, (rows, init), rows, init, self._plant, self.task, self.params)  # no summary needed

    def apply_actions(self, actions: np.ndarray) -> None:
        """Set every row's commands from ``actions`` (num_rows, 3) for the next :meth:`advance`.
        Raises ``ValueError`` on a non-finite action (then nothing is written)."""
        bad = _call_typed(apply_actions, (actions,), actions, self.sim.cmd, self.task, self.params.attitude_mode)
        if bad >= 0:
            raise ValueError(f"actions must be finite, got {actions[bad]} in row {bad}")

    def advance(
        self, held: np.ndarray = _NO_ROWS, hold: np.ndarray | None = None, out: StepOutput | None = None
    ) -> StepOutput:
        """One control period of every row with the commands set by :meth:`apply_actions`.

        ``held`` (int64 rows; ``hold`` the same as a bool mask): rows reset since the actions
        were applied, which ignore their action, stay where the reset put them and start afresh
        (Gymnasium's next-step auto-reset). ``out``: arrays to write the step's results into
        (from :func:`~delfly_gym.envs.kernels.new_step_output`; default fresh ones)."""
        self.sim.step(hold=hold if len(held) else None)
        if out is None:
            out = new_step_output(self.num_rows)
        _call_typed(finish_step, (held,), self._plant, held, self.task, self.params, out)  # the step left it fresh
        return out

    def step(self, actions: np.ndarray, out: StepOutput | None = None) -> StepOutput:
        """:meth:`apply_actions` then :meth:`advance`: one control period of every row."""
        self.apply_actions(actions)
        return self.advance(out=out)

    def info(self, rows: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
        """The info of ``rows`` (default all) as fresh arrays: (len(rows), N_INFO) floats
        (:data:`~delfly_gym.envs.layout.INFO`) and (len(rows), N_INFO_FLAGS) flags."""
        r = self.all_rows if rows is None else rows
        values = np.empty((len(r), N_INFO))
        flags = np.empty((len(r), N_INFO_FLAGS), dtype=np.bool_)
        _call_typed(fill_info, (r,), r, self.plant, self.task, self.params, values, flags)
        return values, flags

    def observe(self, rows: np.ndarray) -> None:
        """Recompute the observations of ``rows`` (after a set-point move)."""
        _call_typed(observe, (rows,), rows, self._plant, self.task, self.params)

    # -- settings in flight -----------------------------------------------------------------------
    def trim_actions(self, rows: np.ndarray) -> np.ndarray:
        """(len(rows), 3) float32: the actions that hold each row's present trim (trim pitch,
        zero heading, the trim flap frequency's throttle at the present battery voltage)."""
        sim = self.sim
        trims = [sim.trims[b] for b in rows.tolist()]
        c = self.config
        volt = sim.state[rows, S_VOLT] if c.battery else np.full(len(rows), c.fixed_voltage_v)
        out = np.empty((len(rows), 3), dtype=np.float32)
        trim_actions(
            np.array([t.pitch_rad for t in trims]),
            np.array([t.flap_hz for t in trims]),
            volt,
            sim.plant[rows, P["drive_gain_hz_per_pct_v"]],
            c.drive.offset_hz,
            self.params.attitude_mode,
            out,
        )
        return out
