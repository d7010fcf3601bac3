"""Scoring a flight the paper's way.

A PIV measurement can start at an instant when the rms position error over the *next* 2 s stays
below 25 mm in each of x_w, y_w and z_w ("PIV-ready"). These functions score a finished
trajectory sampled at a fixed interval; :func:`causal_piv_ready` is the backward-looking form the
env can reward online.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass

import numpy as np

PIV_WINDOW_S = 2.0
PIV_THRESHOLD_M = 0.025


def _window_rms(errors_m: np.ndarray, n: int) -> np.ndarray:
    """rms over every window of ``n`` consecutive samples, per axis: (T - n + 1, 3)."""
    sq = np.asarray(errors_m, dtype=np.float64) ** 2
    c = np.concatenate([np.zeros((1, sq.shape[1])), np.cumsum(sq, axis=0)])
    return np.sqrt(np.maximum(c[n:] - c[:-n], 0.0) / n)


def window_samples(dt_s: float, window_s: float = PIV_WINDOW_S) -> int:
    """Number of samples in a window of ``window_s`` at interval ``dt_s``."""
    if dt_s <= 0.0:
        raise ValueError(f"dt_s must be > 0, got {dt_s}")
    return max(1, int(round(window_s / dt_s)))


def piv_ready_forward(
    errors_m: np.ndarray,
    dt_s: float,
    window_s: float = PIV_WINDOW_S,
    threshold_m: float = PIV_THRESHOLD_M,
) -> np.ndarray:
    """For each instant with a full window ahead, whether the rms error over the next
    ``window_s`` is below ``threshold_m`` in every axis. ``errors_m`` is (T, 3); the result has
    ``T - n + 1`` entries (empty when the trajectory is shorter than one window)."""
    e = np.asarray(errors_m, dtype=np.float64)
    if e.ndim != 2 or e.shape[1] != 3:
        raise ValueError(f"errors_m must have shape (T, 3), got {e.shape}")
    n = window_samples(dt_s, window_s)
    if e.shape[0] < n:
        return np.zeros(0, dtype=bool)
    return np.all(_window_rms(e, n) < threshold_m, axis=1)


def causal_piv_ready(recent_errors_m: np.ndarray, threshold_m: float = PIV_THRESHOLD_M) -> bool:
    """Whether the rms error over the given (full) window of past samples is below the threshold
    in every axis."""
    e = np.asarray(recent_errors_m, dtype=np.float64)
    return bool(np.all(np.sqrt(np.mean(e * e, axis=0)) < threshold_m))


def longest_run(flags: np.ndarray) -> int:
    """Length of the longest run of True."""
    best = run = 0
    for f in np.asarray(flags, dtype=bool):
        run = run + 1 if f else 0
        best = max(best, run)
    return best


def mean_wait(flags: np.ndarray) -> float:
    """Mean number of samples from an instant to the next True one (0 when True now), over the
    instants that have one; ``inf`` when no instant is True."""
    f = np.asarray(flags, dtype=bool)
    if not f.any():
        return float("inf")
    waits = []
    nxt = -1
    for i in range(len(f) - 1, -1, -1):
        if f[i]:
            nxt = i
        if nxt >= 0:
            waits.append(nxt - i)
    return float(np.mean(waits))


@dataclass(frozen=True)
class FlightScore:
    """The paper's figures of a flight (report units: mm, s, %)."""

    duration_s: float
    rms_mm: tuple[float, float, float]
    piv_ready_share: float
    longest_ready_s: float
    mean_wait_s: float
    throttle_std_pct: float
    crashed: bool

    def as_dict(self) -> dict:
        return asdict(self)


def score_flight(
    errors_m: np.ndarray,
    throttle_pct: np.ndarray,
    dt_s: float,
    crashed: bool = False,
    window_s: float = PIV_WINDOW_S,
    threshold_m: float = PIV_THRESHOLD_M,
) -> FlightScore:
    """Score a trajectory of true position errors (T, 3) in m and throttle commands (T,) in %,
    sampled every ``dt_s``: per-axis rms, PIV-ready share of the instants with a full window
    ahead, longest PIV-ready stretch, mean wait to the next PIV-ready instant, throttle std."""
    e = np.asarray(errors_m, dtype=np.float64)
    ready = piv_ready_forward(e, dt_s, window_s, threshold_m)
    rms = np.sqrt(np.mean(e * e, axis=0)) * 1e3 if len(e) else np.full(3, np.nan)
    thr = np.asarray(throttle_pct, dtype=np.float64)
    return FlightScore(
        duration_s=len(e) * dt_s,
        rms_mm=tuple(float(v) for v in rms),
        piv_ready_share=float(ready.mean()) if len(ready) else 0.0,
        longest_ready_s=longest_run(ready) * dt_s,
        mean_wait_s=mean_wait(ready) * dt_s,
        throttle_std_pct=float(thr.std()) if len(thr) else 0.0,
        crashed=bool(crashed),
    )
