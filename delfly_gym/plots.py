"""Figures of flights and evaluations (PNG, matplotlib's Agg backend; no display needed).

* :func:`steady_state_figure`: the paper's steady-state figure, error from the set-point per
  axis over time with the PIV-ready stretches drawn thick red;
* :func:`trace_comparison_figure`: the same flight's error traces for several controllers;
* :func:`step_response_figure`: set-point steps in x, y, z with position, attitude, throttle
  and pitch commands;
* :func:`throttle_creep_figure`: throttle command and battery voltage over a long flight;
* :func:`comparison_figure`: PIV-ready share and rms per axis of several controllers, per speed.
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import numpy as np

from .evaluation import Evaluation, FlightRecord, paper_row
from .metrics import PIV_THRESHOLD_M

AXES = ("x_w", "y_w", "z_w")


def _save(fig: plt.Figure, path: str | Path) -> Path:
    p = Path(path)
    p.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(p, dpi=120)
    plt.close(fig)
    return p


def _runs(flags: np.ndarray) -> list[tuple[int, int]]:
    """(start, stop) index pairs of the runs of True."""
    f = np.concatenate([[False], np.asarray(flags, dtype=bool), [False]])
    d = np.diff(f.astype(int))
    return list(zip(np.flatnonzero(d == 1), np.flatnonzero(d == -1), strict=True))


def _covered(record: FlightRecord) -> tuple[np.ndarray, np.ndarray, np.ndarray, float]:
    """Scored time (s), error (mm), the rows inside a PIV-ready stretch, and the PIV-ready share."""
    m = record.measured()
    t = record.time_s[m]
    e = record.error_m[m] * 1e3
    ready = record.piv_ready()[m]
    window = int(round(2.0 / record.dt_s))
    covered = np.zeros(len(t), dtype=bool)
    for i in np.flatnonzero(ready):
        covered[i : i + window] = True
    # the share as the score counts it (evaluation.json): over the instants a whole 2 s follows
    return t, e, covered, record.score().piv_ready_share if len(ready) else 0.0


def _error_panels(axes: Sequence[plt.Axes], record: FlightRecord, lim_mm: float | None = None) -> float:
    """Draw a flight's error per axis into three axes; returns its PIV-ready share."""
    t, e, covered, share = _covered(record)
    for k, ax in enumerate(axes):
        ax.plot(t, e[:, k], color="0.35", lw=0.8)
        for a, b in _runs(covered):
            ax.plot(t[a:b], e[a:b, k], color="red", lw=2.2)
        lim = lim_mm or (max(60.0, float(np.nanmax(np.abs(e[:, k]))) * 1.1) if len(e) else 60.0)
        ax.set_ylim(-lim, lim)
        ax.axhline(0.0, color="0.7", lw=0.6)
        for s in (-1, 1):
            ax.axhline(s * PIV_THRESHOLD_M * 1e3, color="0.6", lw=0.6, ls=":")
        ax.grid(alpha=0.3)
    return share


def _flight_label(record: FlightRecord, name: str) -> str:
    return f"{name + ', ' if name else ''}V_W = {record.wind_speed_mps:.1f} m/s, seed {record.seed}"


def steady_state_figure(record: FlightRecord, path: str | Path, title: str | None = None, name: str = "") -> Path:
    """Error from the set-point (mm) per axis over the scored part of a flight; PIV-ready
    stretches (the instants from which the next 2 s stay below 25 mm rms in every axis, and
    those 2 s) drawn thick red. ``name``: the controller, for the title."""
    fig, axes = plt.subplots(3, 1, figsize=(10, 6.5), sharex=True)
    share = _error_panels(axes, record)
    fig.suptitle(title or f"{_flight_label(record, name)}: PIV-ready {100 * share:.0f} % of the time")
    for k, ax in enumerate(axes):
        ax.set_ylabel(f"error {AXES[k]} [mm]")
    axes[-1].set_xlabel("time [s]")
    axes[0].plot([], [], color="red", lw=2.2, label="PIV-ready (next 2 s rms < 25 mm in x, y, z)")
    axes[0].legend(loc="lower right", bbox_to_anchor=(1.0, 1.0), fontsize=8, frameon=False)  # above the data
    fig.tight_layout()
    return _save(fig, path)


