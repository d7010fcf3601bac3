"""The plant beside the paper: ``python -m delfly_gym.calibration [--json]``.

Every simulated figure is measured on the plant itself: trims are solved on the model's forces,
force derivatives are finite differences around the model's own trim, and the rocking amplitude
is measured on a simulated MuJoCo flight (pitch held by the on-board loop, every other
disturbance off), as the fundamental of the pitch at the flap frequency.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
from dataclasses import asdict, dataclass

import numpy as np

from .paper import PAPER
from .plant.aero import FITTED_PARAMS_PATH, AeroParams
from .plant.drive import DriveParams
from .plant.fit import (
    CALIBRATION_VOLTAGE_V,
    LOG_FLAP_FREQUENCY_HZ,
    LOG_SPEED_PER_PITCH,
    derivative_tolerance,
    speed_per_pitch,
)
from .plant.simulator import PlantConfig, TunnelSimulator
from .plant.trim import force_derivatives, solve_trim

DERIVATIVE_NAMES = ("dF_F/dTheta [mN/deg]", "dF_F/dT [mN/%]", "dF_L/dTheta [mN/deg]", "dF_L/dT [mN/%]")
ROCKING_BAND_DEG = (1.1, 1.7)
ENVELOPE_SPEEDS_MPS = tuple(np.round(np.arange(0.4, 5.0001, 0.1), 2))


@dataclass(frozen=True)
class CalibrationRow:
    """One figure of the plant beside the paper's."""

    quantity: str
    wind_speed_mps: float
    simulated: float
    paper: float | None
    tolerance: str
    passed: bool

    def __post_init__(self) -> None:
        object.__setattr__(self, "simulated", float(self.simulated))
        object.__setattr__(self, "passed", bool(self.passed))


def rocking_amplitude_deg(wind_speed_mps: float, duration_s: float = 4.0, seed: int = 0) -> tuple[float, float]:
    """Amplitude of the pitch oscillation at the flap frequency (deg) and of the pitch rate
    (deg/s) in trimmed flight with only the flapping harmonic on."""
    cfg = PlantConfig(
        wind_speed_mps=wind_speed_mps,
        control_rate_hz=120.0,
        physics_substeps=4,
        turbulence_intensity=0.0,
        lateral_gust_floor_mps=0.0,
        wind_drift=0.0,
        sensor_noise=0.0,
        battery=False,
        misalignment=0.0,
        fixed_voltage_v=CALIBRATION_VOLTAGE_V,
    )
    sim = TunnelSimulator(cfg)
    rng = np.random.default_rng(seed)
    sim.reset_vehicle(0, rng, exact_trim=True)
    n = int(duration_s * cfg.control_rate_hz)
    t = np.empty(n)
    pitch = np.empty(n)
    rate = np.empty(n)
    for k in range(n):
        sim.step()
        q = sim.summary()[0]
        t[k] = sim.sim_time_s()
        pitch[k] = q[7]
        rate[k] = q[10]
    keep = t > 1.0  # let the first transients settle
    f = sim.state[0, 1]
    w = 2.0 * math.pi * f * t[keep]
    basis = np.column_stack([np.ones(w.size), t[keep], np.sin(w), np.cos(w), np.sin(2 * w), np.cos(2 * w)])
    amp = []
    for y in (pitch[keep], rate[keep]):
        coef, *_ = np.linalg.lstsq(basis, y, rcond=None)
        amp.append(math.degrees(math.hypot(coef[2], coef[3])))
    return amp[0], amp[1]


