"""Fit the quasi-steady force coefficients to the paper's tables and write the shipped JSON.

Run ``python -m delfly_gym.plant.fit`` (a second or two). Targets, in the order of the printed
residuals:

* the flying airframe's free-flight trim pitch at 0.8 / 1.2 / 2.0 / 2.4 m/s (steady-state table);
* its flap frequency at 2.0 and 2.4 m/s (12.1 and 12.0 Hz, PIV section) and at 0.8 and 1.2 m/s
  (14.58 and 13.28 Hz: the mean measured flap frequency in the steady segments of the July 2016
  flight logs, :data:`LOG_FLAP_FREQUENCY_HZ`);
* the clamped airframe's trim throttle at 0.8 / 1.2 / 2.5 m/s (aero-derivative table; a soft target,
  since that is another airframe);
* the clamped airframe's force derivatives at 0.8 / 1.2 / 2.5 m/s, each scaled by its tolerance
  (50 % or 1.5 mN, whichever is looser) and penalised steeply beyond 80 % of it;
* the decoded firmware trim pitch and throttle at 0.4 and 5.0 m/s, loosely, to keep the
  envelope sensible (flyable within 100 % throttle up to 5 m/s);
* the flying airframe's steady speed response to pitch at 0.8 m/s, ``dV/dTheta = -(dF_F/dTheta)
  / (dF_F/dV)`` = -0.0175 m/s per deg (:data:`LOG_SPEED_PER_PITCH`): the July 2016 flight logs'
  0.5 m x steps (their 37-42 % overshoot and 18 s second swing pin the fore/aft loop's plant
  gain, 0.07 s of velocity per m/s^2 of commanded acceleration, against the clamped
  airframe's model that the controller inverts).

All trims are solved at :data:`CALIBRATION_VOLTAGE_V`, a loaded mid-flight cell.
"""

from __future__ import annotations

import argparse
import json
import math
from pathlib import Path

import numpy as np
from scipy.optimize import least_squares

from ..paper import PAPER
from .aero import AERO_FIELDS, FITTED_PARAMS_PATH, AeroParams, longitudinal_forces
from .drive import DriveParams
from .trim import Trim, force_derivatives, solve_trim

CALIBRATION_VOLTAGE_V = 3.7
MASS_KG = PAPER.mass_kg

# name: (initial guess, lower bound, upper bound); the bounds keep every physical sign.
FIT_PARAMETERS: dict[str, tuple[float, float, float]] = {
    "thrust_f2_n_per_hz2": (5e-4, 0.0, 1e-2),
    "thrust_f1_n_per_hz": (1e-2, -0.1, 0.1),
    "thrust_inflow_n_per_hz_mps": (1e-3, 0.0, 5e-2),
    "axial_drag_n_per_mps2": (5e-3, 0.0, 0.1),
    "normal_flap_n_per_hz_mps": (2e-3, 0.0, 5e-2),
    "normal_speed_max_n_per_mps": (0.16, 0.0, 1.0),
    "normal_speed_knee_mps": (0.8, 0.2, 3.0),
    "normal_speed_exponent": (2.0, 1.0, 6.0),
    "normal_aoa_saturation": (0.3, 0.0, 0.95),
}
LIT_TRIM_PITCH_DEG = {0.4: 74.4, 5.0: 11.9}
LIT_TRIM_THROTTLE_PCT = {0.4: 90.3, 5.0: 71.4}
# the July 2016 flight logs (``python -m delfly_gym.flightlogs summary``): four flights at 0.8 m/s
# (14.53 / 14.59 / 14.59 / 14.66 Hz), one at 1.2 m/s (13.28 Hz)
LOG_FLAP_FREQUENCY_HZ = {0.8: 14.58, 1.2: 13.28}
# (tunnel speed m/s, m/s per deg, tolerance): the logged x steps at 0.8 m/s
LOG_SPEED_PER_PITCH = (0.8, -0.0175, 0.0015)
N_RESIDUALS = 28


