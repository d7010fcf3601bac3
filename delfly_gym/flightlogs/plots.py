"""Figures of logged flights beside simulated ones (PNG, matplotlib's Agg backend).

* :func:`overlay_figure`: the same schedule flown by the real and the simulated vehicle, side by
  side in time: deviation from the set-point per axis, heading, throttle and battery;
* :func:`step_overlay_figure`: every set-point step of a flight, the normalised response of the
  real vehicle and of each simulated flight against the time since the command;
* :func:`startup_figure`: the first seconds of the run (the start-up figures of
  :func:`~delfly_gym.flightlogs.statistics.startup_stats`) against the time since its start.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import numpy as np

from .flight import INTEGRATOR_CLAMP, Flight, Series
from .statistics import SummaryConfig, find_steps, longest_nav_run, summarize, timeline

LOG_COLOR = "black"
SIM_COLOR = "tab:orange"


def _save(fig: plt.Figure, path: str | Path) -> Path:
    p = Path(path)
    p.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(p, dpi=110)
    plt.close(fig)
    return p


def _label_axes(axes: Sequence[plt.Axes], labels: Sequence[str]) -> None:
    for ax, label in zip(axes, labels, strict=True):
        ax.set_ylabel(label)
        ax.grid(alpha=0.3)


def _heading(flight: Flight) -> tuple[Series | None, str]:
    if flight.heading_optitrack_rad is not None and len(flight.heading_optitrack_rad):
        return flight.heading_optitrack_rad, "tracking heading"
    return flight.heading_ahrs_rad, "AHRS heading"


def overlay_figure(log: Flight, sims: Sequence[Flight], path: str | Path, title: str | None = None) -> Path:
    """Deviation from the set-point (mm) per axis, heading (deg), the on-board wing-axis tilt
    (2 s means, deg) and pitch command (deg, where logged), the rudder command (2 s means, % of
    full deflection, where logged), the attitude loop's pitch (dashed) and yaw (solid)
    integrators (% of their clamp, where logged), throttle (%) and battery (V) of the
    logged flight (black) and of the simulated ones (the first in orange, the others faint) over
    the log's clock; the steady segments of the log shaded."""
    fig, axes = plt.subplots(10, 1, figsize=(11, 17), sharex=True)
    log_summary = summarize(log)
    for a, b in log_summary.steady_segments_s:
        for ax in axes:
            ax.axvspan(a, b, color="0.92", lw=0)
    flights = [(log, LOG_COLOR, 1.0, 1.1, "real")] + [
        (f, SIM_COLOR, 1.0 if i == 0 else 0.25, 0.9, "simulated" if i == 0 else None) for i, f in enumerate(sims)
    ]
    t0, t1 = math.inf, -math.inf
    for flight, color, alpha, lw, label in reversed(flights):
        tl = timeline(flight)
        nav = tl.nav
        t = tl.t_s
        if flight is not log and len(t):
            t0, t1 = min(t0, float(t[0])), max(t1, float(t[-1]))
        d = np.where(nav[:, None], tl.deviation_m * 1e3, np.nan)
        for k in range(3):
            axes[k].plot(t, d[:, k], color=color, alpha=alpha, lw=lw, label=label if k == 0 else None)
        heading, _ = _heading(flight)
        if heading is not None and len(heading):
            axes[3].plot(heading.t_s, np.degrees(heading.values), color=color, alpha=alpha, lw=0.6)
        tilt = flight.wing_axis_tilt_rad
        if len(tilt):
            axes[4].plot(
                tilt.t_s, _running_mean(tilt.t_s, np.degrees(tilt.values), 2.0), color=color, alpha=alpha, lw=lw
            )
        if flight.cmd_pitch_rad is not None and len(flight.cmd_pitch_rad):
            cmd = flight.cmd_pitch_rad
            axes[5].plot(cmd.t_s, np.degrees(cmd.values), color=color, alpha=alpha, lw=0.6)
        rudder = flight.rudder_command
        if rudder is not None and len(rudder):
            axes[6].plot(
                rudder.t_s, 100.0 * _running_mean(rudder.t_s, rudder.values, 2.0), color=color, alpha=alpha, lw=lw
            )
        integ = flight.attitude_integrators
        if integ is not None and len(integ):
            share = 100.0 * np.asarray(integ.values) / INTEGRATOR_CLAMP
            axes[7].plot(integ.t_s, share[:, 1], color=color, alpha=alpha, lw=lw, ls="--")
            axes[7].plot(integ.t_s, share[:, 2], color=color, alpha=alpha, lw=lw)
        axes[8].plot(flight.throttle_pct.t_s, flight.throttle_pct.values, color=color, alpha=alpha, lw=0.6)
        axes[9].step(flight.battery_v.t_s, flight.battery_v.values, where="post", color=color, alpha=alpha, lw=lw)
    _, heading_label = _heading(log)
    labels = (
        "x - x_sp [mm]",
        "y - y_sp [mm]",
        "z - z_sp [mm]",
        f"{heading_label} [deg]",
        "wing-axis tilt, 2 s [deg]",
        "pitch command [deg]",
        "rudder command, 2 s [%]",
        "integrators [% clamp]",
        "throttle [%]",
        "battery [V]",
    )
    _label_axes(axes, labels)
    for k in range(3):
        axes[k].set_ylim(-250, 250)
    if math.isfinite(t0):
        axes[-1].set_xlim(t0 - 5.0, t1 + 5.0)
    axes[0].legend(loc="upper right", fontsize=8)
    axes[-1].set_xlabel("time in the log [s] (shaded: the log's steady segments)")
    fig.suptitle(title or f"{log.name}: the real flight and its replays")
    fig.tight_layout()
    return _save(fig, path)


