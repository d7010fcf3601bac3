"""The task's layouts, each declared once: the observation, the info, the reward terms, the
termination flags, and the action map.

Every index, name, bound and unit used elsewhere (the env's spaces and docstring tables, the
compiled kernels, the cascade, the residual wrapper, the reward shaping) is derived from the
tables here. The kernels read the derived indices as compile-time constants; their cache is
keyed by the package's source (:mod:`delfly_gym.kernel_cache`), so editing a table here
recompiles them.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class Field:
    """One named field of a layout: ``columns`` consecutive entries.

    Attributes:
        name: the field's name (``layout.start(name)``, ``layout.slice(name)``).
        columns: the names of its entries (e.g. ``tracked_error_x_m``).
        unit: SI unit, or "-".
        frame: reference frame ("w" tunnel, "f" body, "w->f" Euler angles), or "".
        low, high: bounds of each entry (observations).
        doc: what it is.
    """

    name: str
    columns: tuple[str, ...]
    unit: str = "-"
    frame: str = ""
    low: float = -math.inf
    high: float = math.inf
    doc: str = ""

    @property
    def size(self) -> int:
        return len(self.columns)


class Layout:
    """A table of fields laid out consecutively in one vector."""

    def __init__(self, name: str, fields: Sequence[Field]) -> None:
        self.name = name
        self.fields = tuple(fields)
        self._start: dict[str, int] = {}
        k = 0
        for f in self.fields:
            if f.name in self._start:
                raise ValueError(f"{name}: field {f.name!r} declared twice")
            self._start[f.name] = k
            k += f.size
        self.size = k

    def start(self, name: str) -> int:
        """The first index of field ``name``."""
        return self._start[name]

    def slice(self, name: str) -> slice:
        """The indices of field ``name``."""
        i = self._start[name]
        return slice(i, i + self.field(name).size)

    def field(self, name: str) -> Field:
        return next(f for f in self.fields if f.name == name)

    @property
    def columns(self) -> tuple[str, ...]:
        """Every entry's name, in order."""
        return tuple(c for f in self.fields for c in f.columns)

    @property
    def low(self) -> np.ndarray:
        return np.array([f.low for f in self.fields for _ in f.columns], dtype=np.float32)

    @property
    def high(self) -> np.ndarray:
        return np.array([f.high for f in self.fields for _ in f.columns], dtype=np.float32)

    def markdown(self) -> str:
        """The layout as a markdown table (index, name, unit, frame, meaning)."""
        rows = ["| idx | field | unit | frame | meaning |", "|---|---|---|---|---|"]
        for f in self.fields:
            i = self._start[f.name]
            idx = str(i) if f.size == 1 else f"{i}-{i + f.size - 1}"
            rows.append(f"| {idx} | `{f.name}` | {f.unit} | {f.frame} | {f.doc} |")
        return "\n".join(rows)


_XYZ = ("x", "y", "z")

OBSERVATION = Layout(
    "observation",
    [
        Field(
            "tracked_error",
            tuple(f"tracked_error_{a}_m" for a in _XYZ),
            "m",
            "w",
            -5,
            5,
            "latest received tracking sample minus the set-point",
        ),
        Field("sample_age", ("sample_age_s",), "s", "", 0, 30, "age of that sample (capture to now)"),
        Field(
            "velocity_estimate",
            tuple(f"velocity_estimate_{a}_mps" for a in _XYZ),
            "m/s",
            "w",
            -20,
            20,
            "velocity estimate from the received samples (10 Hz low-pass)",
        ),
        Field(
            "ahrs_attitude",
            ("ahrs_roll_rad", "ahrs_pitch_rad", "ahrs_yaw_rad"),
            "rad",
            "w->f",
            -math.pi,
            math.pi,
            "AHRS roll, pitch, yaw estimate (3-2-1) of the fuselage",
        ),
        Field(
            "gyro", ("gyro_p_rad_s", "gyro_q_rad_s", "gyro_r_rad_s"), "rad/s", "f", -50, 50, "gyro rates of the board"
        ),
        Field("battery_voltage", ("battery_voltage_v",), "V", "", 0, 5, "battery voltage"),
        Field(
            "previous_action",
            ("previous_action_0", "previous_action_1", "previous_action_2"),
            "-",
            "",
            -1,
            1,
            "the action of the previous step (clipped)",
        ),
        Field("tunnel_speed", ("tunnel_speed_mps",), "m/s", "", 0, 6, "tunnel speed set-point V_W"),
    ],
)
N_OBS = OBSERVATION.size
OBS_LOW = OBSERVATION.low
OBS_HIGH = OBSERVATION.high
OBS_NAMES = OBSERVATION.columns
O_ERROR = OBSERVATION.start("tracked_error")
O_AGE = OBSERVATION.start("sample_age")
O_VELOCITY = OBSERVATION.start("velocity_estimate")
O_ATTITUDE = OBSERVATION.start("ahrs_attitude")
O_GYRO = OBSERVATION.start("gyro")
O_VOLTAGE = OBSERVATION.start("battery_voltage")
O_PREV_ACTION = OBSERVATION.start("previous_action")
O_TUNNEL_SPEED = OBSERVATION.start("tunnel_speed")

