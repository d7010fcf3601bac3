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


@njit(cache=True)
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


@njit(cache=True)
def matrix_to_euler(r: np.ndarray) -> tuple[float, float, float]:
    """3-2-1 Euler angles (roll, pitch, yaw) in rad of ``R_wf``."""
    s = -r[2, 0]
    s = 1.0 if s > 1.0 else (-1.0 if s < -1.0 else s)
    return math.atan2(r[2, 1], r[2, 2]), math.asin(s), math.atan2(r[1, 0], r[0, 0])


@njit(cache=True)
def euler_of_mujoco_matrix(rm: np.ndarray) -> tuple[float, float, float]:
    """3-2-1 Euler angles in the tunnel frame of a body whose MuJoCo orientation is ``rm``
    (f axes to MuJoCo world): ``R_wf = D rm``."""
    s = rm[2, 0]
    s = 1.0 if s > 1.0 else (-1.0 if s < -1.0 else s)
    return math.atan2(-rm[2, 1], -rm[2, 2]), math.asin(s), math.atan2(-rm[1, 0], rm[0, 0])


@njit(cache=True)
def quat_to_matrix(qw: float, qx: float, qy: float, qz: float) -> np.ndarray:
    """Rotation matrix of a unit quaternion (scalar first)."""
    r = np.empty((3, 3))
    r[0, 0] = 1.0 - 2.0 * (qy * qy + qz * qz)
    r[0, 1] = 2.0 * (qx * qy - qw * qz)
    r[0, 2] = 2.0 * (qx * qz + qw * qy)
    r[1, 0] = 2.0 * (qx * qy + qw * qz)
    r[1, 1] = 1.0 - 2.0 * (qx * qx + qz * qz)
    r[1, 2] = 2.0 * (qy * qz - qw * qx)
    r[2, 0] = 2.0 * (qx * qz - qw * qy)
    r[2, 1] = 2.0 * (qy * qz + qw * qx)
    r[2, 2] = 1.0 - 2.0 * (qx * qx + qy * qy)
    return r


@njit(cache=True)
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


@njit(cache=True)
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


@njit(cache=True)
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


@njit(cache=True)
def euler_rates_to_body(
    roll: float, pitch: float, roll_rate: float, pitch_rate: float, yaw_rate: float
) -> tuple[float, float, float]:
    """Body rates (p, q, r) of 3-2-1 Euler-angle rates."""
    sr, cr = math.sin(roll), math.cos(roll)
    sp, cp = math.sin(pitch), math.cos(pitch)
    return (
        roll_rate - yaw_rate * sp,
        pitch_rate * cr + yaw_rate * sr * cp,
        -pitch_rate * sr + yaw_rate * cr * cp,
    )


@njit(cache=True)
def wrap_angle(a: float) -> float:
    """Angle wrapped to [-pi, pi)."""
    return (a + math.pi) % (2.0 * math.pi) - math.pi