def trace_comparison_figure(
    flights: Sequence[tuple[str, FlightRecord]], path: str | Path, span_s: float | None = None
) -> Path:
    """Several controllers' error traces side by side (one column each, x/y/z rows, one shared
    scale), PIV-ready stretches thick red: the same flight (speed, seed, disturbances) flown
    by each, over the whole scored part (``span_s``: its first seconds only)."""
    if not flights:
        raise ValueError("flights must hold at least one (name, record) pair")
    lim = 60.0
    for _, rec in flights:
        _, e, _, _ = _covered(rec)
        if len(e):
            lim = max(lim, float(np.nanmax(np.abs(e))) * 1.1)
    lim = min(lim, 400.0)
    n = len(flights)
    fig, axes = plt.subplots(3, n, figsize=(5.2 * n, 6.5), sharex=True, sharey=True, squeeze=False)
    for j, (name, rec) in enumerate(flights):
        share = _error_panels(axes[:, j], rec, lim_mm=lim)
        axes[0, j].set_title(f"{name}: PIV-ready {100 * share:.0f} %")
        axes[-1, j].set_xlabel("time [s]")
        if span_s is not None:
            t0 = rec.time_s[rec.measured()][0] if len(rec.time_s[rec.measured()]) else 0.0
            axes[-1, j].set_xlim(t0, t0 + span_s)
    for k in range(3):
        axes[k, 0].set_ylabel(f"error {AXES[k]} [mm]")
    rec0 = flights[0][1]
    fig.suptitle(
        f"V_W = {rec0.wind_speed_mps:.1f} m/s, seed {rec0.seed}: thick red = PIV-ready "
        "(next 2 s rms < 25 mm in x, y, z)"
    )
    fig.tight_layout()
    return _save(fig, path)


def step_response_figure(record: FlightRecord, path: str | Path, name: str = "", lead_s: float = 5.0) -> Path:
    """Position against the stepped set-point, attitude, throttle and pitch commands, from
    ``lead_s`` before the first step (the start transient, which would dwarf the steps, left
    out). ``name``: the controller, for the title."""
    moved = np.flatnonzero(np.any(record.set_point_m != record.set_point_m[0], axis=1))
    first = record.time_s[moved[0]] if len(moved) else record.time_s[0]
    keep = record.time_s >= first - lead_s
    t = record.time_s[keep]
    pos = (record.error_m + record.set_point_m)[keep] * 1e3
    sp = record.set_point_m[keep] * 1e3
    fig, axes = plt.subplots(6, 1, figsize=(10, 11.5), sharex=True)
    fig.suptitle(f"Set-point steps: {_flight_label(record, name)}")
    for k in range(3):
        ax = axes[k]
        ax.plot(t, pos[:, k], lw=1.0, label="position")
        ax.plot(t, sp[:, k], color="k", lw=1.0, ls="--", label="set-point")
        ax.set_ylabel(f"{AXES[k]} [mm]")
    axes[0].legend(loc="lower right", bbox_to_anchor=(1.0, 1.0), fontsize=8, ncol=2, frameon=False)
    att = record.attitude_deg[keep]
    command = record.command[keep]
    axes[3].plot(t, att[:, 1], lw=0.6, color="tab:orange", label="pitch")
    axes[3].plot(t, command[:, 0], color="k", lw=0.9, label="pitch command")
    axes[3].set_ylabel("pitch [deg]")
    axes[3].legend(loc="lower right", bbox_to_anchor=(1.0, 1.0), fontsize=8, ncol=2, frameon=False)
    axes[4].plot(t, att[:, 0], lw=0.8, label="roll")
    axes[4].plot(t, att[:, 2], lw=0.8, label="yaw")
    axes[4].plot(t, command[:, 1], color="k", lw=0.8, ls="--", label="heading command")
    axes[4].set_ylabel("roll, yaw [deg]")
    axes[4].legend(loc="lower right", bbox_to_anchor=(1.0, 1.0), fontsize=8, ncol=3, frameon=False)
    axes[5].plot(t, command[:, 2], lw=0.8, color="tab:red")
    axes[5].set_ylabel("throttle cmd [%]")
    axes[5].set_xlabel("time [s]")
    for ax in axes:
        ax.grid(alpha=0.3)
    fig.tight_layout()
    return _save(fig, path)


def moving_average(x: np.ndarray, n: int) -> np.ndarray:
    """Centred moving average over ``n`` samples (shorter at the ends)."""
    x = np.asarray(x, dtype=np.float64)
    if n <= 1 or len(x) == 0:
        return x.copy()
    c = np.concatenate([[0.0], np.cumsum(x)])
    half = n // 2
    i = np.arange(len(x))
    lo, hi = np.maximum(i - half, 0), np.minimum(i + half + 1, len(x))
    return (c[hi] - c[lo]) / (hi - lo)


