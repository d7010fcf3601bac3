"""Quasi-steady, cycle-averaged flapping-wing aerodynamics of the DelFly II, plus the flapping harmonic.

All quantities are SI and expressed in the body frame ``f`` (x_f to the nose along the fuselage,
y_f starboard, z_f opposite the vertical fin). The inputs are the body's velocity *relative to the
air* (so a vehicle holding position in a tunnel blowing at ``V_W`` sees ``u = V_W cos(Theta)``,
``w = V_W sin(Theta)``), its body rates, the flap frequency and phase, and the control-surface
deflections. The output is the aerodynamic wrench about the centre of gravity.

Model (each coefficient keeps its physical sign; see :class:`AeroParams`):

* flapping thrust along +x_f: ``X_T = max(k2 f^2 + k1 f - k_in f u, 0)`` (inflow through the wing
  disc reduces it), plus fuselage drag ``-d_x V u``;
* normal force opposing the cross-flow ``w``:
  ``Z = -(n_f f + n_inf (1 - exp(-(V/V_k)^p))) w (1 - kappa sin^2 alpha)``, the flapping
  counter-force plus a wing/tail normal-force coefficient that builds up with speed (the only
  speed-dependent coefficient; smooth, monotone, bounded), saturating at high angle of attack
  ``alpha`` (``kappa < 1`` keeps it opposing the cross-flow);
* side force opposing the sideslip ``v``: ``Y = -(y_f f + y_V V) v``;
* tail moments in the tail flow ``V_t = max(u, 0) + k_i f`` (free stream plus the wing wake):
  elevator ``m_e V_t^2 delta_e`` and rudder ``n_r V_t^2 delta_r``;
* pitch static stability ``-(m_t V_t - m_w V) w`` that weakens with speed (tail stabilises, wings
  destabilise); directional (fin) stability ``+n_v V v`` in the free stream (the body-fixed wing
  wake carries no information on the stream's direction); dihedral roll stiffness
  ``-(l_f f + l_V V) v`` (sideslip rolls the vehicle away, so a rudder-induced bank turns into a
  heading change); rate damping growing with flap frequency in every axis;
* the flapping harmonic (body rocking): pitch moment ``r_m X_T (sin(phi + delta_m) + r_2 sin(2 phi))``,
  force ripples ``r_x X_T sin(2 phi)`` along x_f and ``r_z X_T sin(phi)`` along z_f, and a roll
  moment ``r_l X_T sin(phi)`` about the fuselage axis (the left and right wing pairs of the
  hand-built drive do not beat exactly alike); ``delta_m`` (``rock_pitch_phase_rad``, default 0)
  sets the pitch rocking's phase against the roll rocking and the autopilot board's rocking on
  its mount, which move with ``sin phi``;
* airframe imperfections as constant roll and yaw moments (a slightly twisted tail).
"""

from __future__ import annotations

import dataclasses
import json
import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from numba import njit

from .checks import check_number_fields