def calibration_table(aero: AeroParams | None = None, drive: DriveParams | None = None) -> list[CalibrationRow]:
    """Every calibration figure, simulated beside the paper's (and the July 2016 flight logs'
    flap frequencies and fore/aft plant gain)."""
    aero = aero or AeroParams.fitted()
    drive = drive or DriveParams()
    ap = aero.to_array()
    mass = PAPER.mass_kg
    rows: list[CalibrationRow] = []

    def trim(v: float):
        return solve_trim(v, ap, mass, CALIBRATION_VOLTAGE_V, drive)

    for v, target in PAPER.trim_pitch_deg.items():
        got = math.degrees(trim(v).pitch_rad)
        rows.append(CalibrationRow("trim pitch [deg]", v, got, target, "+-2 deg", abs(got - target) <= 2.0))
    for v, target in PAPER.clamped_trim_throttle_pct.items():
        got = trim(v).throttle_pct
        rows.append(
            CalibrationRow("trim throttle [%] (clamped)", v, got, target, "+-10 pts", abs(got - target) <= 10.0)
        )
    for v, target in PAPER.flap_frequency_hz.items():
        got = trim(v).flap_hz
        rows.append(CalibrationRow("flap frequency [Hz]", v, got, target, "+-0.5 Hz", abs(got - target) <= 0.5))
    for v, target in LOG_FLAP_FREQUENCY_HZ.items():
        got = trim(v).flap_hz
        rows.append(
            CalibrationRow("flap frequency [Hz] (2016 logs)", v, got, target, "+-0.5 Hz", abs(got - target) <= 0.5)
        )
    v, target, tol = LOG_SPEED_PER_PITCH
    got = speed_per_pitch(trim(v), ap)
    rows.append(
        CalibrationRow(
            "speed per pitch [m/s/deg] (2016 logs)", v, got, target, f"+-{2 * tol:.4f}", abs(got - target) <= 2 * tol
        )
    )
    for v, targets in PAPER.force_derivatives.items():
        d = force_derivatives(trim(v), ap, drive)
        for name, got, want in zip(DERIVATIVE_NAMES, d, targets, strict=True):
            tol = derivative_tolerance(want)
            rows.append(CalibrationRow(name, v, float(got), want, f"+-{tol:.2f}", abs(got - want) <= tol))
    for v in (0.8, 1.2, 2.0, 2.4):
        pitch_amp, rate_amp = rocking_amplitude_deg(v)
        lo, hi = ROCKING_BAND_DEG
        rows.append(
            CalibrationRow("rocking pitch amplitude [deg]", v, pitch_amp, None, f"{lo}-{hi}", lo <= pitch_amp <= hi)
        )
        ok_rate = 0.85 * 115.0 <= rate_amp <= 1.15 * 160.0
        rows.append(
            CalibrationRow("rocking pitch-rate amplitude [deg/s]", v, rate_amp, None, "115-160 +-15 %", ok_rate)
        )
    # envelope: a trim at every speed, pitch falling smoothly, throttle within 0-100 %
    pitches, throttles = [], []
    ok = True
    for v in ENVELOPE_SPEEDS_MPS:
        try:
            t = trim(float(v))
        except RuntimeError:
            ok = False
            break
        pitches.append(math.degrees(t.pitch_rad))
        throttles.append(t.throttle_pct)
    if ok:
        dp = np.diff(pitches)
        ok = bool(
            np.all(dp < 0.0) and np.max(np.abs(np.diff(dp))) < 5.0 and 0.0 <= min(throttles) and max(throttles) <= 100.0
        )
    rows.append(
        CalibrationRow(
            "envelope 0.4-5 m/s: trim exists, pitch smooth and falling, throttle 0-100 %",
            0.0,
            float(ok),
            None,
            "all",
            ok,
        )
    )
    return rows


def format_table(rows: list[CalibrationRow]) -> str:
    lines = [f"{'quantity':<44} {'V_W':>5} {'sim':>9} {'target':>8} {'tolerance':>18}  ok", "-" * 94]
    for r in rows:
        digits = 4 if r.paper is not None and abs(r.paper) < 0.1 else 2
        paper = f"{r.paper:8.{digits}f}" if r.paper is not None else f"{'-':>8}"
        ok = "yes" if r.passed else "NO"
        lines.append(
            f"{r.quantity:<44.44} {r.wind_speed_mps:5.1f} {r.simulated:9.{digits}f} {paper} {r.tolerance:>18}  {ok}"
        )
    n_ok = sum(r.passed for r in rows)
    lines.append(f"{n_ok}/{len(rows)} within tolerance (trims at a loaded battery of {CALIBRATION_VOLTAGE_V} V)")
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description="Print the simulated DelFly beside the paper's figures.")
    parser.add_argument("--json", action="store_true", help="print JSON instead of a table")
    args = parser.parse_args(argv)
    rows = calibration_table()
    if args.json:
        print(json.dumps([asdict(r) for r in rows], indent=2))
    else:
        print(format_table(rows))
        fit = json.loads(FITTED_PARAMS_PATH.read_text())
        print("fit residuals of the shipped coefficients (scaled to tolerance; python -m delfly_gym.plant.fit):")
        print("  " + " ".join(f"{r:+.2f}" for r in fit["residuals"]))
    return 0 if all(r.passed for r in rows) else 1


if __name__ == "__main__":
    sys.exit(main())
