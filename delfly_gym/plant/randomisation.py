"""Domain randomisation: each episode's airframe drawn around the nominal one."""

from __future__ import annotations

import math

import numpy as np

from .aero import AERO_FIELDS, ROLL_BIAS, YAW_BIAS
from .dynamics import P, derive_plant

# The aero coefficients perturbed (relative std 10 % at scale 1).
RANDOMISED_AERO = tuple(
    i
    for i, n in enumerate(AERO_FIELDS)
    if n.startswith(("thrust_f2", "normal_", "axial", "side", "pitch_", "yaw_rudder", "yaw_fin", "roll_dihedral"))
    and n not in ("normal_speed_exponent", "normal_aoa_saturation", "pitch_offset_nm")
)
_AERO_INDEX = list(RANDOMISED_AERO)


def randomise_airframe(
    scale: float,
    rng: np.random.Generator,
    plant: np.ndarray,
    aero: np.ndarray,
    nominal_mass_kg: float,
    physics_dt_s: float,
    control_dt_s: float,
) -> float:
    """Perturb one vehicle's plant and aero rows in place (they hold the nominal values on
    entry) with ``scale`` x the default spreads, drawing from ``rng``; returns its mass (kg).

    Spreads at scale 1 (normal, clipped): aero coefficients 10 % (to 0.5-1.5x), roll and yaw
    moment biases 1e-4 / 5e-5 N m, mass 5 % (0.8-1.2x), drive gain 3 % (0.85-1.15x), elevator
    and rudder trims 1.5 deg, servo and motor lags 20 % (0.5-1.5x).
    """
    n_aero = len(_AERO_INDEX)
    z = rng.standard_normal(n_aero + 8)
    aero[_AERO_INDEX] *= np.clip(1.0 + 0.1 * scale * z[:n_aero], 0.5, 1.5)
    aero[ROLL_BIAS] += 1e-4 * scale * z[n_aero]
    aero[YAW_BIAS] += 5e-5 * scale * z[n_aero + 1]
    mass_kg = nominal_mass_kg * float(np.clip(1.0 + 0.05 * scale * z[n_aero + 2], 0.8, 1.2))
    plant[P["drive_gain_hz_per_pct_v"]] *= float(np.clip(1.0 + 0.03 * scale * z[n_aero + 3], 0.85, 1.15))
    plant[P["elevator_trim_rad"]] += math.radians(1.5) * scale * z[n_aero + 4]
    plant[P["rudder_trim_rad"]] += math.radians(1.5) * scale * z[n_aero + 5]
    plant[P["servo_lag_s"]] *= float(np.clip(1.0 + 0.2 * scale * z[n_aero + 6], 0.5, 1.5))
    plant[P["motor_lag_s"]] *= float(np.clip(1.0 + 0.2 * scale * z[n_aero + 7], 0.5, 1.5))
    derive_plant(plant, physics_dt_s, control_dt_s)
    return mass_kg
