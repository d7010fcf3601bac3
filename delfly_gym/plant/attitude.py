"""The vehicle's own attitude loop: Paparazzi ``stabilization_attitude_quat_int`` as flown on the
DelFly, pitch through the elevator and yaw through the rudder (no roll authority).

The firmware estimates and controls the attitude of the *Paparazzi body frame* p: the fuselage
frame pitched down by the ``pitch_offset`` setting (70 deg at 0.8 m/s and 50 deg at 1.2 m/s in
the July 2016 flights), so that it is near level in trim. Its pitch reference is the commanded
fuselage pitch less the offset; its yaw axis is near vertical, so its yaw error is the heading
error itself, and its yaw rate ``r_p = cos(offset) r_f - sin(offset) p_f`` is mostly the
fuselage's roll rate at high body pitch. The plant kernel hands this loop the estimate and gyro
rates of frame p (:mod:`~delfly_gym.plant.dynamics`).

Per tick (the plant runs it at the physics rate, 480 Hz):

1. a second-order reference model per axis shapes the pitch and heading set-points
   (nominally natural frequency 800 deg/s, damping 0.85, rate limit 400 deg/s);
2. ``q_err`` = vector part of ``q_est^-1 * q_ref`` (``q_ref`` keeps the estimated roll);
3. ``cmd = k_p q_err + k_d (omega_ref - omega_gyro) + k_i I + k_ff alpha_ref``, with ``I``
   accumulating nominally ``4 q_err dt`` (the firmware's 512 Hz sum of ``q_err / 128``) clamped to
   +-3.05, and the output bounded to +-1 (MAX_PPRZ).

The firmware's reference model and integrator count in ticks of its nominal 512 Hz
(``attitude_ref_quat_int``'s ``F_UPDATE_RES 9``, one ``q_err / 128`` per call), but the
campaign's firmware (``DelFly_OJF_jul2016``) calls ``stabilization_attitude_run`` from its
speed control, a 256 Hz periodic (``delfly_control.xml``; ``speed_control.c``): in real time its
references move at half their nominal speed (natural frequency 400 deg/s, rate limit 200 deg/s,
their rates reported at the nominal scale) and the integrator accumulates ``2 q_err dt``.
``AttitudeGains.call_rate_hz`` sets the rate: the references and the integrator advance by ``dt
x call_rate_hz / 512`` per plant tick. Its default is the campaign firmware's 256 Hz (512: the
nominal rate, as the plant flew before 0.3; README "Against real flights").

The gains are the paper's, already in the per-unit scaling (prescaler x gain / 9600). The yaw
feed-forward ``k_ff`` acts on the reference yaw acceleration in units of 1e-3 per rad/s^2 (the
paper gives no unit; this scaling makes its value of 5 a moderate lead).
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass

import numpy as np
from numba import njit

from .checks import check_number_fields
from .rotations import (
    SMALL_ANGLE_RAD,
    euler_rates_to_body_trig,
    quat_error,
    quat_of_half_angles,
    small_angle_cos_sin,
    wrap_angle,
)

HIGH_SPEED_THRESHOLD_MPS = 1.6
FF_UNIT = 1e-3
MAX_PPRZ = 9600.0
"""Full-scale command of the Paparazzi firmware (the attitude loop's output of +-1 here)."""
FIRMWARE_CALL_RATE_HZ = 256.0
"""How often the campaign's firmware runs the attitude loop (its speed control's periodic): the
default of :attr:`AttitudeGains.call_rate_hz` and of everything that builds gains from
firmware settings."""
FIRMWARE_PRESCALER_P = 12.0
FIRMWARE_PRESCALER_D = 3.0
FIRMWARE_PRESCALER_I = 3.0
"""``stabilization_attitude_quat_int``'s gain prescalers: a firmware gain ``G`` acts as
``prescaler x G / MAX_PPRZ`` per unit of its input (DESIGN.md section 3.5)."""


# (tunnel speed m/s, fuselage trim pitch deg): the paper's free-flight table, the firmware's
# trim table at the ends of the envelope
_TRIM_PITCH_TABLE = ((0.4, 74.4), (0.8, 68.9), (1.2, 50.5), (2.0, 33.8), (2.4, 28.7), (5.0, 11.9))


def default_pitch_offset_rad(wind_speed_mps: float) -> float:
    """The firmware's ``pitch_offset`` setting for a tunnel speed: the fuselage trim pitch
    rounded to 5 deg, as the campaign's operators set it (70 deg at 0.8 m/s and 50 deg at
    1.2 m/s in the July 2016 logs); the trim pitch from the paper's steady-state table, the
    firmware's trim table at 0.4 and 5 m/s, linear in between."""
    v, pitch = zip(*_TRIM_PITCH_TABLE, strict=True)
    return math.radians(5.0 * round(float(np.interp(wind_speed_mps, v, pitch)) / 5.0))


@dataclass(frozen=True)
class AttitudeGains:
    """The on-board attitude loop's configuration: gains (per unit quaternion error, per rad/s,
    per integrator unit), reference model, integrator clamp, and the pitch offset of the
    Paparazzi body frame in which the loop runs.

    The firmware estimates and controls the attitude of the *Paparazzi body frame*, the
    fuselage frame pitched down by ``pitch_offset_rad`` (the ``speed_control.pitch_offset``
    setting), so that it is near level in trim: its pitch set-point is the commanded fuselage
    pitch minus the offset, its yaw axis is near vertical (the heading), and its "yaw" rate is
    mostly the fuselage's roll rate at high body pitch. ``None`` (default): the offset for the
    tunnel speed (:func:`default_pitch_offset_rad`), resolved by the plant's configuration.

    ``call_rate_hz``: how often the firmware runs the loop (Hz). Its reference model and
    integrator count in ticks of a nominal 512 Hz, so at another call rate they run at
    ``call_rate_hz / 512`` of their nominal speed in real time; the campaign's firmware called
    it at 256 Hz (module docstring), the default.
    """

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
    call_rate_hz: float = FIRMWARE_CALL_RATE_HZ
    pitch_offset_rad: float | None = None

    def __post_init__(self) -> None:
        check_number_fields(self)
        for name in ("k_p_theta", "k_i_theta", "k_d_theta", "k_p_psi", "k_i_psi", "k_d_psi", "k_ff_psi"):
            v = getattr(self, name)
            if not (math.isfinite(v) and v >= 0.0):
                raise ValueError(f"AttitudeGains.{name} must be finite and >= 0, got {v!r}")
        for name in ("ref_omega_rad_s", "ref_zeta", "ref_rate_limit_rad_s", "integrator_limit", "call_rate_hz"):
            v = getattr(self, name)
            if not (math.isfinite(v) and v > 0.0):
                raise ValueError(f"AttitudeGains.{name} must be finite and > 0, got {v!r}")
        if self.pitch_offset_rad is not None and not (
            math.isfinite(self.pitch_offset_rad) and 0.0 <= self.pitch_offset_rad <= math.radians(90.0)
        ):
            raise ValueError(f"AttitudeGains.pitch_offset_rad must be in [0, pi/2], got {self.pitch_offset_rad!r}")

    def resolved(self, wind_speed_mps: float) -> AttitudeGains:
        """These gains with the pitch offset of the tunnel speed where it is None."""
        if self.pitch_offset_rad is not None:
            return self
        return dataclasses.replace(self, pitch_offset_rad=default_pitch_offset_rad(wind_speed_mps))

    def to_array(self) -> np.ndarray:
        """The gains in field order (the kernel's layout, :data:`N_GAINS` entries); the pitch
        offset must be resolved (:meth:`resolved`)."""
        if self.pitch_offset_rad is None:
            raise ValueError("AttitudeGains.to_array needs a pitch offset: call resolved(wind_speed_mps) first")
        return np.array([getattr(self, f.name) for f in dataclasses.fields(self)], dtype=np.float64)

    @classmethod
    def from_array(cls, values: np.ndarray) -> AttitudeGains:
        """The inverse of :meth:`to_array`."""
        names = [f.name for f in dataclasses.fields(cls)]
        v = np.asarray(values, dtype=np.float64).reshape(-1)
        if v.shape != (len(names),):
            raise ValueError(f"values must have {len(names)} entries, got shape {np.shape(values)}")
        return cls(**{n: float(x) for n, x in zip(names, v, strict=True)})

    @classmethod
    def from_firmware(
        cls,
        theta_p: float,
        theta_d: float,
        theta_i: float,
        psi_p: float,
        psi_d: float,
        psi_i: float,
        k_ff_psi: float = 0.0,
        pitch_offset_rad: float | None = None,
        call_rate_hz: float = FIRMWARE_CALL_RATE_HZ,
    ) -> AttitudeGains:
        """The loop's gains from the firmware's integer settings (``STABILIZATION_ATTITUDE``
        ``THETA_PGAIN`` ..., as in the airframe file and the flight logs): ``prescaler x gain /
        9600`` with prescalers 12 (P), 3 (D) and 3 (I). THETA 2024 / 200 / 800 gives the paper's
        2.53 / 0.063 / 0.25. ``k_ff_psi`` is in the paper's units (the logs fly without it);
        ``pitch_offset_rad``: the ``pitch_offset`` setting (None: the tunnel speed's);
        ``call_rate_hz``: how often the firmware runs the loop (:class:`AttitudeGains`).

        Raises:
            ValueError: a gain that is not a finite number >= 0 (named).
        """
        values = {
            "theta_p": theta_p,
            "theta_d": theta_d,
            "theta_i": theta_i,
            "psi_p": psi_p,
            "psi_d": psi_d,
            "psi_i": psi_i,
            "k_ff_psi": k_ff_psi,
            "call_rate_hz": call_rate_hz,
        }
        for name, v in values.items():
            if isinstance(v, bool) or not isinstance(v, (int, float, np.integer, np.floating)):
                raise ValueError(f"{name} must be a number, got {v!r}")
            if not (math.isfinite(v) and v >= 0.0):
                raise ValueError(f"{name} must be finite and >= 0, got {v!r}")
        p, d, i = FIRMWARE_PRESCALER_P / MAX_PPRZ, FIRMWARE_PRESCALER_D / MAX_PPRZ, FIRMWARE_PRESCALER_I / MAX_PPRZ
        return cls(
            k_p_theta=p * float(theta_p),
            k_i_theta=i * float(theta_i),
            k_d_theta=d * float(theta_d),
            k_p_psi=p * float(psi_p),
            k_i_psi=i * float(psi_i),
            k_d_psi=d * float(psi_d),
            k_ff_psi=float(k_ff_psi),
            call_rate_hz=float(call_rate_hz),
            pitch_offset_rad=None if pitch_offset_rad is None else float(pitch_offset_rad),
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


# the kernel's layout of the gains: AttitudeGains' fields in order
(
    G_KP_TH,
    G_KI_TH,
    G_KD_TH,
    G_KP_PS,
    G_KI_PS,
    G_KD_PS,
    G_KFF_PS,
    G_WN,
    G_ZETA,
    G_RATE_LIM,
    G_ILIM,
    G_CALL_RATE,
    G_PITCH_OFFSET,
) = range(13)
N_GAINS = 13
FIRMWARE_NOMINAL_RATE_HZ = 512.0
"""The rate the firmware's reference model and integrator scale assume (``PERIODIC_FREQUENCY``)."""

# Firmware state layout: reference angle/rate/acceleration per axis, the two integrators, and
# the cosine and sine of half of each reference angle (kept with the angles, see _half_angle_after).
(A_TH, A_TH_RATE, A_TH_ACC, A_PS, A_PS_RATE, A_PS_ACC, A_INT_TH, A_INT_PS) = range(8)
(A_TH_HALF_COS, A_TH_HALF_SIN, A_PS_HALF_COS, A_PS_HALF_SIN) = range(8, 12)
N_ATT_STATE = 12
SMALL_HALF_TURN_RAD = SMALL_ANGLE_RAD
"""Largest half-angle increment per tick that :func:`_half_angle_after` takes by its series."""


@njit(cache=True, error_model="numpy", inline="always")
def _half_angle_after(c: float, s: float, h: float, angle: float, exact: bool) -> tuple[float, float]:
    """``(cos, sin)`` of half of ``angle``, which is the angle whose half-angle cosine and sine
    were ``(c, s)`` advanced by ``2 h``: the pair rotated by ``h``, with the cosine and sine of
    the small ``h`` from their Taylor series (:func:`small_angle_cos_sin`, exact to rounding for
    ``|h| <= 0.1``). With ``exact``, or a larger ``h``, from the angle itself."""
    if exact or not abs(h) <= SMALL_HALF_TURN_RAD:
        return math.cos(0.5 * angle), math.sin(0.5 * angle)
    cos_h, sin_h = small_angle_cos_sin(h)
    return c * cos_h - s * sin_h, s * cos_h + c * sin_h


@njit(cache=True, error_model="numpy", inline="always")
def _reference_axis(
    angle: float, rate: float, target: float, dt: float, wn: float, zeta: float, rate_limit: float, wrap: bool
):
    err = target - angle
    if wrap:
        err = wrap_angle(err)
    acc = wn * wn * err - 2.0 * zeta * wn * rate
    new_rate = rate + acc * dt
    if new_rate > rate_limit:
        new_rate = rate_limit
    elif new_rate < -rate_limit:
        new_rate = -rate_limit
    acc = (new_rate - rate) * (1.0 / dt)
    step = new_rate * dt
    new_angle = angle + step
    wrapped = False
    if wrap:
        w = wrap_angle(new_angle)
        wrapped = w != new_angle
        new_angle = w
    return new_angle, new_rate, acc, step, wrapped


@njit(cache=True, error_model="numpy")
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
    return attitude_step_half_angles(
        s,
        pitch_cmd,
        heading_cmd,
        math.cos(0.5 * est_roll),
        math.sin(0.5 * est_roll),
        math.cos(0.5 * est_pitch),
        math.sin(0.5 * est_pitch),
        math.cos(0.5 * est_yaw),
        math.sin(0.5 * est_yaw),
        gyro_q,
        gyro_r,
        dt,
        g,
    )


@njit(cache=True, error_model="numpy")
def attitude_step_half_angles(
    s: np.ndarray,
    pitch_cmd: float,
    heading_cmd: float,
    cr: float,
    sr: float,
    cp: float,
    sp: float,
    cy: float,
    sy: float,
    gyro_q: float,
    gyro_r: float,
    dt: float,
    g: np.ndarray,
) -> tuple[float, float]:
    """:func:`attitude_step` with the estimated attitude given as the cosines and sines of its
    half angles (roll ``cr, sr``, pitch ``cp, sp``, yaw ``cy, sy``), as the plant kernel has
    them: the firmware's quaternion maths needs no other trigonometry of the estimate."""
    return attitude_step_row(
        s.reshape(1, -1),
        0,
        0,
        pitch_cmd,
        heading_cmd,
        cr,
        sr,
        cp,
        sp,
        cy,
        sy,
        gyro_q,
        gyro_r,
        dt,
        np.ascontiguousarray(g).reshape(1, -1),
        True,
    )


@njit(cache=True, error_model="numpy", inline="always")
def attitude_step_row(
    x: np.ndarray,
    b: int,
    i0: int,
    pitch_cmd: float,
    heading_cmd: float,
    cr: float,
    sr: float,
    cp: float,
    sp: float,
    cy: float,
    sy: float,
    gyro_q: float,
    gyro_r: float,
    dt: float,
    gains: np.ndarray,
    exact: bool,
) -> tuple[float, float]:
    """:func:`attitude_step_half_angles` on row ``b`` of batch arrays: the firmware state
    ``x[b, i0:i0 + N_ATT_STATE]`` and the gains ``gains[b]`` (the kernel's form: no
    per-vehicle array view). ``exact``: take the references' half-angle trigonometry from the
    angles rather than advancing it (the kernel does so once a control period)."""
    wn, zeta, rate_limit = gains[b, G_WN], gains[b, G_ZETA], gains[b, G_RATE_LIM]
    # the firmware's time: its nominal 512 Hz ticks, at the rate it is called (AttitudeGains.call_rate_hz)
    dt_fw = dt * (gains[b, G_CALL_RATE] * (1.0 / FIRMWARE_NOMINAL_RATE_HZ))
    th, th_rate, th_acc, th_step, _ = _reference_axis(
        x[b, i0 + A_TH], x[b, i0 + A_TH_RATE], pitch_cmd, dt_fw, wn, zeta, rate_limit, False
    )
    ps, ps_rate, ps_acc, ps_step, ps_wrapped = _reference_axis(
        x[b, i0 + A_PS], x[b, i0 + A_PS_RATE], heading_cmd, dt_fw, wn, zeta, rate_limit, True
    )
    # the half-angle cosines and sines of the references, advanced with them (trigonometry of
    # the angles themselves when ``exact``, and where the heading wrapped)
    c_th, s_th = _half_angle_after(x[b, i0 + A_TH_HALF_COS], x[b, i0 + A_TH_HALF_SIN], 0.5 * th_step, th, exact)
    c_ps, s_ps = _half_angle_after(
        x[b, i0 + A_PS_HALF_COS], x[b, i0 + A_PS_HALF_SIN], 0.5 * ps_step, ps, exact or ps_wrapped
    )
    x[b, i0 + A_TH], x[b, i0 + A_TH_RATE], x[b, i0 + A_TH_ACC] = th, th_rate, th_acc
    x[b, i0 + A_PS], x[b, i0 + A_PS_RATE], x[b, i0 + A_PS_ACC] = ps, ps_rate, ps_acc
    x[b, i0 + A_TH_HALF_COS], x[b, i0 + A_TH_HALF_SIN] = c_th, s_th
    x[b, i0 + A_PS_HALF_COS], x[b, i0 + A_PS_HALF_SIN] = c_ps, s_ps

    # the reference keeps the estimated roll
    q_est = quat_of_half_angles(cr, sr, cp, sp, cy, sy)
    q_ref = quat_of_half_angles(cr, sr, c_th, s_th, c_ps, s_ps)
    _, ey, ez = quat_error(q_est, q_ref)
    # double-angle identities: sin and cos of the estimated roll and of the reference pitch
    _, q_ref_rate, r_ref_rate = euler_rates_to_body_trig(
        2.0 * sr * cr, cr * cr - sr * sr, 2.0 * s_th * c_th, c_th * c_th - s_th * s_th, 0.0, th_rate, ps_rate
    )

    lim = gains[b, G_ILIM]
    i_th = x[b, i0 + A_INT_TH] + 4.0 * ey * dt_fw
    i_ps = x[b, i0 + A_INT_PS] + 4.0 * ez * dt_fw
    i_th = min(max(i_th, -lim), lim)
    i_ps = min(max(i_ps, -lim), lim)
    x[b, i0 + A_INT_TH] = i_th
    x[b, i0 + A_INT_PS] = i_ps

    elev = gains[b, G_KP_TH] * ey + gains[b, G_KD_TH] * (q_ref_rate - gyro_q) + gains[b, G_KI_TH] * i_th
    rud = (
        gains[b, G_KP_PS] * ez
        + gains[b, G_KD_PS] * (r_ref_rate - gyro_r)
        + gains[b, G_KI_PS] * i_ps
        + gains[b, G_KFF_PS] * FF_UNIT * ps_acc * (cp * cp - sp * sp)  # cos(estimated pitch)
    )
    return min(max(elev, -1.0), 1.0), min(max(rud, -1.0), 1.0)


def initial_attitude_state(
    pitch_rad: float, heading_rad: float, elevator_trim_cmd: float, g: AttitudeGains
) -> np.ndarray:
    """Firmware state at rest at a fuselage pitch and heading (its references are of the
    Paparazzi body frame: the pitch less the offset of ``g``, resolved), the pitch integrator
    preloaded with the trim elevator command (as after a stabilised take-off)."""
    if g.pitch_offset_rad is None:
        raise ValueError("initial_attitude_state needs gains with a pitch offset (AttitudeGains.resolved)")
    s = np.zeros(N_ATT_STATE)
    preload_attitude_state(
        s, pitch_rad - g.pitch_offset_rad, heading_rad, elevator_trim_cmd, g.k_i_theta, g.integrator_limit
    )
    return s


@njit(cache=True, error_model="numpy")
def preload_attitude_state(
    s: np.ndarray, pitch_rad: float, heading_rad: float, elevator_trim_cmd: float, k_i_theta: float, limit: float
) -> None:
    """Write the at-rest references and the preloaded pitch integrator into a zeroed firmware
    state ``s`` (see :func:`initial_attitude_state`)."""
    s[A_TH] = pitch_rad
    s[A_PS] = heading_rad
    s[A_TH_HALF_COS], s[A_TH_HALF_SIN] = math.cos(0.5 * pitch_rad), math.sin(0.5 * pitch_rad)
    s[A_PS_HALF_COS], s[A_PS_HALF_SIN] = math.cos(0.5 * heading_rad), math.sin(0.5 * heading_rad)
    if k_i_theta > 0.0:
        s[A_INT_TH] = min(max(elevator_trim_cmd / k_i_theta, -limit), limit)
