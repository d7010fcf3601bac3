"""The AHRS's start-up error in a logged flight: the firmware's complementary filter
(:class:`~delfly_gym.plant.sensors.AhrsParams`) fitted to the on-board roll of the Paparazzi
body frame from the start of flapping flight on, and (``--axis pitch``) to its pitch with the
gyro-bias shift the flapping brings.

No actuator controls that roll (the wing axis's tilt), so what it does after the vehicle starts
flapping is the AHRS realigning: it climbs from the start-up error to the level it keeps. The fit
takes the on-board roll in 1 s means from ``skip_s`` after the flapping flight's start (the first
flap-frequency sample from :data:`~baselines.replay.FLAPPING_FLAP_HZ` of the scenario's run,
after any earlier flapping in the log) to 3 s before the run ends and fits ``level + e0 u(t)``,
``u`` the filter's response to an initial error (its bias estimate undisturbed), by least squares
(``scipy.optimize.least_squares``), with the filter's weight fixed or free.

    python -m baselines.ahrs_startup [LOG ...] [--weight W | --free-weight] [--json] [--figure PNG]
    python -m baselines.ahrs_startup --axis pitch [LOG ...] [--json]

This is how :data:`~baselines.replay.CONTROL_START_AHRS_ERROR_DEG`'s roll was chosen (the mean
over the first launches) and the filter's weight (``--free-weight``, README "Against real
flights").

The pitch (``--axis pitch``): the speed control holds the vehicle where it is asked to, so the
true pitch stays at its trim and the on-board pitch moves with the AHRS's error. Its 1 s means
(from ``skip_s`` after the flapping's start to the first set-point step or 3 s before the run
ends) are fitted with ``level + e(t)``, ``e`` the filter's response to an error ``e0`` at the
start and to a gyro-bias shift ``b0`` that the flapping brings and that decays with a time
``tau`` (:func:`~delfly_gym.plant.sensors.startup_transition`, the weight fixed at the roll
fits'): how :data:`~baselines.replay.CONTROL_START_AHRS_BIAS_DEG_S` and
:data:`~baselines.replay.CONTROL_START_AHRS_BIAS_TIME_S` were chosen (the means over the hold
flights: the step flights leave 50-60 s before their first step).
"""

from __future__ import annotations

import argparse
import json
import math
from collections.abc import Callable, Sequence
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

import numpy as np
from scipy.optimize import least_squares

from delfly_gym.flightlogs import Flight, read_flight, resolve_log, shipped_log_paths
from delfly_gym.flightlogs.statistics import find_steps
from delfly_gym.plant.sensors import AhrsParams, complementary_filter_transition, startup_transition

from .replay import FLAPPING_FLAP_HZ, Scenario


@dataclass(frozen=True)
class StartupFit:
    """The fit of one flight: the start of flapping flight in the log's clock (s), the start-up
    roll error and the level the roll climbs to (deg), the filter's weight (fixed or fitted),
    the rms residual of the 1 s means (deg) and how many there were, and the flapping flight
    before that start in the same log (s)."""

    flight: str
    flapping_start_s: float
    startup_error_deg: float
    level_deg: float
    weight: float
    rms_deg: float
    n_means: int
    flapping_before_s: float


def filter_response(t_s: np.ndarray, ahrs: AhrsParams, weight: float | None = None) -> np.ndarray:
    """The fraction of a start-up error left after ``t_s`` (s) under the filter of ``ahrs``
    (its weight replaced by ``weight`` where given): the first entry of ``F(t) (1, 0)``."""
    w = ahrs.filter_weight if weight is None else float(weight)
    return np.array(
        [complementary_filter_transition(ahrs.filter_omega_rad_s, ahrs.filter_zeta, w, float(t))[0] for t in t_s]
    )