# the reward's terms, in the order of the kernels' ``terms`` columns
REWARD_TERMS = ("piv", "alive", "position", "throttle")
T_PIV, T_ALIVE, T_POSITION, T_THROTTLE = range(len(REWARD_TERMS))
DEFAULT_REWARD_WEIGHTS = {"piv": 1.0, "alive": 0.5, "position": 1.0, "throttle": 0.1}
# the termination flags, in the order of the kernels' ``flags`` columns (the info's keys)
END_FLAGS = ("out_of_bounds", "crashed", "battery_empty", "numerical_error")
F_OUT_OF_BOUNDS, F_CRASHED, F_BATTERY_EMPTY, F_NUMERICAL = range(len(END_FLAGS))

# the info: its float entries (one vector per row) and its flags
INFO = Layout(
    "info",
    [
        Field("position_error_m", tuple(f"position_error_{a}_m" for a in _XYZ), "m", "w", doc="true position error"),
        Field("velocity_mps", tuple(f"velocity_{a}_mps" for a in _XYZ), "m/s", "w", doc="true velocity"),
        Field("attitude_deg", ("roll_deg", "pitch_deg", "yaw_deg"), "deg", "w->f", doc="true roll, pitch, yaw"),
        Field("throttle_pct", ("throttle_pct",), "%", doc="throttle flown"),
        Field("flap_frequency_hz", ("flap_frequency_hz",), "Hz", doc="flap frequency"),
        Field("battery_voltage_v", ("battery_voltage_v",), "V", doc="true battery voltage"),
        Field("sim_time_s", ("sim_time_s",), "s", doc="time since reset"),
        Field("reward_terms", REWARD_TERMS, doc="the reward's terms (a dict in the info)"),
    ],
)
N_INFO = INFO.size
I_POS_ERR = INFO.start("position_error_m")
I_VEL = INFO.start("velocity_mps")
I_ATT_DEG = INFO.start("attitude_deg")
I_THROTTLE = INFO.start("throttle_pct")
I_FLAP_HZ = INFO.start("flap_frequency_hz")
I_VOLT = INFO.start("battery_voltage_v")
I_TIME = INFO.start("sim_time_s")
I_TERMS = INFO.start("reward_terms")
INFO_FLAGS = ("piv_ready", *END_FLAGS)
N_INFO_FLAGS = len(INFO_FLAGS)
IB_PIV = 0
IB_END = 1  # the END_FLAGS follow


INFO_KEYS = tuple(f.name for f in INFO.fields) + INFO_FLAGS
# how the info is read off its arrays, worked out once: vector fields, scalar fields, the terms
_VECTOR_FIELDS = tuple((f.name, INFO.slice(f.name)) for f in INFO.fields if f.size > 1 and f.name != "reward_terms")
_SCALAR_FIELDS = tuple((f.name, INFO.start(f.name)) for f in INFO.fields if f.size == 1)
_TERM_COLUMNS = tuple((t, I_TERMS + i) for i, t in enumerate(REWARD_TERMS))
_FLAG_COLUMNS = tuple(enumerate(INFO_FLAGS))
assert (*(n for n, _ in _VECTOR_FIELDS + _SCALAR_FIELDS), "reward_terms", *INFO_FLAGS) == INFO_KEYS


def info_dict(values: np.ndarray, flags: np.ndarray) -> dict:
    """The info of a batch as views of the (B, N_INFO) float array and the (B, N_INFO_FLAGS)
    bool array, in :data:`INFO_KEYS` order: each field under its name ((B, 3) or (B,)),
    ``reward_terms`` a dict of the terms."""
    info: dict = {name: values[:, s] for name, s in _VECTOR_FIELDS}
    for name, i in _SCALAR_FIELDS:
        info[name] = values[:, i]
    info["reward_terms"] = {t: values[:, i] for t, i in _TERM_COLUMNS}
    for i, k in _FLAG_COLUMNS:
        info[k] = flags[:, i]
    return info


