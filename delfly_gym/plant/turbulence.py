"""Dryden turbulence (MIL-F-8785C / MIL-HDBK-1797 forms) for the tunnel's open jet, discretised
exactly so that each gust component has variance ``sigma^2`` at any time step.

Frozen turbulence convected past the hovering vehicle at the tunnel speed ``V``:

* longitudinal ``H_u(s) = sigma sqrt(2 L / (pi V)) / (1 + (L/V) s)``;
* lateral and vertical ``H(s) = sigma sqrt(L / (pi V)) (1 + sqrt(3) (L/V) s) / (1 + (L/V) s)^2``.

The first-order filter is an Ornstein-Uhlenbeck process, ``x' = a x + sigma sqrt(1 - a^2) n`` with
``a = exp(-dt V / L)``. The second-order filter is put in state space, discretised by the matrix
exponential with Van Loan's method for the noise covariance, and its output row scaled so that the
stationary output variance is exactly ``sigma^2``.

The paper does not give the tunnel's turbulence. :data:`TUNNEL_TURBULENCE_INTENSITY` holds the
values calibrated (with the 0.5 m length scale and the 2 % mean-speed drift) so that the paper's
controller reproduces its measured flight precision (README, "Calibration"): 1.8 / 1.0 / 2.5 /
2.2 % at 0.8 / 1.2 / 2.0 / 2.4 m/s, linear in between and constant outside. The intensity is a
fitted parameter, not a measurement of the tunnel: it stands for everything unsteady that the
vehicle meets at its station and that scales with airspeed.
"""

from __future__ import annotations

import hashlib
import json
import math
import os
import tempfile
from dataclasses import dataclass
from importlib.util import find_spec
from pathlib import Path

import numba
import numpy as np
from numba import njit

# Layout of the discretised filter coefficients (shared by the lateral and vertical axes).
(TU_A, TU_S, T_PHI00, T_PHI01, T_PHI10, T_PHI11, T_L00, T_L10, T_L11, T_C0, T_C1, T_SIGMA_V, T_SIGMA_W) = range(13)
N_TURB_COEF = 13
N_TURB_STATE = 5  # u, (v1, v2), (w1, w2)


# (tunnel speed m/s, turbulence intensity) calibrated against the paper's steady-state table
TUNNEL_TURBULENCE_INTENSITY = ((0.8, 0.006), (1.2, 0.010), (2.0, 0.025), (2.4, 0.018))


def tunnel_turbulence_intensity(wind_speed_mps: float) -> float:
    """The calibrated turbulence intensity at a tunnel speed (linear between the calibrated
    speeds, constant outside)."""
    v, ti = zip(*TUNNEL_TURBULENCE_INTENSITY, strict=True)
    return float(np.interp(wind_speed_mps, v, ti))


@dataclass(frozen=True)
class DrydenDiscretisation:
    """Exact discrete-time Dryden filters for one tunnel speed, length scale and time step."""

    coefficients: np.ndarray  # (N_TURB_COEF,)
    stationary_cov_2nd: np.ndarray  # (2, 2) stationary state covariance of the 2nd-order filter
    stationary_chol_2nd: np.ndarray  # (2, 2) its Cholesky factor