def startup_figure(
    log: Flight, sims: Sequence[Flight], path: str | Path, span_s: float = 30.0, title: str | None = None
) -> Path:
    """The first ``span_s`` seconds of the run (from the start of its longest NAV run, as
    :func:`~delfly_gym.flightlogs.statistics.startup_stats` reads it; replays lost early drawn
    as far as they flew) of the logged flight (black) and the simulated ones (orange, the first
    solid): fore/aft and lateral deviation (mm), the on-board pitch of the Paparazzi frame (1 s
    means, deg), the elevator command (1 s means, % of full deflection; dotted: the log's
    steady mean) and the pitch integrator (% of its clamp), against the time since the run's
    start (the start-up figures' windows shaded: the deviations' light, the late pitch
    window's darker)."""
    fig, axes = plt.subplots(5, 1, figsize=(9, 11), sharex=True)
    log_summary = summarize(log)
    config = SummaryConfig()
    late0, late1 = config.startup_pitch_s
    for ax in axes:
        ax.axvspan(0.0, config.startup_window_s, color="0.93", lw=0)
    axes[2].axvspan(late0, late1, color="0.85", lw=0)
    flights = [(log, LOG_COLOR, 1.0, 1.2, "real")] + [
        (f, SIM_COLOR, 1.0 if i == 0 else 0.3, 0.9, "simulated" if i == 0 else None) for i, f in enumerate(sims)
    ]
    for flight, color, alpha, lw, label in reversed(flights):
        tl = timeline(flight)
        run = longest_nav_run(tl)
        if run is None:
            continue
        t0 = float(tl.t_s[run[0]])
        keep = (tl.t_s >= t0 - 2.0) & (tl.t_s <= t0 + span_s)
        for k in range(2):
            axes[k].plot(
                tl.t_s[keep] - t0,
                1e3 * tl.deviation_m[keep, k],
                color=color,
                alpha=alpha,
                lw=lw,
                label=label if k == 0 else None,
            )
        att = flight.attitude_pprz_rad
        a = (att.t_s >= t0 - 2.0) & (att.t_s <= t0 + span_s)
        axes[2].plot(
            att.t_s[a] - t0,
            _running_mean(att.t_s[a], np.degrees(att.values[a, 1]), 1.0),
            color=color,
            alpha=alpha,
            lw=lw,
        )
        elev = flight.elevator_command
        if elev is not None and len(elev):
            e = (elev.t_s >= t0 - 2.0) & (elev.t_s <= t0 + span_s)
            axes[3].plot(
                elev.t_s[e] - t0,
                100.0 * _running_mean(elev.t_s[e], elev.values[e], 1.0),
                color=color,
                alpha=alpha,
                lw=lw,
            )
            if flight is log and log_summary.surface_commands is not None:
                axes[3].axhline(100.0 * log_summary.surface_commands.elevator.mean, color=color, ls=":", lw=1.0)
        integ = flight.attitude_integrators
        if integ is not None and len(integ):
            i = (integ.t_s >= t0 - 2.0) & (integ.t_s <= t0 + span_s)
            share = 100.0 * np.asarray(integ.values)[i, 1] / INTEGRATOR_CLAMP
            axes[4].plot(integ.t_s[i] - t0, share, color=color, alpha=alpha, lw=lw)
    _label_axes(
        axes,
        (
            "x - x_sp [mm]",
            "y - y_sp [mm]",
            "pitch, frame p, 1 s [deg]",
            "elevator command, 1 s [%]",
            "pitch integrator [% clamp]",
        ),
    )
    axes[0].legend(loc="upper right", fontsize=8)
    axes[-1].set_xlim(-2.0, span_s)
    axes[-1].set_xlabel("time since the run's start [s] (shaded: the start-up figures' windows)")
    fig.suptitle(title or f"{log.name}: the start-up, real and replayed")
    fig.tight_layout()
    return _save(fig, path)