def info_of_row(values: np.ndarray, flags: np.ndarray) -> dict:
    """One row's info (``values`` (N_INFO,), ``flags`` (N_INFO_FLAGS,)) with Python scalars
    and array copies: what the single env returns (the vector info's row, built directly)."""
    v = values.tolist()
    info: dict = {name: values[s].copy() for name, s in _VECTOR_FIELDS}
    for name, i in _SCALAR_FIELDS:
        info[name] = v[i]
    info["reward_terms"] = {t: v[i] for t, i in _TERM_COLUMNS}
    for k, f in zip(INFO_FLAGS, flags.tolist(), strict=True):
        info[k] = f
    return info  # in INFO_KEYS order (checked above)


# -- the action map ---------------------------------------------------------------------------
ACTION_MODES = ("attitude", "actuator")
PITCH_CENTER_DEG = 45.0
PITCH_HALF_RANGE_DEG = 45.0
HEADING_HALF_RANGE_DEG = 45.0
THROTTLE_CENTER_PCT = 50.0
THROTTLE_HALF_RANGE_PCT = 50.0
A_PITCH, A_HEADING, A_THROTTLE = range(3)  # attitude mode; actuator mode: elevator, rudder, throttle


@dataclass(frozen=True)
class ActionMap:
    """Actions in [-1, 1]^3 to physical commands and back: ``command = offset + scale * a``.

    ======  ==============================  ==============================
    idx     ``"attitude"`` (default)        ``"actuator"``
    ======  ==============================  ==============================
    0       pitch 45 + 45 a deg (0..90)     elevator a x servo limit deg
    1       heading 45 a deg (-45..45)      rudder a x servo limit deg
    2       throttle 50 + 50 a % (0..100)   throttle 50 + 50 a % (0..100)
    ======  ==============================  ==============================

    Attributes:
        mode: ``"attitude"`` (set-points of the on-board attitude loop) or ``"actuator"``.
        servo_limit_deg: the servos' deflection limit (actuator mode's scale).
    """

    mode: str = "attitude"
    servo_limit_deg: float = 30.0

    def __post_init__(self) -> None:
        if self.mode not in ACTION_MODES:
            raise ValueError(f"action_mode must be 'attitude' or 'actuator', got {self.mode!r}")

    @property
    def names(self) -> tuple[str, str, str]:
        """The commands' names (with their units)."""
        if self.mode == "attitude":
            return ("pitch_deg", "heading_deg", "throttle_pct")
        return ("elevator_deg", "rudder_deg", "throttle_pct")

    @property
    def offset(self) -> np.ndarray:
        """(3,) the command at a = 0."""
        if self.mode == "attitude":
            return np.array([PITCH_CENTER_DEG, 0.0, THROTTLE_CENTER_PCT])
        return np.array([0.0, 0.0, THROTTLE_CENTER_PCT])

    @property
    def scale(self) -> np.ndarray:
        """(3,) the command per unit of action."""
        if self.mode == "attitude":
            return np.array([PITCH_HALF_RANGE_DEG, HEADING_HALF_RANGE_DEG, THROTTLE_HALF_RANGE_PCT])
        return np.array([self.servo_limit_deg, self.servo_limit_deg, THROTTLE_HALF_RANGE_PCT])

    def to_action(self, **command: float) -> np.ndarray:
        """The action (float32, clipped to [-1, 1]) for a command in physical units: exactly
        the names of :attr:`names`."""
        names = self.names
        if set(command) != set(names):
            raise ValueError(f"command_to_action takes exactly {names} in {self.mode!r} mode, got {sorted(command)}")
        offset, scale = self.offset, self.scale
        out = []
        for i, k in enumerate(names):
            v = command[k]
            if not (isinstance(v, (int, float, np.integer, np.floating)) and math.isfinite(v)):
                raise ValueError(f"{k} must be a finite number, got {v!r}")
            a = (float(v) - offset[i]) / scale[i]
            out.append(min(max(a, -1.0), 1.0))
        return np.array(out, dtype=np.float32)

    def to_command(self, action: np.ndarray) -> dict[str, float]:
        """The physical command an action stands for (clipped to [-1, 1] first)."""
        a = np.clip(np.asarray(action, dtype=np.float64).reshape(3), -1.0, 1.0)
        c = self.offset + self.scale * a
        return {k: float(c[i]) for i, k in enumerate(self.names)}

    def throttle_pct(self, action: np.ndarray) -> np.ndarray:
        """The throttle (%) of actions (..., 3)."""
        return THROTTLE_CENTER_PCT + THROTTLE_HALF_RANGE_PCT * np.asarray(action, dtype=np.float64)[..., A_THROTTLE]