def roll_means(flight: Flight, skip_s: float = 1.0) -> tuple[float, np.ndarray, np.ndarray, Scenario]:
    """The start of the run's own flapping flight in the log's clock (s), and the on-board roll of
    the Paparazzi frame in 1 s means (times since that start, s; deg) from ``skip_s`` after it to
    3 s before the run ends (means of at least four samples), with the flight's scenario.

    Raises:
        ValueError: no flapping flight in the scenario's run, or under 20 s of it.
    """
    return attitude_means(flight, 0, skip_s)


def attitude_means(
    flight: Flight, axis: int, skip_s: float = 1.0, until_s: float | None = None
) -> tuple[float, np.ndarray, np.ndarray, Scenario]:
    """:func:`roll_means` of the Paparazzi frame's Euler angle ``axis`` (0 roll, 1 pitch), up to
    ``until_s`` (the log's clock) where given.

    Raises:
        ValueError: no flapping flight in the scenario's run, or under 20 s of it.
    """
    scenario = Scenario.from_flight(flight)
    flap = flight.flap_freq_hz
    flapping = flap.values >= FLAPPING_FLAP_HZ
    # the run's own launch: the first flapping sample after the last one without, before control
    quiet = np.flatnonzero(~flapping & (flap.t_s <= scenario.start_s))
    later = np.arange(len(flap)) > (quiet[-1] if len(quiet) else -1)
    on = np.flatnonzero(later & flapping & (flap.t_s < scenario.end_s))
    if len(on) == 0:
        raise ValueError(f"flight {flight.name}: no flapping flight in its run")
    t0 = float(flap.t_s[on[0]])
    att = flight.attitude_pprz_rad
    t = att.t_s - t0
    m = (t >= skip_s) & (att.t_s < scenario.end_s - 3.0)
    if until_s is not None:
        m &= att.t_s < until_s
    t, y = t[m], np.degrees(att.values[m, axis])
    if len(t) == 0 or t[-1] < 20.0:
        raise ValueError(f"flight {flight.name}: under 20 s of flapping flight to fit")
    starts = np.searchsorted(t, np.arange(skip_s, t[-1], 1.0))
    ends = np.append(starts[1:], len(t))
    full = [(i, j) for i, j in zip(starts, ends, strict=True) if j - i >= 4]
    return t0, np.array([t[i:j].mean() for i, j in full]), np.array([y[i:j].mean() for i, j in full]), scenario


def fit_startup(
    flight: Flight,
    weight: float | None = AhrsParams().filter_weight,
    skip_s: float = 1.0,
    ahrs: AhrsParams | None = None,
) -> StartupFit:
    """Fit the filter's response to ``flight``'s on-board roll (module docstring,
    :func:`roll_means`); ``weight`` None fits it too (in [0.15, 1]); ``ahrs``: the filter's other
    settings (default the plant's).

    Raises:
        ValueError: no flapping flight in the scenario's run, or under 20 s of it.
    """
    ahrs = AhrsParams() if ahrs is None else ahrs
    t0, tb, yb, scenario = roll_means(flight, skip_s)

    def residual(p: np.ndarray) -> np.ndarray:
        w = p[2] if weight is None else weight
        return yb - (p[0] + p[1] * filter_response(tb, ahrs, w))

    n = 3 if weight is None else 2  # level, start-up error (, weight)
    p0 = np.array([float(yb[-10:].mean()), float(yb[0] - yb[-10:].mean()), 0.3])[:n]
    sol = least_squares(residual, p0, bounds=([-90.0, -90.0, 0.15][:n], [90.0, 90.0, 1.0][:n]))
    w = float(sol.x[2]) if weight is None else float(weight)
    return StartupFit(
        flight=flight.name,
        flapping_start_s=t0,
        startup_error_deg=float(sol.x[1]),
        level_deg=float(sol.x[0]),
        weight=w,
        rms_deg=float(math.sqrt(np.mean(sol.fun**2))),
        n_means=len(tb),
        flapping_before_s=scenario.ahrs_flapping_before_s,
    )


