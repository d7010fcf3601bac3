"""Flapping drive: throttle and battery voltage to flap frequency, with the motor's lag.

The static map is linear in throttle times battery voltage, ``f = f0 + 0.0535 T[%] V_batt`` Hz,
floored at zero: the slope of the brief's log fit from the 2016 OJF flights, the offset
``f0 = -2.06 Hz`` identified from the July 2016 logs (their steady flap frequency, throttle and
battery voltage, the voltage from the identified battery model rather than the truncated
0.1 V reading; the brief's fit has -1.41 Hz, which puts the simulated throttle 3-4 points below
the logged one). The brushless motor and the wing's inertia make the frequency follow the
command with a first-order lag; the flap phase integrates the frequency.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from numba import njit

from .checks import check_number_fields


@dataclass(frozen=True)
class DriveParams:
    """Flap-frequency map and motor lag.

    Attributes:
        offset_hz: intercept of the frequency map (Hz), -2.06 (July 2016 logs).
        gain_hz_per_pct_v: slope per throttle-percent-volt (Hz / (% V)).
        motor_lag_s: first-order time constant of the frequency response (s), DESIGN [est] 30-80 ms;
            50 ms chosen (the middle of the range).
        max_flap_hz: mechanical limit of the drive (Hz).
        max_flap_hz_per_v: the brushless motor's speed limit at full throttle per volt of the
            battery (its speed constant through the gearing), 4.4 Hz/V: the July 2016 logs fly
            14.65 Hz at 100 % throttle on a 3.3-3.4 V battery (flight 16_07_13__09_46_07,
            333-343 s), where the map would give 15.6 Hz; so an emptying battery caps the thrust.
    """

    offset_hz: float = -2.06
    gain_hz_per_pct_v: float = 0.0535
    motor_lag_s: float = 0.05
    max_flap_hz: float = 20.0
    max_flap_hz_per_v: float = 4.4

    def __post_init__(self) -> None:
        check_number_fields(self)
        for name in ("offset_hz", "gain_hz_per_pct_v", "motor_lag_s", "max_flap_hz", "max_flap_hz_per_v"):
            if not math.isfinite(getattr(self, name)):
                raise ValueError(f"DriveParams.{name} must be finite, got {getattr(self, name)!r}")
        if not (self.gain_hz_per_pct_v > 0.0):
            raise ValueError(f"gain_hz_per_pct_v must be > 0, got {self.gain_hz_per_pct_v}")
        if not (0.0 < self.motor_lag_s <= 1.0):
            raise ValueError(f"motor_lag_s must be in (0, 1] s, got {self.motor_lag_s}")
        if not (self.max_flap_hz > 0.0):
            raise ValueError(f"max_flap_hz must be > 0, got {self.max_flap_hz}")
        if not (self.max_flap_hz_per_v > 0.0):
            raise ValueError(f"max_flap_hz_per_v must be > 0, got {self.max_flap_hz_per_v}")


@njit(cache=True, error_model="numpy", inline="always")
def flap_frequency_command(
    throttle_pct: float, voltage_v: float, offset_hz: float, gain: float, max_hz: float, max_hz_per_v: float
) -> float:
    """Steady flap frequency (Hz) for a throttle (%) at a battery voltage (V), within the drive's
    mechanical limit and the motor's speed limit at that voltage."""
    f = offset_hz + gain * throttle_pct * voltage_v
    if f < 0.0:
        return 0.0
    cap = max_hz_per_v * voltage_v
    cap = cap if cap < max_hz else max_hz
    return f if f < cap else cap


@njit(cache=True, error_model="numpy", inline="always")
def throttle_of_frequency(flap_hz: float, voltage_v: float, offset_hz: float, gain: float) -> float:
    """Inverse of the static map (no limits): the throttle (%) that gives ``flap_hz`` at
    ``voltage_v`` with the map's ``offset_hz`` and ``gain`` (Hz / (% V)). The one place of this
    formula: the trim, the env's trim action and the simulator use it."""
    return (flap_hz - offset_hz) / (gain * voltage_v)


def throttle_for_frequency(flap_hz: float, voltage_v: float, params: DriveParams) -> float:
    """:func:`throttle_of_frequency` with the drive's parameters."""
    return throttle_of_frequency(flap_hz, voltage_v, params.offset_hz, params.gain_hz_per_pct_v)


@njit(cache=True, error_model="numpy")
def motor_decay(dt: float, lag_s: float) -> float:
    """The first-order lag's decay factor over ``dt``."""
    return math.exp(-dt / lag_s)


@njit(cache=True, error_model="numpy", inline="always")
def motor_advance(flap_hz: float, target_hz: float, decay: float) -> float:
    """:func:`motor_step` with the decay factor (:func:`motor_decay`) at hand."""
    return target_hz + (flap_hz - target_hz) * decay


@njit(cache=True, error_model="numpy")
def motor_step(flap_hz: float, target_hz: float, dt: float, lag_s: float) -> float:
    """Exact discretisation of the first-order lag over ``dt``."""
    return motor_advance(flap_hz, target_hz, motor_decay(dt, lag_s))