AERO_FIELDS: tuple[str, ...] = (
    "thrust_f2_n_per_hz2",
    "thrust_f1_n_per_hz",
    "thrust_inflow_n_per_hz_mps",
    "axial_drag_n_per_mps2",
    "normal_flap_n_per_hz_mps",
    "normal_speed_max_n_per_mps",
    "normal_speed_knee_mps",
    "normal_speed_exponent",
    "normal_aoa_saturation",
    "side_flap_n_per_hz_mps",
    "side_speed_n_per_mps2",
    "tail_induced_mps_per_hz",
    "pitch_elevator_nm_per_mps2_rad",
    "pitch_tail_stability_nm_per_mps2",
    "pitch_wing_destability_nm_per_mps2",
    "pitch_offset_nm",
    "pitch_damping_nms",
    "pitch_damping_flap_nms_per_hz",
    "yaw_rudder_nm_per_mps2_rad",
    "yaw_fin_stability_nm_per_mps2",
    "yaw_damping_nms",
    "yaw_damping_flap_nms_per_hz",
    "roll_dihedral_speed_nm_per_mps2",
    "roll_dihedral_flap_nm_per_hz_mps",
    "roll_damping_nms",
    "roll_damping_flap_nms_per_hz",
    "rock_pitch_arm_m",
    "rock_second_harmonic",
    "rock_force_x",
    "rock_force_z",
    "rock_roll_arm_m",
    "roll_moment_bias_nm",
    "yaw_moment_bias_nm",
    "rock_pitch_phase_rad",
)
"""The parameters in the kernels' array order; :meth:`AeroParams.to_array` appends the cosine and
sine of ``rock_pitch_phase_rad`` (:data:`ROCK_PITCH_COS`, :data:`ROCK_PITCH_SIN`)."""
(
    THRUST_F2,
    THRUST_F1,
    THRUST_INFLOW,
    AXIAL_DRAG,
    NORMAL_FLAP,
    NORMAL_SPEED_MAX,
    NORMAL_SPEED_KNEE,
    NORMAL_SPEED_EXP,
    NORMAL_AOA_SAT,
    SIDE_FLAP,
    SIDE_SPEED,
    TAIL_INDUCED,
    PITCH_ELEVATOR,
    PITCH_TAIL_STAB,
    PITCH_WING_DESTAB,
    PITCH_OFFSET,
    PITCH_DAMP,
    PITCH_DAMP_FLAP,
    YAW_RUDDER,
    YAW_FIN_STAB,
    YAW_DAMP,
    YAW_DAMP_FLAP,
    ROLL_DIHEDRAL_SPEED,
    ROLL_DIHEDRAL_FLAP,
    ROLL_DAMP,
    ROLL_DAMP_FLAP,
    ROCK_PITCH_ARM,
    ROCK_SECOND,
    ROCK_FORCE_X,
    ROCK_FORCE_Z,
    ROCK_ROLL_ARM,
    ROLL_BIAS,
    YAW_BIAS,
    ROCK_PITCH_PHASE,
) = range(len(AERO_FIELDS))
ROCK_PITCH_COS, ROCK_PITCH_SIN = len(AERO_FIELDS), len(AERO_FIELDS) + 1
N_AERO = len(AERO_FIELDS) + 2

FITTED_PARAMS_PATH = Path(__file__).with_name("data") / "aero_params.json"


@dataclass(frozen=True)
class AeroParams:
    """Coefficients of the quasi-steady model (SI units; the unit is part of each name).

    The force coefficients are fitted by ``python -m delfly_gym.plant.fit`` and shipped in
    ``plant/data/aero_params.json``; load them with :meth:`AeroParams.fitted`. The moment
    coefficients are physical estimates from the DelFly II tail geometry (tail area ~6e-3 m^2,
    tail arm ~0.15 m, lift slope ~2.5 /rad) and are documented in the README.
    """

    thrust_f2_n_per_hz2: float = 0.0
    thrust_f1_n_per_hz: float = 0.016
    thrust_inflow_n_per_hz_mps: float = 0.0
    axial_drag_n_per_mps2: float = 0.005
    normal_flap_n_per_hz_mps: float = 0.002
    normal_speed_max_n_per_mps: float = 0.16
    normal_speed_knee_mps: float = 0.8
    normal_speed_exponent: float = 2.0
    normal_aoa_saturation: float = 0.0
    side_flap_n_per_hz_mps: float = 0.002
    side_speed_n_per_mps2: float = 0.01
    tail_induced_mps_per_hz: float = 0.18
    pitch_elevator_nm_per_mps2_rad: float = 8.0e-4
    pitch_tail_stability_nm_per_mps2: float = 1.35e-3
    pitch_wing_destability_nm_per_mps2: float = 2.2e-3
    pitch_offset_nm: float = 8.0e-4
    pitch_damping_nms: float = 4.0e-4
    pitch_damping_flap_nms_per_hz: float = 6.0e-5
    yaw_rudder_nm_per_mps2_rad: float = 6.0e-4
    yaw_fin_stability_nm_per_mps2: float = 6.0e-4
    yaw_damping_nms: float = 9.8e-4
    yaw_damping_flap_nms_per_hz: float = 1.3e-4
    roll_dihedral_speed_nm_per_mps2: float = 6.0e-4
    roll_dihedral_flap_nm_per_hz_mps: float = 1.0e-4
    roll_damping_nms: float = 1.5e-4
    roll_damping_flap_nms_per_hz: float = 2.0e-5
    rock_pitch_arm_m: float = 0.145
    rock_second_harmonic: float = 0.3
    rock_force_x: float = 0.3
    rock_force_z: float = 0.15
    rock_roll_arm_m: float = 0.063
    roll_moment_bias_nm: float = 0.0
    yaw_moment_bias_nm: float = 0.0
    rock_pitch_phase_rad: float = 0.0

    def __post_init__(self) -> None:
        check_number_fields(self)
        for f in dataclasses.fields(self):
            value = getattr(self, f.name)
            if not math.isfinite(value):
                raise ValueError(f"AeroParams.{f.name} must be finite, got {value!r}")
            if f.name in _SIGNED_FIELDS:
                continue
            if value < 0.0:
                raise ValueError(f"AeroParams.{f.name} must be >= 0 (physical sign), got {value!r}")
        if not self.normal_aoa_saturation < 1.0:
            raise ValueError("AeroParams.normal_aoa_saturation must be < 1")
        if self.normal_speed_knee_mps <= 0.0:
            raise ValueError("AeroParams.normal_speed_knee_mps must be > 0")
        if not abs(self.rock_pitch_phase_rad) <= math.pi:
            raise ValueError(f"AeroParams.rock_pitch_phase_rad must be in [-pi, pi], got {self.rock_pitch_phase_rad!r}")

    def to_array(self) -> np.ndarray:
        """The parameters packed in :data:`AERO_FIELDS` order, then the cosine and sine of the
        pitch rocking's phase (:data:`N_AERO` entries), for the compiled kernels."""
        phase = self.rock_pitch_phase_rad
        return np.array([*(getattr(self, n) for n in AERO_FIELDS), math.cos(phase), math.sin(phase)], dtype=np.float64)

    @classmethod
    def fitted(cls, path: Path | str | None = None) -> AeroParams:
        """The shipped parameters fitted to the paper's tables (or those in ``path``)."""
        p = Path(path) if path is not None else FITTED_PARAMS_PATH
        data = json.loads(p.read_text())
        return dataclasses.replace(cls(), **data["params"])


