"""The paper's controller tables as data: the loop gains per tunnel speed and the clamped
airframe's equilibria and force derivatives (the speed-thrust block's feed-forward model).

The paper prints the bottom-right entry of its matrix A as dF_F/dT; it is dF_L/dT (the table's
column heading), and that is what is used here.

Between tabulated speeds:

* gains: the paper selected a set by hand for the tunnel set-point; :func:`paper_gains` takes the
  0.8 m/s column below 1.0 m/s, the 1.2 m/s column from 1.0 to 1.6 m/s, and the high-speed column
  from 1.6 m/s;
* the clamped-airframe model: equilibria and derivatives are interpolated linearly in V_W between
  0.8, 1.2 and 2.5 m/s and held constant outside that range.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from delfly_gym.paper import PAPER

LOW_SPEED_SPLIT_MPS = 1.0
HIGH_SPEED_SPLIT_MPS = 1.6


@dataclass(frozen=True)
class CascadeGains:
    """Guidance and speed-thrust gains of the paper's table (SI per-m and per-m/s; gamma in 1/s^2)."""

    k_px: float
    k_dx: float
    k_py: float
    k_iy: float
    k_dy: float
    k_pz: float
    k_dz: float
    k_pv: float
    k_iv: float
    k_pf: float
    k_if: float
    gamma: float


def paper_gains(wind_speed_mps: float) -> CascadeGains:
    """The paper's gain column for a tunnel speed (see the module docstring for the rule)."""
    g = PAPER.raw["table_gains"]
    column = (
        "0.8" if wind_speed_mps < LOW_SPEED_SPLIT_MPS else ("1.2" if wind_speed_mps < HIGH_SPEED_SPLIT_MPS else "high")
    )
    st_column = "high" if column == "high" else "low"
    guid = {k: float(v[column]) for k, v in g["guidance"].items()}
    st = {k: float(v[st_column]) for k, v in g["speed_thrust"].items()}
    return CascadeGains(**guid, **st)


@dataclass(frozen=True)
class ClampedModel:
    """The clamped airframe's linear force model at one tunnel speed.

    Attributes:
        pitch0_deg, throttle0_pct: equilibrium pitch and throttle.
        a_matrix: ``[[dF_F/dTheta, dF_F/dT], [dF_L/dTheta, dF_L/dT]]`` in mN/deg and mN/%.
    """

    wind_speed_mps: float
    pitch0_deg: float
    throttle0_pct: float
    a_matrix: np.ndarray

    def feedforward(self, accel_forward_mps2: float, accel_up_mps2: float, mass_g: float) -> tuple[float, float]:
        """``[Theta, T] = [Theta0, T0] + m A^-1 [dV/dt, d2H/dt2]`` (deg, %); g x m/s^2 = mN."""
        d = mass_g * np.linalg.solve(self.a_matrix, [accel_forward_mps2, accel_up_mps2])
        return self.pitch0_deg + float(d[0]), self.throttle0_pct + float(d[1])


def clamped_model(wind_speed_mps: float) -> ClampedModel:
    """The clamped-airframe model interpolated at a tunnel speed."""
    speeds = sorted(PAPER.force_derivatives)
    v = float(np.clip(wind_speed_mps, speeds[0], speeds[-1]))
    pitch0 = np.interp(v, speeds, [PAPER.clamped_trim_pitch_deg[s] for s in speeds])
    throttle0 = np.interp(v, speeds, [PAPER.clamped_trim_throttle_pct[s] for s in speeds])
    entries = [np.interp(v, speeds, [PAPER.force_derivatives[s][i] for s in speeds]) for i in range(4)]
    return ClampedModel(
        wind_speed_mps=wind_speed_mps,
        pitch0_deg=float(pitch0),
        throttle0_pct=float(throttle0),
        a_matrix=np.array([[entries[0], entries[1]], [entries[2], entries[3]]]),
    )