def _second_order_filter(tau: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Continuous (A, B, C) of (1 + sqrt(3) tau s) / (1 + tau s)^2, unit gain."""
    a = np.array([[0.0, 1.0], [-1.0 / tau**2, -2.0 / tau]])
    b = np.array([[0.0], [1.0 / tau**2]])
    c = np.array([1.0, math.sqrt(3.0) * tau])
    return a, b, c


def _van_loan(tau: float, dt: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The second-order filter's transition matrix, discrete noise covariance and stationary
    state covariance (each (2, 2)) at time step ``dt`` (scipy's matrix exponential and
    Lyapunov solver)."""
    import scipy.linalg  # only where the memo misses (numba imports it too, but later)

    a, b, _ = _second_order_filter(tau)
    n = 2
    # Van Loan: expm([[-A, B B^T], [0, A^T]] dt) gives Phi and the discrete noise covariance.
    m = np.zeros((2 * n, 2 * n))
    m[:n, :n] = -a
    m[:n, n:] = b @ b.T
    m[n:, n:] = a.T
    e = scipy.linalg.expm(m * dt)
    phi = e[n:, n:].T
    qd = phi @ e[:n, n:]
    qd = 0.5 * (qd + qd.T)
    p_stat = scipy.linalg.solve_discrete_lyapunov(phi, qd)
    return phi, qd, p_stat


_MEMO_VERSION: str | None = None


def _memo_version() -> str:
    """What the memo of :func:`_second_order_discretisation` depends on besides its inputs:
    this module's source and numpy's and scipy's versions (read from scipy's ``version.py``,
    without importing scipy)."""
    global _MEMO_VERSION
    if _MEMO_VERSION is None:
        h = hashlib.sha256(Path(__file__).read_bytes())
        h.update(np.__version__.encode())
        spec = find_spec("scipy")
        origin = spec.origin if spec is not None else None
        h.update(Path(origin).with_name("version.py").read_bytes() if origin else b"no scipy")
        _MEMO_VERSION = h.hexdigest()[:16]
    return _MEMO_VERSION


def _memo_path(tau: float, dt: float) -> Path:
    root = Path(numba.config.CACHE_DIR) if numba.config.CACHE_DIR else Path(__file__).parent / "__pycache__"
    key = hashlib.sha256(f"{_memo_version()} {tau.hex()} {dt.hex()}".encode()).hexdigest()[:24]
    return root / f"turbulence.dryden-{key}.json"


def _second_order_discretisation(tau: float, dt: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """:func:`_van_loan`, memoised on disk next to numba's cache of this module (the floats
    stored exactly, as hex), so that a fresh process skips scipy's solve: it wakes scipy's BLAS
    threads, which then spin for a while and, on a machine with few cores, cost the first
    reset and steps some 40 ms. Any failure to read or write the memo falls back to computing
    it."""
    tau, dt = float(tau), float(dt)
    names = ("phi", "qd", "p_stat")
    try:
        path = _memo_path(tau, dt)
    except OSError:
        return _van_loan(tau, dt)
    try:
        entries = json.loads(path.read_text())
        phi, qd, p_stat = (np.array([float.fromhex(x) for x in entries[k]]).reshape(2, 2) for k in names)
        return phi, qd, p_stat
    except (OSError, ValueError, KeyError, TypeError):
        pass
    phi, qd, p_stat = _van_loan(tau, dt)
    text = json.dumps({k: [float(x).hex() for x in v.ravel()] for k, v in zip(names, (phi, qd, p_stat), strict=True)})
    tmp = None
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=path.name, suffix=".tmp")
        with os.fdopen(fd, "w") as f:
            f.write(text)
        os.replace(tmp, path)  # atomic: a concurrent process reads the whole file or none
    except OSError:
        if tmp is not None:
            Path(tmp).unlink(missing_ok=True)
    return phi, qd, p_stat


def discretise_dryden(
    sigma_mps: float, length_scale_m: float, wind_speed_mps: float, dt: float, sigma_lateral_mps: float | None = None
) -> DrydenDiscretisation:
    """Discretise the Dryden filters for gust std ``sigma_mps`` (longitudinal and vertical) at
    time step ``dt``; the lateral component's std is ``sigma_lateral_mps`` (default the same)."""
    if length_scale_m <= 0.0 or wind_speed_mps <= 0.0 or dt <= 0.0:
        raise ValueError("length scale, wind speed and dt must be > 0")
    tau = length_scale_m / wind_speed_mps
    coef = np.zeros(N_TURB_COEF)
    a_u = math.exp(-dt / tau)
    coef[TU_A] = a_u
    coef[TU_S] = sigma_mps * math.sqrt(1.0 - a_u * a_u)
    _, _, c = _second_order_filter(tau)
    n = 2
    phi, qd, p_stat = _second_order_discretisation(tau, dt)
    chol = np.linalg.cholesky(qd + 1e-300 * np.eye(n))
    out_var = float(c @ p_stat @ c)
    c_unit = c / math.sqrt(out_var) if out_var > 0.0 else c * 0.0  # unit output variance
    coef[T_PHI00], coef[T_PHI01], coef[T_PHI10], coef[T_PHI11] = phi.ravel()
    coef[T_L00], coef[T_L10], coef[T_L11] = chol[0, 0], chol[1, 0], chol[1, 1]
    coef[T_C0], coef[T_C1] = c_unit
    coef[T_SIGMA_V] = sigma_mps if sigma_lateral_mps is None else sigma_lateral_mps
    coef[T_SIGMA_W] = sigma_mps
    p_chol = np.linalg.cholesky(p_stat + 1e-300 * np.eye(2))
    return DrydenDiscretisation(coefficients=coef, stationary_cov_2nd=p_stat, stationary_chol_2nd=p_chol)


def stationary_turbulence_state(
    disc: DrydenDiscretisation, sigma_mps: float, normals: np.ndarray | np.random.Generator
) -> np.ndarray:
    """A draw of the filter states from their stationary distribution (no start-up transient),
    from five standard normals (or a generator to draw them from)."""
    n = normals.standard_normal(N_TURB_STATE) if isinstance(normals, np.random.Generator) else normals
    x = np.empty(N_TURB_STATE)
    fill_stationary_state(x, sigma_mps, disc.stationary_chol_2nd, np.asarray(n, dtype=np.float64))
    return x


@njit(cache=True, error_model="numpy")
def fill_stationary_state(x: np.ndarray, sigma_mps: float, chol: np.ndarray, n: np.ndarray) -> None:
    """Write the stationary draw of the five filter states from five standard normals into
    ``x`` (``chol``: the second-order filters' stationary Cholesky factor)."""
    x[0] = sigma_mps * n[0]
    for k in range(2):
        n1, n2 = n[1 + 2 * k], n[2 + 2 * k]
        x[1 + 2 * k] = chol[0, 0] * n1 + chol[0, 1] * n2
        x[2 + 2 * k] = chol[1, 0] * n1 + chol[1, 1] * n2


@njit(cache=True, error_model="numpy")
def turbulence_step(x: np.ndarray, coef: np.ndarray, noise: np.ndarray, scale: float) -> tuple[float, float, float]:
    """Advance the five filter states in place with five standard normals; returns the gust
    velocities (u along the wind, v, w) in m/s, times ``scale``."""
    return turbulence_step_row(
        x.reshape(1, -1),
        0,
        0,
        np.ascontiguousarray(coef).reshape(1, -1),
        np.ascontiguousarray(noise).reshape(1, -1),
        0,
        scale,
    )


@njit(cache=True, error_model="numpy", inline="always")
def turbulence_step_row(
    x: np.ndarray, b: int, i0: int, coef: np.ndarray, noise: np.ndarray, j0: int, scale: float
) -> tuple[float, float, float]:
    """:func:`turbulence_step` on row ``b`` of batch arrays: the states ``x[b, i0:i0 + 5]``,
    the coefficients ``coef[b]``, the normals ``noise[b, j0:j0 + 5]`` (the kernel's form: no
    per-vehicle array view)."""
    x[b, i0] = coef[b, TU_A] * x[b, i0] + coef[b, TU_S] * noise[b, j0]
    for k in range(2):
        i = i0 + 1 + 2 * k
        x1, x2 = x[b, i], x[b, i + 1]
        n1, n2 = noise[b, j0 + 1 + 2 * k], noise[b, j0 + 2 + 2 * k]
        x[b, i] = coef[b, T_PHI00] * x1 + coef[b, T_PHI01] * x2 + coef[b, T_L00] * n1
        x[b, i + 1] = coef[b, T_PHI10] * x1 + coef[b, T_PHI11] * x2 + coef[b, T_L10] * n1 + coef[b, T_L11] * n2
    v = coef[b, T_SIGMA_V] * (coef[b, T_C0] * x[b, i0 + 1] + coef[b, T_C1] * x[b, i0 + 2])
    w = coef[b, T_SIGMA_W] * (coef[b, T_C0] * x[b, i0 + 3] + coef[b, T_C1] * x[b, i0 + 4])
    return scale * x[b, i0], scale * v, scale * w
