"""Elevator and rudder servos (Super Micro linear servos on the 2016 airframe) and the airframe's
rigid-body and imperfection parameters."""

from __future__ import annotations

import math
from dataclasses import dataclass

from numba import njit

from .checks import check_number_fields


@dataclass(frozen=True)
class ServoParams:
    """Control-surface servo model.

    Attributes:
        limit_rad: deflection limit (DESIGN [est] +-25-35 deg; 30 chosen).
        lag_s: first-order time constant (DESIGN [est] 20-40 ms; 30 chosen).
        rate_limit_rad_s: slew-rate limit (600 deg/s, a micro linear servo's no-load speed).
        pwm_min_us, pwm_neutral_us, pwm_max_us: PWM range of the 2016 airframe file; a command
            of -1 / 0 / +1 maps to these pulse widths.
    """

    limit_rad: float = math.radians(30.0)
    lag_s: float = 0.03
    rate_limit_rad_s: float = math.radians(600.0)
    pwm_min_us: float = 1100.0
    pwm_neutral_us: float = 1500.0
    pwm_max_us: float = 1900.0

    def __post_init__(self) -> None:
        check_number_fields(self)
        if not 0.0 < self.limit_rad <= math.radians(60.0):
            raise ValueError(f"limit_rad must be in (0, 60 deg], got {self.limit_rad}")
        if not 0.0 < self.lag_s <= 1.0:
            raise ValueError(f"lag_s must be in (0, 1] s, got {self.lag_s}")
        if not (math.isfinite(self.rate_limit_rad_s) and self.rate_limit_rad_s > 0.0):
            raise ValueError(f"ServoParams.rate_limit_rad_s must be finite and > 0, got {self.rate_limit_rad_s}")
        if not 500.0 <= self.pwm_min_us < self.pwm_neutral_us < self.pwm_max_us <= 2500.0:
            raise ValueError(
                "ServoParams.pwm_min_us < pwm_neutral_us < pwm_max_us must lie in [500, 2500] us, got "
                f"{self.pwm_min_us!r}, {self.pwm_neutral_us!r}, {self.pwm_max_us!r}"
            )

    def pwm_us(self, command: float) -> float:
        """PWM pulse width (us) of a normalised command in [-1, 1]."""
        c = min(max(command, -1.0), 1.0)
        if c >= 0.0:
            return self.pwm_neutral_us + c * (self.pwm_max_us - self.pwm_neutral_us)
        return self.pwm_neutral_us + c * (self.pwm_neutral_us - self.pwm_min_us)


@dataclass(frozen=True)
class AirframeParams:
    """Rigid body and built-in imperfections of the flying DelFly.

    Attributes:
        mass_kg: 23 g (paper).
        inertia_kgm2: principal inertia about x_f, y_f, z_f; DESIGN [est] Ixx 2-4e-5,
            Iyy 1.0-1.6e-4, Izz 1.0-1.5e-4; the middle of each range is chosen.
        roll_moment_bias_nm, yaw_moment_bias_nm: a slightly twisted tail and wing asymmetry
            [est]. Calibrated with the baseline: the roll bias reproduces the paper's mean roll
            (4.5 / 2.3 / 1.5 / 1.7 deg at 0.8 / 1.2 / 2.0 / 2.4 m/s) against the dihedral
            stiffness that grows with speed; the yaw bias, which the heading loop's integrator
            works against, sets part of the lateral error.
        elevator_trim_rad, rudder_trim_rad: servo neutral offsets (rad).
    """

    mass_kg: float = 0.023
    inertia_kgm2: tuple[float, float, float] = (3.0e-5, 1.3e-4, 1.25e-4)
    roll_moment_bias_nm: float = 3.2e-4
    yaw_moment_bias_nm: float = -1.6e-4
    elevator_trim_rad: float = math.radians(1.0)
    rudder_trim_rad: float = math.radians(-1.0)

    def __post_init__(self) -> None:
        check_number_fields(self)
        if not 0.005 <= self.mass_kg <= 0.1:
            raise ValueError(f"mass_kg must be in [0.005, 0.1], got {self.mass_kg}")
        if len(self.inertia_kgm2) != 3 or not all(1e-7 < i < 1e-2 for i in self.inertia_kgm2):
            raise ValueError(f"inertia_kgm2 must be three values in (1e-7, 1e-2), got {self.inertia_kgm2}")
        for k in ("roll_moment_bias_nm", "yaw_moment_bias_nm", "elevator_trim_rad", "rudder_trim_rad"):
            if not math.isfinite(getattr(self, k)):
                raise ValueError(f"AirframeParams.{k} must be finite")


@njit(cache=True, error_model="numpy")
def servo_gain(dt: float, lag_s: float) -> float:
    """The share of the remaining deflection a first-order lag covers in ``dt``."""
    return 1.0 - math.exp(-dt / lag_s)


@njit(cache=True, error_model="numpy", inline="always")
def servo_advance(position: float, target: float, gain: float, max_step: float, limit: float) -> float:
    """:func:`servo_step` with its per-step constants at hand (``gain`` = :func:`servo_gain`,
    ``max_step`` = rate limit x dt)."""
    t = min(max(target, -limit), limit)
    step = (t - position) * gain
    if step > max_step:
        step = max_step
    elif step < -max_step:
        step = -max_step
    return position + step


@njit(cache=True, error_model="numpy")
def servo_step(position: float, target: float, dt: float, lag_s: float, rate_limit: float, limit: float) -> float:
    """First-order lag towards ``target`` with a slew-rate limit and deflection limits (rad)."""
    return servo_advance(position, target, servo_gain(dt, lag_s), rate_limit * dt, limit)
