"""Steady flight (trim) of the model: the pitch, flap frequency, throttle and elevator that hold
position in a horizontal stream, and the force derivatives around it."""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from .aero import (
    PITCH_ELEVATOR,
    TAIL_INDUCED,
    aero_wrench,
    longitudinal_forces,
)
from .drive import DriveParams, throttle_for_frequency

GRAVITY_MPS2 = 9.81


@dataclass(frozen=True)
class Trim:
    """A trimmed steady flight at one tunnel speed (SI, angles in rad)."""

    wind_speed_mps: float
    pitch_rad: float
    flap_hz: float
    throttle_pct: float
    elevator_rad: float
    voltage_v: float
    mass_kg: float


def solve_trim(
    wind_speed_mps: float,
    ap: np.ndarray,
    mass_kg: float,
    voltage_v: float,
    drive: DriveParams,
    pitch_guess_rad: float | None = None,
    flap_guess_hz: float = 13.0,
) -> Trim:
    """Solve F_F = 0 and F_L = m g for pitch and flap frequency (Newton, finite-difference
    Jacobian), then the elevator deflection that zeroes the pitching moment.

    Raises:
        RuntimeError: when no trim exists (e.g. coefficients without enough thrust).
    """
    weight = mass_kg * GRAVITY_MPS2
    theta = pitch_guess_rad if pitch_guess_rad is not None else math.radians(max(10.0, 80.0 - 25.0 * wind_speed_mps))
    f = flap_guess_hz
    for _ in range(60):
        ff, fl = longitudinal_forces(wind_speed_mps, theta, f, ap)
        r0, r1 = ff, fl - weight
        if abs(r0) < 1e-10 and abs(r1) < 1e-10:
            break
        h_t, h_f = 1e-6, 1e-5
        ff_t, fl_t = longitudinal_forces(wind_speed_mps, theta + h_t, f, ap)
        ff_f, fl_f = longitudinal_forces(wind_speed_mps, theta, f + h_f, ap)
        j = np.array([[(ff_t - ff) / h_t, (ff_f - ff) / h_f], [(fl_t - fl) / h_t, (fl_f - fl) / h_f]])
        try:
            step = np.linalg.solve(j, [-r0, -r1])
        except np.linalg.LinAlgError as exc:
            raise RuntimeError(f"singular trim Jacobian at V={wind_speed_mps}") from exc
        scale = min(1.0, 0.3 / max(abs(step[0]), 1e-12), 3.0 / max(abs(step[1]), 1e-12))
        theta += scale * step[0]
        f += scale * step[1]
        theta = min(max(theta, 0.0), 0.5 * math.pi)
        f = max(f, 0.1)
    else:
        raise RuntimeError(f"trim did not converge at V={wind_speed_mps} m/s")
    ff, fl = longitudinal_forces(wind_speed_mps, theta, f, ap)
    if abs(ff) > 1e-6 or abs(fl - weight) > 1e-6:
        raise RuntimeError(f"no trim at V={wind_speed_mps} m/s (residual {ff:.2e}, {fl - weight:.2e})")
    u = wind_speed_mps * math.cos(theta)
    w = wind_speed_mps * math.sin(theta)
    _, _, _, _, my0, _ = aero_wrench(u, 0.0, w, 0.0, 0.0, 0.0, f, 0.0, 0.0, 0.0, 0.0, ap)
    v_tail = max(u, 0.0) + ap[TAIL_INDUCED] * f
    elevator = -my0 / (ap[PITCH_ELEVATOR] * v_tail * v_tail)
    return Trim(
        wind_speed_mps=wind_speed_mps,
        pitch_rad=theta,
        flap_hz=f,
        throttle_pct=throttle_for_frequency(f, voltage_v, drive),
        elevator_rad=elevator,
        voltage_v=voltage_v,
        mass_kg=mass_kg,
    )


def force_derivatives(trim: Trim, ap: np.ndarray, drive: DriveParams) -> np.ndarray:
    """``[dF_F/dTheta, dF_F/dT, dF_L/dTheta, dF_L/dT]`` at the trim, in mN/deg and mN/%.

    Central finite differences of the model's forces in pitch and in throttle (through the drive
    map at the trim's battery voltage), as the paper's clamped-airframe experiment measured them.
    """
    v, th, f = trim.wind_speed_mps, trim.pitch_rad, trim.flap_hz
    d_theta = math.radians(0.5)
    d_throttle = 0.5
    df = drive.gain_hz_per_pct_v * trim.voltage_v * d_throttle
    ffp, flp = longitudinal_forces(v, th + d_theta, f, ap)
    ffm, flm = longitudinal_forces(v, th - d_theta, f, ap)
    ffpf, flpf = longitudinal_forces(v, th, f + df, ap)
    ffmf, flmf = longitudinal_forces(v, th, f - df, ap)
    to_mn_per_deg = 1e3 / (2.0 * math.degrees(d_theta))
    to_mn_per_pct = 1e3 / (2.0 * d_throttle)
    return np.array(
        [
            (ffp - ffm) * to_mn_per_deg,
            (ffpf - ffmf) * to_mn_per_pct,
            (flp - flm) * to_mn_per_deg,
            (flpf - flmf) * to_mn_per_pct,
        ]
    )