# thrust_f1 may be negative (a thrust threshold); the biases, the pitch offset, the roll
# rocking's arm (its phase) and the pitch rocking's phase carry a sign.
_SIGNED_FIELDS = frozenset(
    {
        "thrust_f1_n_per_hz",
        "pitch_offset_nm",
        "roll_moment_bias_nm",
        "yaw_moment_bias_nm",
        "rock_roll_arm_m",
        "rock_pitch_phase_rad",
    }
)


@njit(cache=True, error_model="numpy", inline="always")
def flapping_thrust_row(u: float, flap_hz: float, ap: np.ndarray, b: int) -> float:
    """:func:`flapping_thrust` with the parameters in row ``b`` of a (B, N_AERO) array."""
    t = ap[b, THRUST_F2] * flap_hz * flap_hz + ap[b, THRUST_F1] * flap_hz - ap[b, THRUST_INFLOW] * flap_hz * u
    return t if t > 0.0 else 0.0


@njit(cache=True, error_model="numpy", inline="always")
def normal_force_coefficient_row(airspeed: float, flap_hz: float, ap: np.ndarray, b: int) -> float:
    """:func:`normal_force_coefficient` with the parameters in row ``b``."""
    x = airspeed / ap[b, NORMAL_SPEED_KNEE]
    build_up = 1.0 - math.exp(-(x ** ap[b, NORMAL_SPEED_EXP])) if x > 0.0 else 0.0
    return ap[b, NORMAL_FLAP] * flap_hz + ap[b, NORMAL_SPEED_MAX] * build_up