@dataclass(frozen=True)
class PitchStartupFit:
    """The pitch fit of one flight (module docstring): the flapping's start in the log's clock
    (s), the end of the fitted span after it (s), the level the estimate settles at (deg), the
    error at the start (deg), the gyro-bias shift (deg/s) and its decay time (s), the filter's
    weight, the rms residual of the 1 s means (deg) and how many there were."""

    flight: str
    flapping_start_s: float
    fitted_to_s: float
    level_deg: float
    startup_error_deg: float
    bias_shift_deg_s: float
    bias_time_s: float
    weight: float
    rms_deg: float
    n_means: int


def pitch_response(
    t_s: np.ndarray, ahrs: AhrsParams, error_deg: float, shift_deg_s: float, time_s: float
) -> np.ndarray:
    """The pitch error (deg) ``t_s`` after the flapping's start of a filter that starts off by
    ``error_deg`` with a gyro-bias shift of ``shift_deg_s`` decaying in ``time_s``."""
    out = np.empty(len(t_s))
    for i, t in enumerate(t_s):
        f11, f12, g1, _, _, _, _ = startup_transition(
            ahrs.filter_omega_rad_s, ahrs.filter_zeta, ahrs.filter_weight, time_s, float(t)
        )
        out[i] = f11 * error_deg + (f12 + g1) * shift_deg_s  # the bias estimate lags the whole shift
    return out


def fit_pitch_startup(flight: Flight, skip_s: float = 1.0, ahrs: AhrsParams | None = None) -> PitchStartupFit:
    """Fit the pitch model of the module docstring to ``flight``'s on-board pitch (up to its
    first set-point step); ``ahrs``: the filter's settings (default the plant's: weight 0.2).

    Raises:
        ValueError: no flapping flight in the scenario's run, or under 20 s of it before a step.
    """
    ahrs = AhrsParams() if ahrs is None else ahrs
    steps = find_steps(flight)
    until = min((st.t_cmd_s for st in steps), default=None)
    t0, tb, yb, _ = attitude_means(flight, 1, skip_s, None if until is None else until - 1.0)

    def residual(p: np.ndarray) -> np.ndarray:
        return yb - (p[0] + pitch_response(tb, ahrs, p[1], p[2], p[3]))

    best = None
    for time0 in (10.0, 30.0, 60.0):  # the decay time's start: the misfit has several valleys
        sol = least_squares(
            residual, [float(yb[-5:].mean()), 0.0, -1.0, time0], bounds=([-90, -30, -10, 3], [90, 30, 10, 300])
        )
        if best is None or sol.cost < best.cost:
            best = sol
    return PitchStartupFit(
        flight=flight.name,
        flapping_start_s=t0,
        fitted_to_s=float(tb[-1]),
        level_deg=float(best.x[0]),
        startup_error_deg=float(best.x[1]),
        bias_shift_deg_s=float(best.x[2]),
        bias_time_s=float(best.x[3]),
        weight=ahrs.filter_weight,
        rms_deg=float(math.sqrt(np.mean(best.fun**2))),
        n_means=len(tb),
    )


