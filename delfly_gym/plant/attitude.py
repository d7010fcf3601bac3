"""The vehicle's own attitude loop: Paparazzi ``stabilization_attitude_quat_int`` as flown on the
DelFly, pitch through the elevator and yaw through the rudder (no roll authority).

Per firmware tick (the physics rate, ~512 Hz on the vehicle):

1. a second-order reference model per axis shapes the pitch and heading set-points
   (natural frequency 800 deg/s, damping 0.85, rate limit 400 deg/s);
2. ``q_err`` = vector part of ``q_est^-1 * q_ref`` (``q_ref`` keeps the estimated roll);
3. ``cmd = k_p q_err + k_d (omega_ref - omega_gyro) + k_i I + k_ff alpha_ref``, with ``I``
   accumulating ``4 q_err dt`` (the firmware's 512 Hz sum of ``q_err / 128``) clamped to
   +-3.05, and the output bounded to +-1 (MAX_PPRZ).

The gains are the paper's, already in the per-unit scaling (prescaler x gain / 9600). The yaw
feed-forward ``k_ff`` acts on the reference yaw acceleration in units of 1e-3 per rad/s^2 (the
paper gives no unit; this scaling makes its value of 5 a moderate lead).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numba import njit

from .rotations import euler_rates_to_body, quat_error, quat_of_half_angles, wrap_angle

HIGH_SPEED_THRESHOLD_MPS = 1.6
FF_UNIT = 1e-3


@dataclass(frozen=True)
class AttitudeGains:
    """Attitude-loop gains (per unit quaternion error, per rad/s, per integrator unit)."""

    k_p_theta: float
    k_i_theta: float
    k_d_theta: float
    k_p_psi: float
    k_i_psi: float
    k_d_psi: float
    k_ff_psi: float
    ref_omega_rad_s: float = math.radians(800.0)
    ref_zeta: float = 0.85
    ref_rate_limit_rad_s: float = math.radians(400.0)
    integrator_limit: float = 3.05

    def __post_init__(self) -> None:
        for name in ("k_p_theta", "k_i_theta", "k_d_theta", "k_p_psi", "k_i_psi", "k_d_psi", "k_ff_psi"):
            v = getattr(self, name)
            if not (math.isfinite(v) and v >= 0.0):
                raise ValueError(f"AttitudeGains.{name} must be finite and >= 0, got {v!r}")
        if not self.ref_omega_rad_s > 0.0 or not self.ref_zeta > 0.0 or not self.ref_rate_limit_rad_s > 0.0:
            raise ValueError("reference-model parameters must be > 0")

    def to_array(self) -> np.ndarray:
        return np.array(
            [
                self.k_p_theta,
                self.k_i_theta,
                self.k_d_theta,
                self.k_p_psi,
                self.k_i_psi,
                self.k_d_psi,
                self.k_ff_psi,
                self.ref_omega_rad_s,
                self.ref_zeta,
                self.ref_rate_limit_rad_s,
                self.integrator_limit,
            ]
        )

    @classmethod
    def paper_low_speed(cls) -> AttitudeGains:
        """The paper's gains for ~0.8-1.2 m/s."""
        return cls(2.53, 0.25, 0.063, 1.63, 0.019, 0.094, 0.0)

    @classmethod
    def paper_high_speed(cls) -> AttitudeGains:
        """The paper's gains for ~2-2.4 m/s."""
        return cls(1.75, 0.034, 0.031, 1.5, 0.0, 0.031, 5.0)

    @classmethod
    def for_wind_speed(cls, wind_speed_mps: float) -> AttitudeGains:
        """The paper's gain set for a tunnel speed (high-speed set from 1.6 m/s)."""
        if wind_speed_mps >= HIGH_SPEED_THRESHOLD_MPS:
            return cls.paper_high_speed()
        return cls.paper_low_speed()


(G_KP_TH, G_KI_TH, G_KD_TH, G_KP_PS, G_KI_PS, G_KD_PS, G_KFF_PS, G_WN, G_ZETA, G_RATE_LIM, G_ILIM) = range(11)
N_GAINS = 11

# Firmware state layout: reference angle/rate/acceleration per axis and the two integrators.
(A_TH, A_TH_RATE, A_TH_ACC, A_PS, A_PS_RATE, A_PS_ACC, A_INT_TH, A_INT_PS) = range(8)
N_ATT_STATE = 8