@njit(cache=True, error_model="numpy", inline="always")
def aero_wrench_row(
    u: float,
    v: float,
    w: float,
    p: float,
    q: float,
    r: float,
    flap_hz: float,
    sin_phase: float,
    cos_phase: float,
    elevator_rad: float,
    rudder_rad: float,
    rocking: float,
    ap: np.ndarray,
    b: int,
) -> tuple[float, float, float, float, float, float]:
    """:func:`aero_wrench` with the parameters in row ``b`` of a (B, N_AERO) array and the sine
    and cosine of the flap phase (the kernel's form: no per-vehicle array view, the phase's
    trigonometry shared with the IMU mount's rocking)."""
    airspeed = math.sqrt(u * u + v * v + w * w)
    thrust = flapping_thrust_row(u, flap_hz, ap, b)
    fx = thrust - ap[b, AXIAL_DRAG] * airspeed * u
    fy = -(ap[b, SIDE_FLAP] * flap_hz + ap[b, SIDE_SPEED] * airspeed) * v
    sin2_aoa = w * w / (airspeed * airspeed) if airspeed > 1e-9 else 0.0
    fz = -normal_force_coefficient_row(airspeed, flap_hz, ap, b) * w * (1.0 - ap[b, NORMAL_AOA_SAT] * sin2_aoa)

    u_pos = u if u > 0.0 else 0.0
    v_tail = u_pos + ap[b, TAIL_INDUCED] * flap_hz
    q_tail = v_tail * v_tail

    mx = (
        -(ap[b, ROLL_DIHEDRAL_FLAP] * flap_hz + ap[b, ROLL_DIHEDRAL_SPEED] * airspeed) * v
        - (ap[b, ROLL_DAMP] + ap[b, ROLL_DAMP_FLAP] * flap_hz) * p
        + ap[b, ROLL_BIAS]
    )
    my = (
        ap[b, PITCH_ELEVATOR] * q_tail * elevator_rad
        - (ap[b, PITCH_TAIL_STAB] * v_tail - ap[b, PITCH_WING_DESTAB] * airspeed) * w
        - (ap[b, PITCH_DAMP] + ap[b, PITCH_DAMP_FLAP] * flap_hz) * q
        + ap[b, PITCH_OFFSET]
    )
    mz = (
        ap[b, YAW_RUDDER] * q_tail * rudder_rad
        + ap[b, YAW_FIN_STAB] * airspeed * v
        - (ap[b, YAW_DAMP] + ap[b, YAW_DAMP_FLAP] * flap_hz) * r
        + ap[b, YAW_BIAS]
    )
    if rocking != 0.0:
        s1 = sin_phase
        s2 = 2.0 * s1 * cos_phase  # sin(2 phase)
        amp = rocking * thrust
        # sin(phase + delta_m) = sin(phase) cos(delta_m) + cos(phase) sin(delta_m)
        pitch_wave = s1 * ap[b, ROCK_PITCH_COS] + cos_phase * ap[b, ROCK_PITCH_SIN]
        my += amp * ap[b, ROCK_PITCH_ARM] * (pitch_wave + ap[b, ROCK_SECOND] * s2)
        mx += amp * ap[b, ROCK_ROLL_ARM] * s1
        fx += amp * ap[b, ROCK_FORCE_X] * s2
        fz += amp * ap[b, ROCK_FORCE_Z] * s1
    return fx, fy, fz, mx, my, mz


@njit(cache=True, error_model="numpy")
def flapping_thrust(u: float, flap_hz: float, ap: np.ndarray) -> float:
    """Cycle-averaged flapping thrust along +x_f (N) at axial airspeed ``u`` (m/s)."""
    return flapping_thrust_row(u, flap_hz, np.ascontiguousarray(ap).reshape(1, -1), 0)


@njit(cache=True, error_model="numpy")
def normal_force_coefficient(airspeed: float, flap_hz: float, ap: np.ndarray) -> float:
    """``N`` in ``Z = -N w`` (N per m/s): flapping counter-force plus the speed-built normal force."""
    return normal_force_coefficient_row(airspeed, flap_hz, np.ascontiguousarray(ap).reshape(1, -1), 0)


@njit(cache=True, error_model="numpy")
def aero_wrench(
    u: float,
    v: float,
    w: float,
    p: float,
    q: float,
    r: float,
    flap_hz: float,
    flap_phase_rad: float,
    elevator_rad: float,
    rudder_rad: float,
    rocking: float,
    ap: np.ndarray,
) -> tuple[float, float, float, float, float, float]:
    """Aerodynamic force (N) and moment (N m) about the CG in body axes.

    ``(u, v, w)`` is the body velocity relative to the air and ``(p, q, r)`` the body rates, all
    in frame f. ``rocking`` scales the flapping harmonic (0 gives the cycle average).
    """
    return aero_wrench_row(
        u,
        v,
        w,
        p,
        q,
        r,
        flap_hz,
        math.sin(flap_phase_rad),
        math.cos(flap_phase_rad),
        elevator_rad,
        rudder_rad,
        rocking,
        np.ascontiguousarray(ap).reshape(1, -1),
        0,
    )


@njit(cache=True, error_model="numpy")
def longitudinal_forces(airspeed: float, pitch_rad: float, flap_hz: float, ap: np.ndarray) -> tuple[float, float]:
    """Cycle-averaged forward force F_F (along x_w, against the wind) and lift F_L (up), in N.

    The body holds position in a horizontal stream of ``airspeed`` at pitch ``pitch_rad`` with no
    sideslip and no rates: the paper's clamped-airframe experiment, evaluated on the model.
    """
    c = math.cos(pitch_rad)
    s = math.sin(pitch_rad)
    fx, _, fz, _, _, _ = aero_wrench(airspeed * c, 0.0, airspeed * s, 0.0, 0.0, 0.0, flap_hz, 0.0, 0.0, 0.0, 0.0, ap)
    return fx * c + fz * s, fx * s - fz * c
