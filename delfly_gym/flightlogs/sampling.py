"""Turn a dense simulated trace into a :class:`~delfly_gym.flightlogs.flight.Flight` sampled the way
the real vehicle's telemetry sampled it, so that simulated and logged flights go through the same
statistics (:func:`delfly_gym.flightlogs.statistics.summarize`).

The telemetry of the July 2016 flights (:class:`LogRates` defaults): position, velocity, set-point,
flap frequency and headings at 4 Hz (DELFLY_STATE / DELFLY_GUIDANCE / GPS), attitude and throttle at
10 Hz (ROTORCRAFT_TUNE_HOVER: also the elevator and rudder commands), speed-control mode and
commands at 2 Hz, the attitude loop's integrators at 2 Hz (STAB_ATTITUDE_INT), flight-plan block
at 2 Hz (NAV_STATUS), autopilot mode and in-flight flag every 1.5 s (ROTORCRAFT_STATUS), battery every 3 s
in 0.1 V steps, truncated as the firmware truncates (ENERGY). Each stream is a zero-order sample
of the dense trace: the value of the last dense sample at or before ``t0 + k / rate``. The logged
streams also jitter by ~10 ms and are a few tens of ms out of phase; the samples here are exact.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .flight import AP_MODE_NAV, Flight, Series

__all__ = ["DenseTrace", "LogRates", "sample_like_log"]


@dataclass(frozen=True, eq=False)
class DenseTrace:
    """A simulated flight on a dense time grid (any step, increasing ``t_s``), SI units, tunnel
    frame (x upstream, y right facing upstream, z down).

    * ``t_s`` (T,) [s]; ``position_m``, ``setpoint_m`` (T, 3) [m];
    * ``euler_fus_rad`` (T, 3): fuselage roll, pitch, yaw [rad] (ZYX);
    * ``throttle_pct`` (T,) [%]; ``flap_freq_hz`` (T,) [Hz]; ``battery_v`` (T,) [V];
    * optional flags (default: NAV and in flight throughout, speed control and block not
      modelled): ``ap_mode`` (T,) int (13 = NAV), ``in_flight`` (T,) 0/1, ``speedctrl_mode`` (T,)
      int (1 ENTER, 2 CONTROL, 3 ADAPT), ``block`` (T,) flight-plan block number;
    * optional signals: ``velocity_mps`` (T, 3) [m/s], ``cmd_pitch_rad`` (T,) [rad],
      ``heading_optitrack_rad`` (T,) [rad], ``heading_ahrs_rad`` (T,) [rad] (the on-board
      heading, of the Paparazzi body frame), ``elevator_command`` / ``rudder_command`` (T,) (the
      attitude loop's commands, fractions of full deflection), ``attitude_integrators`` (T, 3)
      (its roll, pitch and yaw integrators in the plant's unit; NaN where not modelled: the
      plant has no roll integrator).
    """

    t_s: np.ndarray
    position_m: np.ndarray
    setpoint_m: np.ndarray
    euler_fus_rad: np.ndarray
    throttle_pct: np.ndarray
    flap_freq_hz: np.ndarray
    battery_v: np.ndarray
    ap_mode: np.ndarray | None = None
    in_flight: np.ndarray | None = None
    speedctrl_mode: np.ndarray | None = None
    block: np.ndarray | None = None
    velocity_mps: np.ndarray | None = None
    cmd_pitch_rad: np.ndarray | None = None
    heading_optitrack_rad: np.ndarray | None = None
    heading_ahrs_rad: np.ndarray | None = None
    elevator_command: np.ndarray | None = None
    rudder_command: np.ndarray | None = None
    attitude_integrators: np.ndarray | None = None


@dataclass(frozen=True)
class LogRates:
    """Sampling of each telemetry stream (defaults: the July 2016 logs)."""

    position_hz: float = 4.0
    attitude_hz: float = 10.0
    speedctrl_hz: float = 2.0
    nav_status_hz: float = 2.0
    status_period_s: float = 1.5
    battery_period_s: float = 3.0
    battery_resolution_v: float = 0.1
    integrators_hz: float = 2.0


def _times(t: np.ndarray, period_s: float) -> np.ndarray:
    n = int(np.floor((t[-1] - t[0]) / period_s + 1e-9)) + 1
    return t[0] + period_s * np.arange(n)


def _sample(t: np.ndarray, v: np.ndarray, ts: np.ndarray) -> np.ndarray:
    i = np.searchsorted(t, ts + 1e-9, side="right") - 1
    return np.asarray(v)[np.clip(i, 0, len(t) - 1)]


def sample_like_log(
    trace: DenseTrace,
    *,
    pitch_offset_rad: float,
    name: str = "simulated",
    wind_speed_mps: float | None = None,
    rates: LogRates = LogRates(),
    gains: dict[str, str] | None = None,
    block_names: dict[int, str] | None = None,
) -> Flight:
    """Sample ``trace`` at the log's rates into a :class:`Flight` (see the module docstring).

    ``pitch_offset_rad`` is the Paparazzi-frame pitch offset of the simulated vehicle (the
    Paparazzi-frame angles are derived from the fuselage ones with it)."""
    t = np.asarray(trace.t_s, dtype=np.float64)
    if t.ndim != 1 or len(t) < 2 or np.any(np.diff(t) <= 0):
        raise ValueError("trace.t_s must be an increasing 1-D array of at least 2 times")
    n = len(t)
    t_pos = _times(t, 1.0 / rates.position_hz)
    t_att = _times(t, 1.0 / rates.attitude_hz)
    t_sc = _times(t, 1.0 / rates.speedctrl_hz)
    t_int = _times(t, 1.0 / rates.integrators_hz)
    t_nav = _times(t, 1.0 / rates.nav_status_hz)
    t_st = _times(t, rates.status_period_s)
    t_bat = _times(t, rates.battery_period_s)

    def at(ts: np.ndarray, v: np.ndarray | None) -> Series | None:
        return None if v is None else Series(ts, _sample(t, np.asarray(v), ts))

    ap_mode = trace.ap_mode if trace.ap_mode is not None else np.full(n, AP_MODE_NAV)
    in_flight = trace.in_flight if trace.in_flight is not None else np.ones(n, dtype=np.int64)
    res = rates.battery_resolution_v
    # the firmware stores whole decivolts, truncated (ENERGY's 0.1 V readings)
    battery = np.round(
        np.floor(_sample(t, np.asarray(trace.battery_v, dtype=np.float64), t_bat) / res + 1e-9) * res, 10
    )
    return Flight(
        name=name,
        position_m=at(t_pos, trace.position_m),
        setpoint_m=at(t_pos, trace.setpoint_m),
        euler_fus_rad=at(t_att, trace.euler_fus_rad),
        throttle_pct=at(t_att, trace.throttle_pct),
        flap_freq_hz=at(t_pos, trace.flap_freq_hz),
        battery_v=Series(t_bat, battery),
        ap_mode=Series(t_st, _sample(t, np.asarray(ap_mode, dtype=np.int64), t_st)),
        in_flight=Series(t_st, _sample(t, np.asarray(in_flight, dtype=np.int64), t_st)),
        pitch_offset_rad=float(pitch_offset_rad),
        wind_speed_mps=wind_speed_mps,
        velocity_mps=at(t_pos, trace.velocity_mps),
        heading_optitrack_rad=at(t_pos, trace.heading_optitrack_rad),
        heading_ahrs_rad=at(t_pos, trace.heading_ahrs_rad),
        cmd_pitch_rad=at(t_sc, trace.cmd_pitch_rad),
        elevator_command=at(t_att, trace.elevator_command),
        rudder_command=at(t_att, trace.rudder_command),
        attitude_integrators=at(t_int, trace.attitude_integrators),
        speedctrl_mode=None if trace.speedctrl_mode is None else at(t_sc, np.asarray(trace.speedctrl_mode, np.int64)),
        block=None if trace.block is None else at(t_nav, np.asarray(trace.block, np.int64)),
        gains=dict(gains or {}),
        block_names=dict(block_names or {}),
        setpoint_source="simulated",
    )