@njit(cache=True)
def _reference_axis(angle: float, rate: float, target: float, dt: float, g: np.ndarray, wrap: bool):
    err = target - angle
    if wrap:
        err = wrap_angle(err)
    wn = g[G_WN]
    acc = wn * wn * err - 2.0 * g[G_ZETA] * wn * rate
    new_rate = rate + acc * dt
    lim = g[G_RATE_LIM]
    if new_rate > lim:
        new_rate = lim
    elif new_rate < -lim:
        new_rate = -lim
    acc = (new_rate - rate) / dt
    new_angle = angle + new_rate * dt
    if wrap:
        new_angle = wrap_angle(new_angle)
    return new_angle, new_rate, acc


@njit(cache=True)
def attitude_step(
    s: np.ndarray,
    pitch_cmd: float,
    heading_cmd: float,
    est_roll: float,
    est_pitch: float,
    est_yaw: float,
    gyro_q: float,
    gyro_r: float,
    dt: float,
    g: np.ndarray,
) -> tuple[float, float]:
    """One firmware tick; updates the state ``s`` in place and returns the (elevator, rudder)
    commands in [-1, 1]."""
    th, th_rate, th_acc = _reference_axis(s[A_TH], s[A_TH_RATE], pitch_cmd, dt, g, False)
    ps, ps_rate, ps_acc = _reference_axis(s[A_PS], s[A_PS_RATE], heading_cmd, dt, g, True)
    s[A_TH], s[A_TH_RATE], s[A_TH_ACC] = th, th_rate, th_acc
    s[A_PS], s[A_PS_RATE], s[A_PS_ACC] = ps, ps_rate, ps_acc

    # both quaternions share the roll: its half-angle cosine and sine are computed once
    cr, sr = math.cos(0.5 * est_roll), math.sin(0.5 * est_roll)
    q_est = quat_of_half_angles(
        cr, sr, math.cos(0.5 * est_pitch), math.sin(0.5 * est_pitch), math.cos(0.5 * est_yaw), math.sin(0.5 * est_yaw)
    )
    q_ref = quat_of_half_angles(cr, sr, math.cos(0.5 * th), math.sin(0.5 * th), math.cos(0.5 * ps), math.sin(0.5 * ps))
    _, ey, ez = quat_error(q_est, q_ref)
    _, q_ref_rate, r_ref_rate = euler_rates_to_body(est_roll, th, 0.0, th_rate, ps_rate)

    lim = g[G_ILIM]
    i_th = s[A_INT_TH] + 4.0 * ey * dt
    i_ps = s[A_INT_PS] + 4.0 * ez * dt
    s[A_INT_TH] = min(max(i_th, -lim), lim)
    s[A_INT_PS] = min(max(i_ps, -lim), lim)

    elev = g[G_KP_TH] * ey + g[G_KD_TH] * (q_ref_rate - gyro_q) + g[G_KI_TH] * s[A_INT_TH]
    rud = (
        g[G_KP_PS] * ez
        + g[G_KD_PS] * (r_ref_rate - gyro_r)
        + g[G_KI_PS] * s[A_INT_PS]
        + g[G_KFF_PS] * FF_UNIT * ps_acc * math.cos(est_pitch)
    )
    return min(max(elev, -1.0), 1.0), min(max(rud, -1.0), 1.0)


def initial_attitude_state(
    pitch_rad: float, heading_rad: float, elevator_trim_cmd: float, g: AttitudeGains
) -> np.ndarray:
    """Firmware state at rest at an attitude, the pitch integrator preloaded with the trim
    elevator command (as after a stabilised take-off)."""
    s = np.zeros(N_ATT_STATE)
    preload_attitude_state(s, pitch_rad, heading_rad, elevator_trim_cmd, g.k_i_theta, g.integrator_limit)
    return s


@njit(cache=True)
def preload_attitude_state(
    s: np.ndarray, pitch_rad: float, heading_rad: float, elevator_trim_cmd: float, k_i_theta: float, limit: float
) -> None:
    """Write the at-rest references and the preloaded pitch integrator into a zeroed firmware
    state ``s`` (see :func:`initial_attitude_state`)."""
    s[A_TH] = pitch_rad
    s[A_PS] = heading_rad
    if k_i_theta > 0.0:
        s[A_INT_TH] = min(max(elevator_trim_cmd / k_i_theta, -limit), limit)