def throttle_trend(record: FlightRecord, start_s: float) -> tuple[float, float]:
    """Least-squares slope of the throttle command (%/min) and the battery voltage drop (V)
    from ``start_s`` to the end of the flight."""
    keep = record.time_s >= start_s
    t, thr = record.time_s[keep], record.throttle_pct[keep]
    if len(t) < 2:
        return float("nan"), float("nan")
    slope = float(np.polyfit(t / 60.0, thr, 1)[0])
    v = record.battery_voltage_v[keep]
    return slope, float(v[0] - v[-1])


def throttle_creep_figure(record: FlightRecord, path: str | Path, start_s: float = 30.0, name: str = "") -> Path:
    """Throttle command (raw and 5 s moving average) and battery voltage over the flight.
    ``name``: the controller, for the title."""
    t = record.time_s
    slope, drop = throttle_trend(record, start_s)
    fig, ax = plt.subplots(figsize=(10, 4.5))
    ax.plot(t, record.throttle_pct, color="tab:red", lw=0.5, alpha=0.35, label="throttle command")
    n = int(round(5.0 / record.dt_s))
    ax.plot(t, moving_average(record.throttle_pct, n), color="tab:red", lw=1.8, label="5 s moving average")
    ax.set_xlabel("time [s]")
    ax.set_ylabel("throttle [%]", color="tab:red")
    ax.grid(alpha=0.3)
    ax2 = ax.twinx()
    ax2.plot(t, record.battery_voltage_v, color="tab:blue", lw=1.2, label="battery voltage")
    ax2.set_ylabel("battery voltage [V]", color="tab:blue")
    ax.set_title(
        f"Throttle creep, {_flight_label(record, name)}: {slope:+.2f} %/min after {start_s:.0f} s, "
        f"battery -{drop:.2f} V"
    )
    h1, l1 = ax.get_legend_handles_labels()
    h2, l2 = ax2.get_legend_handles_labels()
    ax.legend(h1 + h2, l1 + l2, loc="upper center", bbox_to_anchor=(0.5, -0.15), ncol=3, fontsize=8, frameon=False)
    fig.tight_layout()
    return _save(fig, path)


def comparison_figure(evaluations: Sequence[Evaluation], path: str | Path) -> Path:
    """Bars per tunnel speed: PIV-ready share and rms per axis of each controller, with the
    paper's values as black markers."""
    speeds = sorted({s.wind_speed_mps for ev in evaluations for s in ev.speeds})
    fig, axes = plt.subplots(1, 4, figsize=(15, 4.2))
    width = 0.8 / max(len(evaluations), 1)
    x = np.arange(len(speeds))
    panels = [("PIV-ready [%]", None), ("rms x [mm]", 0), ("rms y [mm]", 1), ("rms z [mm]", 2)]
    for ax, (label, axis) in zip(axes, panels, strict=True):
        for j, ev in enumerate(evaluations):
            by_speed = {s["wind_speed_mps"]: s for s in ev.summaries()}
            vals = []
            for v in speeds:
                s = by_speed.get(v)
                if s is None:
                    vals.append(np.nan)
                else:
                    vals.append(100 * s["piv_ready_share"] if axis is None else s["rms_mm"][axis])
            ax.bar(x - 0.4 + width * (j + 0.5), vals, width, label=ev.name)
        paper = []
        for v in speeds:
            p = paper_row(v)
            paper.append(np.nan if p is None else (100 * p["piv_ready_share"] if axis is None else p["rms_mm"][axis]))
        ax.plot(x, paper, "k_", markersize=22, mew=2.5, label="paper (real flight)")
        ax.set_xticks(x, [f"{v:.1f}" for v in speeds])
        ax.set_xlabel("V_W [m/s]")
        ax.set_title(label)
        ax.grid(alpha=0.3, axis="y")
    handles, labels = axes[0].get_legend_handles_labels()  # below the panels, off the bars
    fig.legend(handles, labels, loc="lower center", ncol=len(labels), fontsize=8, frameon=False)
    if evaluations:
        st = evaluations[0].settings
        first, episodes = st.get("seed", 0), st.get("episodes", 0)
        fig.suptitle(
            f"{', '.join(ev.name for ev in evaluations)}: {episodes} episodes x {st.get('duration_s', 0):g} s per "
            f"speed after {st.get('settle_s', 0):g} s settling, seeds {first}-{first + episodes - 1}",
            fontsize=10,
        )
    fig.tight_layout(rect=(0.0, 0.07, 1.0, 1.0))
    return _save(fig, path)