def _running_mean(t_s: np.ndarray, v: np.ndarray, window_s: float) -> np.ndarray:
    """The mean of ``v`` over the ``window_s`` ending at each sample (the samples' own times)."""
    c = np.concatenate([[0.0], np.cumsum(v)])
    first = np.searchsorted(t_s, t_s - window_s, side="right")
    n = np.arange(1, len(v) + 1) - first
    return (c[1:] - c[first]) / np.maximum(n, 1)


def _normalised_response(flight: Flight, t_cmd: float, axis: int, sp_from: float, sp_to: float, span_s: float):
    tl = timeline(flight)
    m = (tl.t_s >= t_cmd - 2.0) & (tl.t_s <= t_cmd + span_s)
    return tl.t_s[m] - t_cmd, (tl.position_m[m, axis] - sp_from) / (sp_to - sp_from)


def step_overlay_figure(
    log: Flight, sims: Sequence[Flight], path: str | Path, span_s: float = 25.0, title: str | None = None
) -> Path | None:
    """Every set-point step of ``log``: the normalised response ``(p - sp_from) / (sp_to -
    sp_from)`` on the step's axis against the time since the command, the real one in black and
    each simulated flight's same step in orange. None when the log has no steps."""
    steps = find_steps(log)
    if not steps:
        return None
    sim_steps = [find_steps(f) for f in sims]
    n = len(steps)
    cols = min(n, 4)
    rows = math.ceil(n / cols)
    fig, axes = plt.subplots(rows, cols, figsize=(3.6 * cols, 3.0 * rows), squeeze=False)
    for j, step in enumerate(steps):
        ax = axes[j // cols][j % cols]
        k = "xyz".index(step.axis)
        for i, found in enumerate(sim_steps):
            match = found[j] if j < len(found) and found[j].axis == step.axis else None
            if match is None:
                continue
            t, r = _normalised_response(sims[i], match.t_cmd_s, k, match.sp_from_m, match.sp_to_m, span_s)
            ax.plot(t, r, color=SIM_COLOR, alpha=0.5, lw=0.8, label="simulated" if i == 0 else None)
        t, r = _normalised_response(log, step.t_cmd_s, k, step.sp_from_m, step.sp_to_m, span_s)
        ax.plot(t, r, color=LOG_COLOR, lw=1.3, label="real")
        ax.axhline(1.0, color="0.6", lw=0.6)
        ax.axhline(0.0, color="0.6", lw=0.6)
        ax.set_ylim(-0.6, 2.0)
        ax.set_title(f"{step.axis} {step.step_m:+.2f} m at {step.t_cmd_s:.0f} s", fontsize=9)
        ax.grid(alpha=0.3)
        ax.set_xlabel("time since the command [s]")
    for j in range(n, rows * cols):
        axes[j // cols][j % cols].set_visible(False)
    axes[0][0].set_ylabel("normalised response")
    axes[0][0].legend(fontsize=8)
    fig.suptitle(title or f"{log.name}: set-point steps, real and simulated")
    fig.tight_layout()
    return _save(fig, path)