def speed_per_pitch(trim: Trim, ap: np.ndarray) -> float:
    """The steady change of airspeed per degree of pitch at a trim (m/s per deg), at constant
    flap frequency: ``-(dF_F/dTheta) / (dF_F/dV)`` by central differences."""
    v, th, f = trim.wind_speed_mps, trim.pitch_rad, trim.flap_hz
    d_th, d_v = math.radians(0.5), 0.02
    df_dth = (longitudinal_forces(v, th + d_th, f, ap)[0] - longitudinal_forces(v, th - d_th, f, ap)[0]) / 1.0
    df_dv = (longitudinal_forces(v + d_v, th, f, ap)[0] - longitudinal_forces(v - d_v, th, f, ap)[0]) / (2.0 * d_v)
    # the forward force F_F points against the wind (upstream): more airspeed, more drag
    return -df_dth / df_dv


def derivative_tolerance(paper_value: float) -> float:
    """The acceptance band of a force derivative: 50 % or 1.5 mN, whichever is looser."""
    return max(0.5 * abs(paper_value), 1.5)


def _residuals(x: np.ndarray, base: np.ndarray, idx: list[int], drive: DriveParams) -> np.ndarray:
    ap = base.copy()
    ap[idx] = x
    speeds = sorted({*PAPER.trim_pitch_deg, *PAPER.clamped_trim_throttle_pct, *LIT_TRIM_PITCH_DEG})
    try:
        trims = {v: solve_trim(v, ap, MASS_KG, CALIBRATION_VOLTAGE_V, drive) for v in speeds}
    except RuntimeError:
        return np.full(N_RESIDUALS, 1e3)
    r: list[float] = []
    for v, target in PAPER.trim_pitch_deg.items():
        r.append((math.degrees(trims[v].pitch_rad) - target) / 0.5)
    for v, target in {**PAPER.flap_frequency_hz, **LOG_FLAP_FREQUENCY_HZ}.items():
        r.append((trims[v].flap_hz - target) / 0.1)
    for v, target in PAPER.clamped_trim_throttle_pct.items():
        r.append((trims[v].throttle_pct - target) / 5.0)
    for v, targets in PAPER.force_derivatives.items():
        for got, want in zip(force_derivatives(trims[v], ap, drive), targets, strict=True):
            e = (got - want) / derivative_tolerance(want)
            r.append(e + 6.0 * math.copysign(max(abs(e) - 0.8, 0.0), e))
    for v, target in LIT_TRIM_PITCH_DEG.items():
        r.append((math.degrees(trims[v].pitch_rad) - target) / 5.0)
    for v, target in LIT_TRIM_THROTTLE_PCT.items():
        r.append((trims[v].throttle_pct - target) / 10.0)
    v, target, tol = LOG_SPEED_PER_PITCH
    r.append((speed_per_pitch(trims[v], ap) - target) / tol)
    return np.asarray(r)


def fit(drive: DriveParams | None = None) -> tuple[AeroParams, np.ndarray]:
    """Least-squares fit of :data:`FIT_PARAMETERS`; returns the parameters and the residuals."""
    drive = drive or DriveParams()
    base = AeroParams().to_array()
    names = list(FIT_PARAMETERS)
    idx = [AERO_FIELDS.index(n) for n in names]
    x0 = np.array([FIT_PARAMETERS[n][0] for n in names])
    lb = np.array([FIT_PARAMETERS[n][1] for n in names])
    ub = np.array([FIT_PARAMETERS[n][2] for n in names])
    sol = least_squares(_residuals, x0, bounds=(lb, ub), x_scale=np.abs(x0) + 1e-4, args=(base, idx, drive))
    values = dict(zip(names, (float(v) for v in sol.x), strict=True))
    import dataclasses

    return dataclasses.replace(AeroParams(), **values), sol.fun


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--output", type=Path, default=FITTED_PARAMS_PATH)
    args = parser.parse_args(argv)
    params, residuals = fit()
    fitted = {n: getattr(params, n) for n in FIT_PARAMETERS}
    args.output.write_text(
        json.dumps(
            {
                "generated_by": "python -m delfly_gym.plant.fit",
                "calibration_voltage_v": CALIBRATION_VOLTAGE_V,
                "params": fitted,
                "residuals": [round(float(v), 4) for v in residuals],
            },
            indent=2,
        )
        + "\n"
    )
    print("fitted force coefficients:")
    for n, v in fitted.items():
        print(f"  {n:32s} {v: .6g}")
    print("residuals (scaled to their tolerance, see the module docstring):")
    print("  " + " ".join(f"{v:+.2f}" for v in residuals))
    print(f"wrote {args.output}")


if __name__ == "__main__":
    main()
