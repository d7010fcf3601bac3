"""Frames and rotations, written once and tested.

* Tunnel frame ``w``: x_w upstream (against the wind), z_w down, y_w completes a right-handed set.
* Body frame ``f``: x_f to the nose, y_f starboard, z_f opposite the vertical fin.
* MuJoCo world ``m``: z up. ``m = D w`` with ``D = diag(1, -1, -1)`` (a half turn about x_w), so
  x_m = x_w (upstream), y_m = -y_w, z_m = -z_w (up). The MuJoCo body's local axes are the f axes.
* Attitude: roll, pitch, yaw (aerospace 3-2-1), ``R_wf = Rz(yaw) Ry(pitch) Rx(roll)`` maps f
  coordinates to w coordinates. Quaternions are scalar-first ``(w, x, y, z)`` as in MuJoCo.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

W_TO_MUJOCO = np.diag([1.0, -1.0, -1.0])


def tunnel_to_mujoco(vec_w: np.ndarray) -> np.ndarray:
    """A position or vector in the tunnel frame expressed in MuJoCo's world frame (and back:
    the map is its own inverse). Works on ``(..., 3)`` arrays."""
    return np.asarray(vec_w) * np.array([1.0, -1.0, -1.0])


mujoco_to_tunnel = tunnel_to_mujoco


@njit(cache=True, error_model="numpy")
def euler_to_matrix(roll: float, pitch: float, yaw: float) -> np.ndarray:
    """``R_wf`` for 3-2-1 Euler angles (rad)."""
    cr, sr = math.cos(roll), math.sin(roll)
    cp, sp = math.cos(pitch), math.sin(pitch)
    cy, sy = math.cos(yaw), math.sin(yaw)
    r = np.empty((3, 3))
    r[0, 0] = cy * cp
    r[0, 1] = cy * sp * sr - sy * cr
    r[0, 2] = cy * sp * cr + sy * sr
    r[1, 0] = sy * cp
    r[1, 1] = sy * sp * sr + cy * cr
    r[1, 2] = sy * sp * cr - cy * sr
    r[2, 0] = -sp
    r[2, 1] = cp * sr
    r[2, 2] = cp * cr
    return r


@njit(cache=True, error_model="numpy")
def matrix_to_euler(r: np.ndarray) -> tuple[float, float, float]:
    """3-2-1 Euler angles (roll, pitch, yaw) in rad of ``R_wf``."""
    s = -r[2, 0]
    s = 1.0 if s > 1.0 else (-1.0 if s < -1.0 else s)
    return math.atan2(r[2, 1], r[2, 2]), math.asin(s), math.atan2(r[1, 0], r[0, 0])


@njit(cache=True, error_model="numpy")
def euler_of_mujoco_matrix(rm: np.ndarray) -> tuple[float, float, float]:
    """3-2-1 Euler angles in the tunnel frame of a body whose MuJoCo orientation is ``rm``
    (f axes to MuJoCo world): ``R_wf = D rm``."""
    return euler_of_mujoco_entries(rm[0, 0], rm[1, 0], rm[2, 0], rm[2, 1], rm[2, 2])


@njit(cache=True, error_model="numpy", inline="always")
def euler_of_mujoco_entries(r00: float, r10: float, r20: float, r21: float, r22: float) -> tuple[float, float, float]:
    """:func:`euler_of_mujoco_matrix` from the five entries of ``rm`` it reads (compiled
    callers keep the matrix in registers: no array, no allocation)."""
    s = 1.0 if r20 > 1.0 else (-1.0 if r20 < -1.0 else r20)
    return math.atan2(-r21, -r22), math.asin(s), math.atan2(-r10, r00)


@njit(cache=True, error_model="numpy")
def quat_to_matrix(qw: float, qx: float, qy: float, qz: float) -> np.ndarray:
    """Rotation matrix of a unit quaternion (scalar first)."""
    r = np.empty((3, 3))
    (r[0, 0], r[0, 1], r[0, 2], r[1, 0], r[1, 1], r[1, 2], r[2, 0], r[2, 1], r[2, 2]) = quat_to_matrix_entries(
        qw, qx, qy, qz
    )
    return r


@njit(cache=True, error_model="numpy", inline="always")
def quat_to_matrix_entries(
    qw: float, qx: float, qy: float, qz: float
) -> tuple[float, float, float, float, float, float, float, float, float]:
    """:func:`quat_to_matrix` as nine numbers, row after row."""
    return (
        1.0 - 2.0 * (qy * qy + qz * qz),
        2.0 * (qx * qy - qw * qz),
        2.0 * (qx * qz + qw * qy),
        2.0 * (qx * qy + qw * qz),
        1.0 - 2.0 * (qx * qx + qz * qz),
        2.0 * (qy * qz - qw * qx),
        2.0 * (qx * qz - qw * qy),
        2.0 * (qy * qz + qw * qx),
        1.0 - 2.0 * (qx * qx + qy * qy),
    )


@njit(cache=True, error_model="numpy")
def euler_to_quat(roll: float, pitch: float, yaw: float) -> tuple[float, float, float, float]:
    """Unit quaternion (scalar first) of 3-2-1 Euler angles."""
    return quat_of_half_angles(
        math.cos(0.5 * roll),
        math.sin(0.5 * roll),
        math.cos(0.5 * pitch),
        math.sin(0.5 * pitch),
        math.cos(0.5 * yaw),
        math.sin(0.5 * yaw),
    )


@njit(cache=True, error_model="numpy", inline="always")
def quat_of_half_angles(
    cr: float, sr: float, cp: float, sp: float, cy: float, sy: float
) -> tuple[float, float, float, float]:
    """:func:`euler_to_quat` from the cosines and sines of the half angles (shared by callers
    that need several quaternions with one angle in common)."""
    return (
        cr * cp * cy + sr * sp * sy,
        sr * cp * cy - cr * sp * sy,
        cr * sp * cy + sr * cp * sy,
        cr * cp * sy - sr * sp * cy,
    )


@njit(cache=True, error_model="numpy", inline="always")
def quat_error(
    est: tuple[float, float, float, float], ref: tuple[float, float, float, float]
) -> tuple[float, float, float]:
    """Vector part of ``est^-1 * ref`` (body-frame rotation from the estimate to the reference),
    on the short way round (scalar part made non-negative); ~ sin(e/2) times the axis."""
    aw, ax, ay, az = est[0], -est[1], -est[2], -est[3]
    bw, bx, by, bz = ref
    w = aw * bw - ax * bx - ay * by - az * bz
    x = aw * bx + ax * bw + ay * bz - az * by
    y = aw * by - ax * bz + ay * bw + az * bx
    z = aw * bz + ax * by - ay * bx + az * bw
    if w < 0.0:
        return -x, -y, -z
    return x, y, z


@njit(cache=True, error_model="numpy")
def euler_rates_to_body(
    roll: float, pitch: float, roll_rate: float, pitch_rate: float, yaw_rate: float
) -> tuple[float, float, float]:
    """Body rates (p, q, r) of 3-2-1 Euler-angle rates."""
    return euler_rates_to_body_trig(
        math.sin(roll), math.cos(roll), math.sin(pitch), math.cos(pitch), roll_rate, pitch_rate, yaw_rate
    )


@njit(cache=True, error_model="numpy", inline="always")
def euler_rates_to_body_trig(
    sr: float, cr: float, sp: float, cp: float, roll_rate: float, pitch_rate: float, yaw_rate: float
) -> tuple[float, float, float]:
    """:func:`euler_rates_to_body` from the sines and cosines of roll and pitch."""
    return (
        roll_rate - yaw_rate * sp,
        pitch_rate * cr + yaw_rate * sr * cp,
        -pitch_rate * sr + yaw_rate * cr * cp,
    )


@njit(cache=True, error_model="numpy", inline="always")
def half_angle_of_direction(x: float, y: float) -> tuple[float, float]:
    """``(cos(a / 2), sin(a / 2))`` of ``a = atan2(y, x)`` without inverse trigonometry (the
    half-angle identities on the normalised direction; the cosine is never negative)."""
    r = math.sqrt(x * x + y * y)
    if not r > 1e-300:  # no direction (or not finite): the angle atan2 gives
        a = 0.5 * math.atan2(y, x)
        return math.cos(a), math.sin(a)
    c = x / r
    if c >= 0.0:  # half angle within +-90 deg: the cosine is well conditioned
        ch = math.sqrt(0.5 * (1.0 + c))
        return ch, y / (2.0 * ch * r)  # sin(a) / (2 cos(a / 2))
    sh = math.copysign(math.sqrt(0.5 * (1.0 - c)), y)
    return y / (2.0 * sh * r), sh


@njit(cache=True, error_model="numpy")
def half_angles_of_mujoco_matrix(rm: np.ndarray) -> tuple[float, float, float, float, float, float]:
    """Cosines and sines of half the tunnel-frame roll, pitch and yaw of a body whose MuJoCo
    orientation is ``rm`` (those of :func:`euler_of_mujoco_matrix`'s angles, within rounding),
    as ``(cr, sr, cp, sp, cy, sy)`` for :func:`quat_of_half_angles`."""
    return half_angles_of_mujoco_entries(rm[0, 0], rm[1, 0], rm[2, 0], rm[2, 1], rm[2, 2])


@njit(cache=True, error_model="numpy", inline="always")
def half_angles_of_mujoco_entries(
    r00: float, r10: float, r20: float, r21: float, r22: float
) -> tuple[float, float, float, float, float, float]:
    """:func:`half_angles_of_mujoco_matrix` from the five entries of ``rm`` it reads."""
    cr, sr = half_angle_of_direction(-r22, -r21)
    cy, sy = half_angle_of_direction(r00, -r10)
    # pitch = asin(rm[2, 0]) in [-90, 90] deg: cos(pitch) >= 0 from the other two entries of the row
    sin_p = min(max(r20, -1.0), 1.0)
    cos_p = math.sqrt(r21 * r21 + r22 * r22)
    cp, sp = half_angle_of_direction(cos_p, sin_p)
    return cr, sr, cp, sp, cy, sy


SMALL_ANGLE_RAD = 0.1
"""Largest angle that :func:`small_angle_cos_sin` takes by its series (exact to rounding)."""


@njit(cache=True, error_model="numpy", inline="always")
def small_angle_cos_sin(h: float) -> tuple[float, float]:
    """``(cos h, sin h)`` from their Taylor series, exact to rounding for ``|h| <=``
    :data:`SMALL_ANGLE_RAD` (the first omitted terms are below 1e-17); no libm call."""
    h2 = h * h
    sin_h = h * (1.0 - h2 / 6.0 * (1.0 - h2 / 20.0 * (1.0 - h2 / 42.0 * (1.0 - h2 / 72.0))))
    cos_h = 1.0 - h2 / 2.0 * (1.0 - h2 / 12.0 * (1.0 - h2 / 30.0 * (1.0 - h2 / 56.0)))
    return cos_h, sin_h


ROCKING_ANGLE_RAD = 0.06
"""Largest half angle that :func:`add_small_half_angle` takes by its short series (the first
omitted terms, h^6 / 720 and h^7 / 5040, below 7e-11 there)."""


@njit(cache=True, error_model="numpy", inline="always")
def add_small_half_angle(c: float, s: float, e: float) -> tuple[float, float]:
    """``(cos, sin)`` of ``(a + e) / 2`` from those of ``a / 2`` and a small angle ``e`` (a few
    degrees: the board's rocking): ``|e| / 2 <=`` :data:`ROCKING_ANGLE_RAD` by a short Taylor
    series, larger ones by libm."""
    h = 0.5 * e
    if abs(h) <= ROCKING_ANGLE_RAD:
        h2 = h * h
        ce = 1.0 - h2 * (0.5 - h2 * (1.0 / 24.0))
        se = h * (1.0 - h2 * (1.0 / 6.0 - h2 * (1.0 / 120.0)))
    else:
        ce, se = math.cos(h), math.sin(h)
    return c * ce - s * se, s * ce + c * se


@njit(cache=True, error_model="numpy", inline="always")
def body_rotation_to_euler(
    ex: float, ey: float, ez: float, sin_roll: float, cos_roll: float, sin_pitch: float, cos_pitch: float
) -> tuple[float, float, float]:
    """Increments of the 3-2-1 Euler angles (roll, pitch, yaw) of a small rotation ``(ex, ey,
    ez)`` about the body axes, at an attitude of the given roll and pitch (the Euler-angle
    kinematics over the small rotation; exact to first order)."""
    k = (ey * sin_roll + ez * cos_roll) / cos_pitch
    return ex + k * sin_pitch, ey * cos_roll - ez * sin_roll, k


@njit(cache=True, error_model="numpy", inline="always")
def add_half_angles(c: float, s: float, ce: float, se: float) -> tuple[float, float]:
    """``(cos, sin)`` of ``(a + e) / 2`` from those of ``a / 2`` and ``e / 2``."""
    return c * ce - s * se, s * ce + c * se


@njit(cache=True, error_model="numpy", inline="always")
def wrap_angle(a: float) -> float:
    """Angle wrapped to [-pi, pi) (angles already in range are returned as they are)."""
    if -math.pi <= a < math.pi:
        return a
    return (a + math.pi) % (2.0 * math.pi) - math.pi