def startup_figure(flights: Sequence[Flight], fits: Sequence[StartupFit], path: str | Path) -> Path:
    """The on-board roll's 1 s means of each flight (dots) and its fitted filter response (line)
    against the time since its launch (PNG)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(9, 4.5))
    for flight, fit in zip(flights, fits, strict=True):
        _, tb, yb, _ = roll_means(flight)
        (dots,) = ax.plot(tb, yb, ".", ms=3, alpha=0.6)
        t = np.linspace(0.0, tb[-1], 300)
        line = fit.level_deg + fit.startup_error_deg * filter_response(t, AhrsParams(), fit.weight)
        label = f"{fit.flight}: {fit.startup_error_deg:.1f} deg, w {fit.weight:.2f}"
        ax.plot(t, line, color=dots.get_color(), lw=1.5, label=label)
    ax.set_xlabel("time since the launch [s]")
    ax.set_ylabel("on-board roll, Paparazzi frame [deg]")
    ax.set_title("The AHRS removing its start-up error: logged roll (1 s means) and the firmware filter's fit")
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8, loc="lower right")
    fig.tight_layout()
    out = Path(path)
    out.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(out, dpi=110)
    plt.close(fig)
    return out


def main(argv: Sequence[str] | None = None) -> int:
    """``python -m baselines.ahrs_startup [LOG ...] [--weight W | --free-weight] [--json]``."""
    parser = argparse.ArgumentParser(prog="python -m baselines.ahrs_startup", description=__doc__.split("\n\n")[0])
    parser.add_argument("logs", nargs="*", help=".log paths or shipped flights' names (default: the shipped five)")
    group = parser.add_mutually_exclusive_group()
    group.add_argument(
        "--weight", type=float, default=AhrsParams().filter_weight, help="the filter's weight (default 0.2)"
    )
    group.add_argument("--free-weight", action="store_true", help="fit the weight too")
    parser.add_argument("--json", action="store_true", help="machine-readable output")
    parser.add_argument(
        "--axis",
        choices=("roll", "pitch"),
        default="roll",
        help="roll (default): the start-up error; pitch: the error and the gyro-bias shift (module docstring)",
    )
    parser.add_argument("--figure", type=Path, default=None, help="also write the logs' roll and the fits as a PNG")
    args = parser.parse_args(argv)
    if not args.free_weight and not (math.isfinite(args.weight) and 0.15 <= args.weight <= 1.0):
        parser.error(f"--weight must be in [0.15, 1], got {args.weight}")
    paths = [resolve_log(x) for x in args.logs] or shipped_log_paths()
    if args.axis == "pitch":
        return _main_pitch(parser, paths, args.json)
    weight = None if args.free_weight else args.weight
    flights, fits = _fit_logs(parser, paths, lambda flight: fit_startup(flight, weight))
    if args.figure is not None:
        startup_figure(flights, fits, args.figure)
    if args.json:
        print(json.dumps([asdict(f) for f in fits], indent=2))
        return 0
    print(
        "| flight | flapping from [s] | flapping before control [s] | start-up roll error [deg] | level [deg] "
        "| weight | rms [deg] |"
    )
    print("|---|---|---|---|---|---|---|")
    for f in fits:
        print(
            f"| {f.flight} | {f.flapping_start_s:.1f} | {f.flapping_before_s:.1f} | {f.startup_error_deg:.1f} | "
            f"{f.level_deg:.1f} | {f.weight:.2f}{'' if args.free_weight else ' (fixed)'} | {f.rms_deg:.2f} |"
        )
    return 0


def _fit_logs(
    parser: argparse.ArgumentParser, paths: Sequence[Path], fit: Callable[[Flight], Any]
) -> tuple[list, list]:
    """Read every log and fit it; a missing log or one that cannot be fitted is the parser's error."""
    flights, fits = [], []
    for path in paths:
        if not path.is_file():
            parser.error(f"no such log: {path}")
        try:
            flights.append(read_flight(path))
            fits.append(fit(flights[-1]))
        except ValueError as exc:
            parser.error(str(exc))
    return flights, fits


def _main_pitch(parser: argparse.ArgumentParser, paths: Sequence[Path], as_json: bool) -> int:
    _, fits = _fit_logs(parser, paths, fit_pitch_startup)
    if as_json:
        print(json.dumps([asdict(f) for f in fits], indent=2))
        return 0
    print(
        "| flight | flapping from [s] | fitted to [s] | level [deg] | error at the start [deg] "
        "| gyro-bias shift [deg/s] | its decay time [s] | weight | rms [deg] |"
    )
    print("|---|---|---|---|---|---|---|---|---|")
    for f in fits:
        print(
            f"| {f.flight} | {f.flapping_start_s:.1f} | {f.fitted_to_s:.0f} | {f.level_deg:.1f} | "
            f"{f.startup_error_deg:.1f} | {f.bias_shift_deg_s:.2f} | {f.bias_time_s:.0f} | {f.weight:.2f} (fixed) | "
            f"{f.rms_deg:.2f} |"
        )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
