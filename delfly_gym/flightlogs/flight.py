"""A flight as a set of time series in SI units and the tunnel frame.

Frame (the paper's and the logs'): the tunnel frame is local NED from the OptiTrack, **x upstream**
(into the wind), **y to the right facing upstream**, **z down**. Times are seconds since the log
started (``t_s``). Angles are radians, positions metres, speeds m/s.

Every quantity is its own :class:`Series` at the rate the vehicle logged it (DELFLY_STATE 4 Hz,
TUNE_HOVER 10 Hz, SPEEDCTRL / NAV_STATUS 2 Hz, ROTORCRAFT_STATUS every 1.5 s, ENERGY every 3 s); the
statistics align them by zero-order hold. A :class:`Flight` is built by :func:`read_flight` from a
log, or directly from arrays (a simulated flight; see :mod:`delfly_gym.flightlogs.sampling`).

Attitude: the vehicle estimates Euler angles (ZYX: roll, pitch, yaw) of the *Paparazzi body frame*,
which is the fuselage frame pitched down by the ``pitch_offset`` setting. The fuselage attitude is
``C_fus = R_y(pitch_offset) C_pprz`` (DCMs world -> body); :func:`fuselage_from_pprz` and
:func:`pprz_from_fuselage` convert. At 50-70 deg of fuselage pitch the fuselage roll angle mixes
roll and yaw; the tilt of the wing (body y) axis, ``asin(sin(phi) cos(theta))``, is the same in both
frames (:func:`wing_axis_tilt`).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from .paparazzi import LogConfig, LogData, LogFormatError, MessageTable, read_data, read_log

__all__ = [
    "AP_MODE_NAV",
    "INTEGRATOR_CLAMP",
    "INTEGRATOR_SCALE",
    "MAX_PPRZ",
    "SPEEDCTRL_ADAPT",
    "SPEEDCTRL_CONTROL",
    "BlockChange",
    "Flight",
    "Series",
    "SettingChange",
    "dcm_from_euler",
    "euler_from_dcm",
    "fuselage_from_pprz",
    "pprz_from_fuselage",
    "read_flight",
    "wing_axis_tilt",
]

#: ``ROTORCRAFT_STATUS.ap_mode`` of the NAV (autonomous, flight plan) mode.
AP_MODE_NAV = 13
#: ``DELFLY_SPEEDCTRL.mode`` values: OFF 0, ENTER 1, CONTROL 2, ADAPT 3.
SPEEDCTRL_CONTROL = 2
SPEEDCTRL_ADAPT = 3
#: Full-scale command (``stabilization_cmd[THRUST]`` = 9600 is 100 % throttle).
MAX_PPRZ = 9600.0

_POS_SCALE_M = 2.0**-13  # DelFly messages: int32 * 2^-13 m
_SPEED_SCALE_MPS = 2.0**-19  # int32 * 2^-19 m/s
_ANGLE_SCALE_RAD = 2.0**-12  # int32 * 2^-12 rad
_STD_POS_SCALE_M = 2.0**-8  # standard messages (ROTORCRAFT_FP, WP_MOVED_ENU): int32 * 2^-8 m
#: The attitude loop's integrators (STAB_ATTITUDE_INT ``sum_err_*``) count in the firmware's
#: quaternion fixed point (``INT32_QUAT_FRAC`` 15): 2^15 is one unit of the plant's integrator,
#: whose clamp (:attr:`~delfly_gym.plant.attitude.AttitudeGains.integrator_limit`, 3.05) is the
#: firmware's ``INTEGRATOR_BOUND`` of 100000.
INTEGRATOR_SCALE = 2.0**-15
#: The firmware's integrator clamp (``INTEGRATOR_BOUND`` 100000) in that unit.
INTEGRATOR_CLAMP = 100000 * INTEGRATOR_SCALE

_WIND_SETTING_VAR = "delfly_state.h.speed_wind"
_PITCH_OFFSET_SETTING_VAR = "speed_control.pitch_offset"


@dataclass(frozen=True, eq=False)
class Series:
    """Samples of one quantity: ``t_s`` (N,) increasing, ``values`` (N,) or (N, k)."""

    t_s: np.ndarray
    values: np.ndarray

    def __post_init__(self) -> None:
        t = np.asarray(self.t_s, dtype=np.float64).reshape(-1)
        v = np.asarray(self.values)
        if v.shape[:1] != t.shape:
            raise ValueError(f"Series: {len(t)} times but values of shape {v.shape}")
        object.__setattr__(self, "t_s", t)
        object.__setattr__(self, "values", v)

    def __len__(self) -> int:
        return len(self.t_s)

    def hold(self, t_s: np.ndarray | float) -> np.ndarray:
        """Zero-order hold: the value of the last sample at or before each time in ``t_s`` (the
        first sample for times before it)."""
        if len(self) == 0:
            raise ValueError("Series.hold: no samples")
        t = np.asarray(t_s, dtype=np.float64)
        i = np.searchsorted(self.t_s, t, side="right") - 1
        return self.values[np.clip(i, 0, len(self) - 1)]

    def between(self, t0_s: float, t1_s: float) -> Series:
        """The samples with ``t0_s <= t <= t1_s``."""
        m = (self.t_s >= t0_s) & (self.t_s <= t1_s)
        return Series(self.t_s[m], self.values[m])


@dataclass(frozen=True)
class SettingChange:
    """A setting uplinked in flight (``SETTING`` message): time, on-board index, variable, value
    (in the setting's own unit, as typed in the ground station)."""

    t_s: float
    index: int
    var: str
    value: float


@dataclass(frozen=True)
class BlockChange:
    """A flight-plan block requested from the ground (``BLOCK`` message): time, number, name."""

    t_s: float
    block: int
    name: str


@dataclass(frozen=True, eq=False)
class Flight:
    """One flight, every quantity at its logged rate, SI units, tunnel frame (x upstream, y right
    facing upstream, z down; times in s since the log start).

    Required (a simulated flight gives at least these):

    * ``position_m``: tracked position (N, 3) [m], DELFLY_STATE ``pos_*`` at 4 Hz.
    * ``setpoint_m``: position set-point (M, 3) [m], DELFLY_GUIDANCE ``sp_*`` at 4 Hz, or in flights
      that do not log it at that rate ROTORCRAFT_FP ``carrot_*`` at 2 Hz (ENU -> NED).
    * ``euler_fus_rad``: fuselage Euler angles (roll, pitch, yaw) (K, 3) [rad], TUNE_HOVER
      ``body_*`` at 10 Hz converted with ``C_fus = R_y(pitch_offset) C_pprz``.
    * ``throttle_pct``: throttle command [%] (out of 9600), TUNE_HOVER ``cmd_thrust`` at 10 Hz.
    * ``flap_freq_hz``: measured flapping frequency [Hz], DELFLY_STATE at 4 Hz.
    * ``battery_v``: battery voltage [V], ENERGY every 3 s, 0.1 V steps.
    * ``ap_mode``: autopilot mode (13 = NAV), ROTORCRAFT_STATUS every 1.5 s.
    * ``in_flight``: 1 in flight, 0 on ground, ROTORCRAFT_STATUS every 1.5 s.

    Optional (``None`` where not logged / not simulated):

    * ``velocity_mps``: velocity (N, 3) [m/s], DELFLY_STATE ``vel_*`` at 4 Hz.
    * ``euler_pprz_rad``: on-board Euler angles of the Paparazzi body frame (K, 3) [rad], as logged;
      when ``None`` they are derived from ``euler_fus_rad`` and ``pitch_offset_rad``.
    * ``heading_ahrs_rad``: on-board heading [rad], DELFLY_STATE ``heading`` at 4 Hz.
    * ``heading_optitrack_rad``: OptiTrack heading [rad] in (-pi, pi], GPS ``course`` at 4 Hz.
    * ``cmd_pitch_rad``: speed-control fuselage pitch command [rad], DELFLY_SPEEDCTRL at 2 Hz.
    * ``elevator_command`` / ``rudder_command``: the attitude loop's elevator and rudder
      commands as fractions of full deflection in [-1, 1], TUNE_HOVER ``cmd_pitch`` / ``cmd_yaw``
      over 9600 at 10 Hz (before the servos' trims: the airframe sets the servo neutrals).
    * ``attitude_integrators``: the attitude loop's integrators (roll, pitch, yaw of the Paparazzi
      body frame) (J, 3) in the plant's integrator unit (:data:`INTEGRATOR_SCALE`; the clamp is
      +-3.05), STAB_ATTITUDE_INT ``sum_err_*`` at 2 Hz. The roll integrator drives nothing (the
      DelFly has no roll actuator; the firmware's roll set-point is 0) and a simulated flight has
      none (NaN).
    * ``speedctrl_cmd_throttle_pct`` / ``speedctrl_cmd_flapfreq_hz``: speed-control commands, 2 Hz.
    * ``speedctrl_mode``: speed-control mode (1 ENTER, 2 CONTROL, 3 ADAPT), 2 Hz. Not logged in
      two step flights: then control is taken to start with NAV.
    * ``motors_on``: 1 motors on, ROTORCRAFT_STATUS every 1.5 s.
    * ``block``: current flight-plan block number, NAV_STATUS at 2 Hz.

    Scalars and events:

    * ``pitch_offset_rad``: the pitch offset in force when NAV starts [rad].
    * ``wind_speed_mps``: the tunnel-speed setting [m/s] (last uplinked value; ``None`` if never).
    * ``gains``: the airframe defines at take-off, ``{"SECTION.NAME": "value"}``.
    * ``settings_changes``: every in-flight ``SETTING`` uplink, in time order.
    * ``block_changes``: every ``BLOCK`` uplink, in time order.
    * ``block_names``: flight-plan block number -> name.
    """

    name: str
    position_m: Series
    setpoint_m: Series
    euler_fus_rad: Series
    throttle_pct: Series
    flap_freq_hz: Series
    battery_v: Series
    ap_mode: Series
    in_flight: Series
    pitch_offset_rad: float
    wind_speed_mps: float | None = None
    velocity_mps: Series | None = None
    euler_pprz_rad: Series | None = None
    heading_ahrs_rad: Series | None = None
    heading_optitrack_rad: Series | None = None
    cmd_pitch_rad: Series | None = None
    elevator_command: Series | None = None
    rudder_command: Series | None = None
    attitude_integrators: Series | None = None
    speedctrl_cmd_throttle_pct: Series | None = None
    speedctrl_cmd_flapfreq_hz: Series | None = None
    speedctrl_mode: Series | None = None
    motors_on: Series | None = None
    block: Series | None = None
    gains: dict[str, str] = field(default_factory=dict)
    settings_changes: tuple[SettingChange, ...] = ()
    block_changes: tuple[BlockChange, ...] = ()
    block_names: dict[int, str] = field(default_factory=dict)
    date_utc_start_s: float | None = None
    setpoint_source: str = "simulated"

    @property
    def attitude_pprz_rad(self) -> Series:
        """Paparazzi-frame Euler angles: as logged, or derived from the fuselage angles."""
        if self.euler_pprz_rad is not None:
            return self.euler_pprz_rad
        e = pprz_from_fuselage(self.euler_fus_rad.values, self.pitch_offset_rad)
        return Series(self.euler_fus_rad.t_s, e)

    @property
    def wing_axis_tilt_rad(self) -> Series:
        """Tilt of the wing (body y) axis above the horizontal [rad], at the attitude rate."""
        return Series(self.euler_fus_rad.t_s, wing_axis_tilt(self.attitude_pprz_rad.values))

    @property
    def wind_speed_uplinks(self) -> tuple[tuple[float, float], ...]:
        """Every uplink of the tunnel-speed setting in time order: ``(t_s, m/s)`` (``wind_speed_mps``
        is the last one's value)."""
        return tuple((c.t_s, c.value) for c in self.settings_changes if _WIND_SETTING_VAR in c.var)

    @property
    def setpoint_schedule(self) -> tuple[tuple[float, tuple[float, float, float]], ...]:
        """``(t_s, (x, y, z))`` for the first set-point sample and every change [s, m]."""
        sp = self.setpoint_m
        if len(sp) == 0:
            return ()
        v = np.asarray(sp.values, dtype=np.float64)
        idx = np.r_[0, np.nonzero(np.any(np.diff(v, axis=0) != 0, axis=1))[0] + 1]
        return tuple((float(sp.t_s[i]), (float(v[i, 0]), float(v[i, 1]), float(v[i, 2]))) for i in idx)


# --------------------------------------------------------------------------------------------
# attitude conversions
# --------------------------------------------------------------------------------------------


def dcm_from_euler(euler_rad: np.ndarray) -> np.ndarray:
    """DCMs world -> body (..., 3, 3) of ZYX Euler angles (..., 3) (roll, pitch, yaw)."""
    e = np.asarray(euler_rad, dtype=np.float64)
    cp, sp = np.cos(e[..., 0]), np.sin(e[..., 0])
    ct, st = np.cos(e[..., 1]), np.sin(e[..., 1])
    cs, ss = np.cos(e[..., 2]), np.sin(e[..., 2])
    c = np.empty((*e.shape[:-1], 3, 3))
    c[..., 0, 0] = ct * cs
    c[..., 0, 1] = ct * ss
    c[..., 0, 2] = -st
    c[..., 1, 0] = sp * st * cs - cp * ss
    c[..., 1, 1] = sp * st * ss + cp * cs
    c[..., 1, 2] = sp * ct
    c[..., 2, 0] = cp * st * cs + sp * ss
    c[..., 2, 1] = cp * st * ss - sp * cs
    c[..., 2, 2] = cp * ct
    return c


def euler_from_dcm(c: np.ndarray) -> np.ndarray:
    """ZYX Euler angles (..., 3) of DCMs world -> body (..., 3, 3)."""
    phi = np.arctan2(c[..., 1, 2], c[..., 2, 2])
    theta = -np.arcsin(np.clip(c[..., 0, 2], -1.0, 1.0))
    psi = np.arctan2(c[..., 0, 1], c[..., 0, 0])
    return np.stack([phi, theta, psi], axis=-1)


def _r_y(angle_rad: np.ndarray | float) -> np.ndarray:
    a = np.asarray(angle_rad, dtype=np.float64)
    r = np.zeros((*a.shape, 3, 3))
    r[..., 0, 0] = np.cos(a)
    r[..., 0, 2] = -np.sin(a)
    r[..., 1, 1] = 1.0
    r[..., 2, 0] = np.sin(a)
    r[..., 2, 2] = np.cos(a)
    return r


def fuselage_from_pprz(euler_pprz_rad: np.ndarray, pitch_offset_rad: np.ndarray | float) -> np.ndarray:
    """Fuselage Euler angles from Paparazzi-frame ones: ``C_fus = R_y(offset) C_pprz``. The offset
    may be a scalar or one value per sample."""
    c = dcm_from_euler(euler_pprz_rad)
    r = _r_y(pitch_offset_rad)
    return euler_from_dcm(r @ c)


def pprz_from_fuselage(euler_fus_rad: np.ndarray, pitch_offset_rad: np.ndarray | float) -> np.ndarray:
    """Inverse of :func:`fuselage_from_pprz`: ``C_pprz = R_y(-offset) C_fus``."""
    return fuselage_from_pprz(euler_fus_rad, -np.asarray(pitch_offset_rad, dtype=np.float64))


def wing_axis_tilt(euler_rad: np.ndarray) -> np.ndarray:
    """Tilt of the body y (wing) axis above the horizontal, ``asin(sin(phi) cos(theta))`` [rad];
    invariant under the pitch offset, so Paparazzi-frame or fuselage angles give the same."""
    e = np.asarray(euler_rad, dtype=np.float64)
    return np.arcsin(np.clip(np.sin(e[..., 0]) * np.cos(e[..., 1]), -1.0, 1.0))


# --------------------------------------------------------------------------------------------
# reading a log
# --------------------------------------------------------------------------------------------


def _data_path(log_path: Path, config: LogConfig) -> Path:
    stem = log_path.name
    for suffix in (".gz", ".log"):
        if stem.endswith(suffix):
            stem = stem[: -len(suffix)]
    candidates = [log_path.with_name(stem + ".data"), log_path.with_name(stem + ".data.gz")]
    if config.data_file:
        candidates += [log_path.with_name(config.data_file), log_path.with_name(config.data_file + ".gz")]
    for c in candidates:
        if c.exists():
            return c
    raise LogFormatError(log_path, f"no .data file beside it (looked for {', '.join(c.name for c in candidates)})")


def _series(m: MessageTable | None, values: np.ndarray | None = None) -> Series | None:
    if m is None or len(m) == 0:
        return None
    return Series(m.t_s, values)


def _require(data: LogData, name: str) -> MessageTable:
    m = data.get(name)
    if m is None or len(m) == 0:
        raise LogFormatError(data.path, f"no {name} messages: not a DelFly position-hold flight log")
    return m


def _xyz(m: MessageTable, prefix: str, scale: float, axes: tuple[str, ...] = ("x", "y", "z")) -> np.ndarray:
    return np.column_stack([m[prefix + a] for a in axes]) * scale


def read_flight(log_path: str | Path) -> Flight:
    """Read a flight from its ``.log`` (or ``.log.gz``) and the ``.data`` (or ``.data.gz``)
    beside it. Raises :class:`~delfly_gym.flightlogs.paparazzi.LogFormatError` for unreadable or
    incomplete logs."""
    log_path = Path(log_path)
    config = read_log(log_path)
    data = read_data(_data_path(log_path, config), config)
    ac = config.aircraft.get(data.ac_id)
    if ac is None:
        raise LogFormatError(log_path, f"aircraft {data.ac_id} of the .data is not in the configuration")

    state = _require(data, "DELFLY_STATE")
    hover = _require(data, "ROTORCRAFT_TUNE_HOVER")
    status = _require(data, "ROTORCRAFT_STATUS")
    energy = _require(data, "ENERGY")

    # in-flight settings changes (SETTING uplinks), block uplinks
    changes: list[SettingChange] = []
    if (sm := data.get("SETTING")) is not None:
        for t, idx, val in zip(sm.t_s, sm["index"], sm["value"], strict=True):
            s = ac.setting_at_index(int(idx))
            changes.append(SettingChange(float(t), int(idx), s.var if s else f"<index {int(idx)}>", float(val)))
    blocks: list[BlockChange] = []
    if (bm := data.get("BLOCK")) is not None:
        for t, b in zip(bm.t_s, bm["block_id"], strict=True):
            blocks.append(BlockChange(float(t), int(b), ac.block_name(int(b)) or ""))

    # pitch offset: airframe define at take-off, then uplinks; per attitude sample
    offset_deg0 = float(ac.defines.get("DELFLY_CONTROL.PITCH_OFFSET", "0"))
    off_t = [-np.inf] + [c.t_s for c in changes if _PITCH_OFFSET_SETTING_VAR in c.var]
    off_v = [offset_deg0] + [c.value for c in changes if _PITCH_OFFSET_SETTING_VAR in c.var]
    offsets = Series(np.array(off_t), np.radians(np.array(off_v)))
    wind = [c.value for c in changes if _WIND_SETTING_VAR in c.var]

    euler_pprz = np.column_stack([hover["body_phi"], hover["body_theta"], hover["body_psi"]]) * _ANGLE_SCALE_RAD
    euler_fus = fuselage_from_pprz(euler_pprz, offsets.hold(hover.t_s))

    # set-point: DELFLY_GUIDANCE where it is logged at the position rate, else the nav carrot
    guid = data.get("DELFLY_GUIDANCE")
    if guid is not None and len(guid) >= len(state) // 2:
        setpoint = Series(guid.t_s, _xyz(guid, "sp_", _POS_SCALE_M))
        sp_source = "DELFLY_GUIDANCE.sp_*"
    else:
        fp = _require(data, "ROTORCRAFT_FP")
        ned = np.column_stack([fp["carrot_north"], fp["carrot_east"], -fp["carrot_up"]]) * _STD_POS_SCALE_M
        setpoint = Series(fp.t_s, ned)
        sp_source = "ROTORCRAFT_FP.carrot (ENU->NED)"

    ap_mode = Series(status.t_s, status["ap_mode"].astype(np.int64))
    in_flight = Series(status.t_s, status["ap_in_flight"].astype(np.int64))
    nav_t = ap_mode.t_s[(ap_mode.values == AP_MODE_NAV) & (in_flight.values == 1)]
    pitch_offset = float(offsets.hold(nav_t[0] if len(nav_t) else state.t_s[-1]))

    speed = data.get("DELFLY_SPEEDCTRL")
    stab = data.get("STAB_ATTITUDE_INT")
    gps = data.get("GPS")
    nav = data.get("ROTORCRAFT_NAV_STATUS")
    return Flight(
        name=log_path.name.split(".")[0],
        position_m=Series(state.t_s, _xyz(state, "pos_", _POS_SCALE_M)),
        setpoint_m=setpoint,
        euler_fus_rad=Series(hover.t_s, euler_fus),
        throttle_pct=Series(hover.t_s, hover["cmd_thrust"] / MAX_PPRZ * 100.0),
        flap_freq_hz=Series(state.t_s, state["flap_freq"]),
        battery_v=Series(energy.t_s, energy["bat"]),
        ap_mode=ap_mode,
        in_flight=in_flight,
        pitch_offset_rad=pitch_offset,
        wind_speed_mps=wind[-1] if wind else None,
        velocity_mps=Series(state.t_s, _xyz(state, "vel_", _SPEED_SCALE_MPS)),
        euler_pprz_rad=Series(hover.t_s, euler_pprz),
        heading_ahrs_rad=Series(state.t_s, state["heading"] * _ANGLE_SCALE_RAD),
        heading_optitrack_rad=_series(gps, None if gps is None else _wrap(np.radians(gps["course"] / 10.0))),
        cmd_pitch_rad=_series(speed, None if speed is None else speed["cmd_pitch"] * _ANGLE_SCALE_RAD),
        elevator_command=Series(hover.t_s, hover["cmd_pitch"] / MAX_PPRZ),
        rudder_command=Series(hover.t_s, hover["cmd_yaw"] / MAX_PPRZ),
        attitude_integrators=_series(
            stab, None if stab is None else _xyz(stab, "sum_err_", INTEGRATOR_SCALE, ("phi", "theta", "psi"))
        ),
        speedctrl_cmd_throttle_pct=_series(speed, None if speed is None else speed["cmd_throttle"] / MAX_PPRZ * 100),
        speedctrl_cmd_flapfreq_hz=_series(speed, None if speed is None else speed["cmd_flapfreq"]),
        speedctrl_mode=_series(speed, None if speed is None else speed["mode"].astype(np.int64)),
        motors_on=Series(status.t_s, status["ap_motors_on"].astype(np.int64)),
        block=_series(nav, None if nav is None else nav["cur_block"].astype(np.int64)),
        gains=dict(ac.defines),
        settings_changes=tuple(changes),
        block_changes=tuple(blocks),
        block_names={b.no: b.name for b in ac.blocks},
        date_utc_start_s=config.time_of_day_s,
        setpoint_source=sp_source,
    )


def _wrap(a: np.ndarray) -> np.ndarray:
    return (np.asarray(a) + np.pi) % (2 * np.pi) - np.pi
