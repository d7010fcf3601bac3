"""The figures of a flight, computed one way for logged and simulated flights alike.

:func:`summarize` takes a :class:`~delfly_gym.flightlogs.flight.Flight` and returns a
:class:`FlightSummary` (frozen dataclasses; :meth:`FlightSummary.to_dict` gives plain JSON). The
definitions reproduce the campaign's ``summary.json`` (ojf-2016-07); they were reverse-engineered
from the logs until every figure of the five flights agreed. Report units: mm, deg, %, s, V.

Grid and alignment
    Everything is anchored on the position samples (DELFLY_STATE, 4 Hz). Mode, in-flight flag,
    speed-control mode, block and set-point are taken at each position sample by zero-order hold
    (last value at or before it). The deviation is ``d = position - set-point``. A sample of any
    other quantity (attitude 10 Hz, throttle, headings, flap frequency, speed-control commands)
    belongs to the position sample at or before it: it counts as steady when that position sample
    is steady (the downlink sends DELFLY_STATE first in each cycle, so this is "same cycle"). Note
    the asymmetry, which is what reproduces ``summary.json``: the set-point paired with a position
    sample is the one logged *before* it (DELFLY_GUIDANCE of the previous cycle), while e.g. the
    OptiTrack heading is the GPS message *after* it (same cycle).

NAV, control
    ``nav``: autopilot mode NAV and in flight. ``control``: nav and speed control in CONTROL (after
    its ADAPT phase); where the speed-control mode is not logged (two step flights), nav.
    ``nav_time_s`` sums, over nav samples, the time to the next sample; ``nav_interval_s`` and
    ``control_interval_s`` are the first and last such samples.

Steady segments (``summary.json`` ``analysis.steady_definition``)
    Control samples in the *target block* (the flight-plan block with the most nav samples: "Go to
    orange Tulip" in every flight) at least ``settle_s`` (15 s) after the settle reference, which is
    the first control sample of a control run or the first sample showing a new set-point; the
    samples of the last ``drop_end_s`` (2 s) of each run of samples sharing a reference and block
    are dropped (kept: ``t <= t_last - 2``). ``duration_s`` sums (last - first) over segments.

PIV-ready share (``analysis.piv_ready_definition``)
    For each steady sample that has at least 7 more samples in its segment (8 = 2 s at 4 Hz,
    :func:`delfly_gym.metrics.window_samples`), the window is every sample of the segment with
    ``t_i <= t <= t_i + 2 s`` (8 or 9 samples with the logged jitter; 9 when sampled exactly at
    4 Hz); ready when its rms deviation is below 25 mm in x, y and z. Share = ready / windows.
    (:func:`delfly_gym.metrics.piv_ready_forward` uses exactly 8 samples instead; on the logs the two
    differ by up to 1 point, e.g. 0.050 vs 0.040 in 16_07_11__20_27_19.)

Yaw D gain split (hold flights)
    Where ``stabilization_gains.d.z`` is uplinked during control: "before" = steady samples with
    ``t < t_switch`` (no 2 s drop), "after" = steady samples with ``t >= t_switch + settle_s``.

Attitude, throttle, flap, headings
    Mean, population std and count over the steady samples. Drifts are least-squares slopes over
    the steady samples (pooled segments) per minute. The pitch command also gets its drift and
    its spread about that line (``pitch_command``: not in ``summary.json``): on the hold flights
    a slow climb of the command (~7 deg/min) is most of its std.

Surface commands (``surface_commands``: not in ``summary.json``)
    The attitude loop's elevator and rudder commands (fractions of full deflection, TUNE_HOVER
    ``cmd_pitch`` / ``cmd_yaw`` over 9600, 10 Hz snapshots) over the steady samples: mean and
    population std of the samples, and the population std of their 1 s means (the steady
    samples grouped into consecutive 1 s bins of the clock, from the first steady sample; a bin
    counts with at least 80 % of the samples the median interval gives it). The 10 Hz snapshots
    alias the commands' flap-frequency jitter (14-15 Hz) to 4-5 Hz, which a 1 s mean removes:
    its spread is the commands' slow part.

Attitude-loop integrators (``attitude_integrators``: not in ``summary.json``)
    STAB_ATTITUDE_INT ``sum_err_phi / theta / psi`` (2 Hz) over the steady samples, as fractions of
    the firmware's clamp (``INTEGRATOR_BOUND``, 100000): per axis the samples' mean and std and the
    share of them at the clamp (``|I| >= 0.995`` of it). With the commands' means they give the
    vehicle's trim: what the loop holds against the airframe's steady pitch and yaw moments.

Flap-frequency line of the on-board attitude (``flap_line``: not in ``summary.json``)
    The 10 Hz snapshots of the on-board attitude (the Paparazzi frame) alias the board's rocking
    at the flap frequency ``f`` (13-15 Hz) to ``|f - 10 round(f / 10)|`` Hz (3-5 Hz). Over every
    steady segment, in windows of 100 samples (10 s) overlapping by half, each detrended
    (linear) and Hann-windowed, the cross-spectrum of pitch with heading and with roll is
    averaged and read at the peak of the pitch-heading cross-spectrum within 0.5 Hz of the alias
    of the steady mean flap frequency: the phase of heading and of roll relative to pitch (deg,
    in (-180, 180], positive leading; the sign restored where the line folds over the Nyquist
    frequency, ``f`` above 15 Hz) and their coherence. The roll and heading lines are the
    fuselage's rocking and the board's on its mount together, so the phases pin the rocking's
    form. Channels of one message share their sampling instant: the snapshots' timing jitter
    (~10 ms, large at 14 Hz) blurs each line's power but leaves the phase between channels.

Start-up (``startup``: not in ``summary.json``)
    The first seconds of the autonomous run, from its start ``t0``: the first sample of the
    longest NAV run (:func:`longest_nav_run`, the run a replay flies; the launch's throttle-up
    comes just before it), which must hold a control sample. The largest fore/aft and lateral
    ``|d|`` over the position samples in ``[t0, t0 + startup_window_s]`` (15 s; the vertical one
    is mostly where the run started); the on-board pitch of the Paparazzi frame (where the AHRS
    keeps its start-up error; derived from the fuselage angles where a flight lacks it): its mean over
    ``[t0 + 15, t0 + 25]`` s (``startup_pitch_s``) less its mean over ``[t0, t0 + 2)``; and the
    elevator command's mean over ``[t0, t0 + startup_elevator_s)`` (5 s) less its steady mean
    (what the airframe asks of the elevator while the start-up transient lasts, beyond its
    trim; None without elevator and rudder commands or steady samples). Each over its own
    samples, non-finite ones left out. ``None`` where the run is shorter than the windows (a
    replay lost within them) or the attitude has no sample in either pitch window.
Battery
    Over the ENERGY samples within the control interval (first to last control sample):
    ``sag_v_per_min`` is the least-squares slope; ``v_start_ctrl`` / ``v_end_ctrl`` are the medians
    of the samples in its first / last 10 s (inferred: on these five flights the first sample and
    the minimum give the same values; the last sample does not: 16_07_13__09_36_28 recovers to
    3.5 V during the final descent). ``v_rest_before``: last sample before the motors first run;
    ``v_rest_after``: last sample after the final landing (``None`` when the log ends in flight).

Steps (step flights)
    A set-point change of >= ``step_min_m`` on its largest axis between two nav samples.
    ``t_cmd_s``: midpoint of the last old and the first new set-point sample. The hold runs from
    the first new sample to the last sample before the next change or the end of nav;
    ``hold_s`` = its last sample - ``t_cmd_s``. Response ``r = (p - sp_from) / (sp_to - sp_from)``
    on the step axis; ``response_at_cmd`` is r at the last sample before the command
    (``summary.json`` calls it ``y_at_cmd``). ``t10/t50/t90``: first crossings of 0.1/0.5/0.9,
    linearly interpolated between samples (from the last pre-command sample on), relative to
    ``t_cmd_s``; rise = t90 - t10. ``overshoot_pct`` = (max r - 1) x 100 over the hold (floored at
    0). ``settle_5pct_s``: time of the first sample after which every sample of the hold stays within
    +-5 % of the step (``None`` when the last one does not). ``cross_axis_max_dev_mm``: max |d| on
    the other two axes over the hold. ``complete``: ``hold_s >= settle_s`` (inferred: the only
    incomplete step holds 7.9 s, the shortest complete one 21.6 s). ``block``: the block at the
    first new sample.

Known differences from ``summary.json`` (all within its last digit)
    Angles here use the exact 2^-12 rad per LSB; ``summary.json`` used the protocol's rounded
    ``alt_unit_coef`` 0.0139882 deg per LSB, 1.9 ppm smaller. Means and stds of angles therefore
    differ by up to 1.2e-4 deg (e.g. the_f 58.6784 vs 58.6785, cmd_pitch 59.8178 vs 59.8176 in
    16_07_11__20_19_38). Every other figure agrees to the digits ``summary.json`` gives. The
    ``link`` statistics of ``summary.json`` are not computed (a Flight carries no link data).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, fields, is_dataclass

import numpy as np

from ..metrics import PIV_THRESHOLD_M, PIV_WINDOW_S, window_samples
from .flight import AP_MODE_NAV, INTEGRATOR_CLAMP, SPEEDCTRL_CONTROL, Flight, Series

__all__ = [
    "BatteryStats",
    "FlapLineStats",
    "FlightSummary",
    "IntegratorStats",
    "MeanStd",
    "PositionStats",
    "StartupStats",
    "StepStats",
    "SummaryConfig",
    "ThrottleFlapStats",
    "Timeline",
    "find_steps",
    "flap_line_stats",
    "integrator_stats",
    "longest_nav_run",
    "piv_ready_windows",
    "position_stats",
    "runs",
    "startup_stats",
    "steady_segments",
    "summarize",
    "timeline",
]

_AXES = "xyz"
_YAW_DGAIN_VAR = "stabilization_gains.d.z"


@dataclass(frozen=True)
class SummaryConfig:
    """Parameters of the definitions (defaults: those of ``summary.json``)."""

    settle_s: float = 15.0
    drop_end_s: float = 2.0
    sensitivity_settle_s: tuple[float, ...] = (10.0, 25.0)
    piv_window_s: float = PIV_WINDOW_S
    piv_threshold_m: float = PIV_THRESHOLD_M
    step_min_m: float = 0.1
    settle_band: float = 0.05
    battery_window_s: float = 10.0
    target_block: int | None = None
    time_tol_s: float = 1e-6
    startup_window_s: float = 15.0
    startup_elevator_s: float = 5.0
    startup_pitch_s: tuple[float, float] = (15.0, 25.0)


# --------------------------------------------------------------------------------------------
# result types
# --------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class MeanStd:
    """Mean, population standard deviation and number of samples."""

    mean: float
    std: float
    n: int


@dataclass(frozen=True)
class PositionStats:
    """Deviation ``position - set-point`` over steady samples, per axis (x, y, z) [mm]."""

    duration_s: float
    n_samples: int
    n_segments: int
    rms_mm: tuple[float, float, float]
    mean_mm: tuple[float, float, float]
    std_mm: tuple[float, float, float]
    maxabs_mm: tuple[float, float, float]
    share_within_25mm: tuple[float, float, float]
    share_within_50mm: tuple[float, float, float]
    piv_ready_share: float
    piv_ready_n_windows: int


@dataclass(frozen=True)
class ThrottleFlapStats:
    """Throttle [%] and flapping frequency [Hz] over steady samples; drifts per minute."""

    throttle_pct: MeanStd
    throttle_drift_pct_per_min: float
    flap_freq_hz: MeanStd
    flap_freq_drift_hz_per_min: float
    speedctrl_cmd_throttle_pct: MeanStd | None
    speedctrl_cmd_flapfreq_hz: MeanStd | None


@dataclass(frozen=True)
class BatteryStats:
    """Battery over the control interval [V, V/min, s]."""

    v_start_ctrl: float | None
    v_end_ctrl: float | None
    sag_v_per_min: float | None
    ctrl_duration_s: float
    v_rest_before: float | None
    v_rest_after: float | None
    resolution_v: float | None


@dataclass(frozen=True)
class StepStats:
    """One set-point step (see the module docstring for every definition)."""

    t_cmd_s: float
    axis: str
    sp_from_m: float
    sp_to_m: float
    step_m: float
    complete: bool
    hold_s: float
    response_at_cmd: float
    rise_10_90_s: float | None
    t10_s: float | None
    t50_s: float | None
    t90_s: float | None
    overshoot_pct: float
    settle_5pct_s: float | None
    cross_axis_max_dev_mm: dict[str, float]
    block: str | None


@dataclass(frozen=True)
class PitchCommandStats:
    """The pitch command over the steady samples: its least-squares drift [deg/min] and the
    population std of its samples about that line [deg]."""

    drift_deg_per_min: float
    detrended_std_deg: float
    n: int


@dataclass(frozen=True)
class SurfaceCommandStats:
    """The elevator and rudder commands over the steady samples (fractions of full deflection):
    their samples' mean and std and the std of their 1 s means (see the module docstring)."""

    elevator: MeanStd
    rudder: MeanStd
    elevator_1s_std: float
    rudder_1s_std: float


@dataclass(frozen=True)
class IntegratorStats:
    """One attitude-loop integrator over the steady samples, as a fraction of its clamp: the
    samples' mean and std, the share of them at the clamp, and how many there were."""

    mean: float
    std: float
    at_clamp: float
    n: int


@dataclass(frozen=True)
class FlapLineStats:
    """The flap-frequency line of the 10 Hz on-board attitude (module docstring): the
    frequency it was found at (Hz, the cross-spectrum's bin), the phase of heading and roll
    relative to pitch (deg, in (-180, 180]), their coherence with pitch there, and how many 10 s
    windows were averaged."""

    alias_hz: float
    heading_phase_deg: float
    roll_phase_deg: float
    heading_coherence: float
    roll_coherence: float
    n_windows: int


@dataclass(frozen=True)
class StartupStats:
    """The first seconds of the autonomous run (module docstring): when it started (s, the
    flight's clock) and the window of the deviations (s); the largest fore/aft and lateral
    deviation over that window [m]; the on-board pitch's change from its first 2 s to
    ``pitch_late_s`` after the start [deg]; the elevator command's mean over the first
    ``elevator_window_s`` less its steady mean (fraction of full deflection; None where the
    flight lacks the elevator or the rudder command, or has no steady sample)."""

    start_s: float
    window_s: float
    max_abs_deviation_x_m: float
    max_abs_deviation_y_m: float
    pitch_change_deg: float
    pitch_late_s: tuple[float, float]
    elevator_excess: float | None
    elevator_window_s: float


#: The share of the clamp from which an integrator sample counts as at the clamp.
AT_CLAMP_FRACTION = 0.995


@dataclass(frozen=True)
class FlightSummary:
    """Every figure of one flight. ``attitude_deg`` keys: ``phi_f, the_f, psi_f`` (fuselage Euler
    angles), ``phi_p, the_p, psi_p`` (Paparazzi frame), ``wing_axis_tilt``, and where logged
    ``cmd_pitch``, ``optitrack_heading``, ``ahrs_heading_4Hz`` (deg). ``attitude_integrators``
    keys: ``roll``, ``pitch``, ``yaw`` (where the flight has them). ``position_settle_sensitivity``
    keys: ``"settle_10s"``, ``"settle_25s"``. ``kind`` is derived: ``"steps"`` when steps were
    found, else ``"hold"``."""

    flight: str
    kind: str
    wind_speed_setting_mps: float | None
    pitch_offset_deg: float
    setpoint_source: str
    nav_time_s: float
    nav_interval_s: tuple[float, float] | None
    control_interval_s: tuple[float, float] | None
    steady_segments_s: tuple[tuple[float, float], ...]
    position: PositionStats
    position_settle_sensitivity: dict[str, PositionStats]
    yaw_dgain_switch_t_s: float | None
    yaw_dgain_after: float | None
    position_before_yaw_dgain: PositionStats | None
    position_after_yaw_dgain: PositionStats | None
    attitude_deg: dict[str, MeanStd]
    throttle_flap: ThrottleFlapStats
    battery: BatteryStats
    steps: tuple[StepStats, ...]
    setting_uplinks: tuple[dict, ...]
    block_uplinks: tuple[dict, ...]
    pitch_command: PitchCommandStats | None = None
    surface_commands: SurfaceCommandStats | None = None
    attitude_integrators: dict[str, IntegratorStats] | None = None
    flap_line: FlapLineStats | None = None
    startup: StartupStats | None = None

    def to_dict(self) -> dict:
        """Plain JSON-serialisable dict (NaN -> None, tuples -> lists)."""
        return _jsonable(self)


def _jsonable(obj):
    if is_dataclass(obj):
        return {f.name: _jsonable(getattr(obj, f.name)) for f in fields(obj)}
    if isinstance(obj, dict):
        return {str(k): _jsonable(v) for k, v in obj.items()}
    if isinstance(obj, list | tuple):
        return [_jsonable(v) for v in obj]
    if isinstance(obj, np.ndarray):
        return [_jsonable(v) for v in obj.tolist()]
    if isinstance(obj, bool | np.bool_):
        return bool(obj)
    if isinstance(obj, int | np.integer):
        return int(obj)
    if isinstance(obj, float | np.floating):
        return None if not math.isfinite(float(obj)) else float(obj)
    return obj


# --------------------------------------------------------------------------------------------
# the position-sample grid
# --------------------------------------------------------------------------------------------


@dataclass(frozen=True, eq=False)
class Timeline:
    """The flight on its position-sample grid: times, nav / control flags, block (-1 unknown),
    held set-point and deviation ``position - set-point`` (N, 3) [m], target block."""

    t_s: np.ndarray
    nav: np.ndarray
    control: np.ndarray
    block: np.ndarray
    setpoint_m: np.ndarray
    deviation_m: np.ndarray
    position_m: np.ndarray
    target_block: int | None


def timeline(flight: Flight, target_block: int | None = None) -> Timeline:
    """Put mode, block and set-point on the position samples (zero-order hold)."""
    t = flight.position_m.t_s
    nav = (flight.ap_mode.hold(t) == AP_MODE_NAV) & (flight.in_flight.hold(t) == 1)
    if flight.speedctrl_mode is not None and len(flight.speedctrl_mode):
        control = nav & (flight.speedctrl_mode.hold(t) == SPEEDCTRL_CONTROL)
    else:
        control = nav.copy()
    if flight.block is not None and len(flight.block):
        block = np.asarray(flight.block.hold(t), dtype=np.int64)
    else:
        block = np.full(len(t), -1, dtype=np.int64)
    if target_block is None and nav.any():
        values, counts = np.unique(block[nav], return_counts=True)
        target_block = int(values[np.argmax(counts)])
    sp = np.asarray(flight.setpoint_m.hold(t), dtype=np.float64)
    pos = np.asarray(flight.position_m.values, dtype=np.float64)
    return Timeline(t, nav, control, block, sp, pos - sp, pos, target_block)


def runs(mask: np.ndarray) -> list[tuple[int, int]]:
    """(first, last) index of every run of True (e.g. the NAV runs of a :class:`Timeline`)."""
    m = np.r_[False, np.asarray(mask, dtype=bool), False].astype(np.int8)
    d = np.diff(m)
    return list(zip(np.nonzero(d == 1)[0].tolist(), (np.nonzero(d == -1)[0] - 1).tolist(), strict=True))


def steady_segments(
    tl: Timeline, settle_s: float = 15.0, drop_end_s: float = 2.0, tol_s: float = 1e-6
) -> list[np.ndarray]:
    """Index arrays (into the position samples) of the steady segments; see the module docstring."""
    n = len(tl.t_s)
    if n == 0:
        return []
    t = tl.t_s
    sp_change = np.r_[False, np.any(np.diff(tl.setpoint_m, axis=0) != 0, axis=1)]
    ctrl_start = tl.control & ~np.r_[False, tl.control[:-1]]
    restart = ctrl_start | (tl.control & sp_change)
    last_restart = np.maximum.accumulate(np.where(restart, np.arange(n), -1))
    ok = tl.control & (last_restart >= 0)
    if tl.target_block is not None:
        ok &= tl.block == tl.target_block
    key = np.where(ok, last_restart, -1)
    segments = []
    start = 0
    for k in range(1, n + 1):
        if k == n or key[k] != key[start]:
            if key[start] >= 0:
                idx = np.arange(start, k)
                t_ref = t[key[start]]
                keep = (t[idx] >= t_ref + settle_s - tol_s) & (t[idx] <= t[k - 1] - drop_end_s + tol_s)
                if keep.any():
                    segments.append(idx[keep])
            start = k
    return segments


def piv_ready_windows(
    t_s: np.ndarray,
    deviation_m: np.ndarray,
    window_s: float = PIV_WINDOW_S,
    threshold_m: float = PIV_THRESHOLD_M,
    tol_s: float = 1e-6,
) -> np.ndarray:
    """PIV-ready flags of the windows of ONE segment: for each sample with at least
    ``window_samples(dt)`` samples from it to the segment's end, whether the rms deviation over
    the samples with ``t_i <= t <= t_i + window_s`` is below ``threshold_m`` in every axis."""
    t = np.asarray(t_s, dtype=np.float64)
    e = np.asarray(deviation_m, dtype=np.float64)
    if len(t) < 2:
        return np.zeros(0, dtype=bool)
    n_min = window_samples(float(np.median(np.diff(t))), window_s)
    n_win = len(t) - n_min + 1
    if n_win <= 0:
        return np.zeros(0, dtype=bool)
    c = np.concatenate([np.zeros((1, 3)), np.cumsum(e * e, axis=0)])
    i = np.arange(n_win)
    j = np.searchsorted(t, t[i] + window_s + tol_s, side="right")
    rms = np.sqrt((c[j] - c[i]) / (j - i)[:, None])
    return np.all(rms < threshold_m, axis=1)


def position_stats(tl: Timeline, segments: list[np.ndarray], config: SummaryConfig = SummaryConfig()) -> PositionStats:
    """Deviation statistics [mm] and PIV-ready share over the given segments."""
    nan3 = (math.nan,) * 3
    if not segments:
        return PositionStats(0.0, 0, 0, nan3, nan3, nan3, nan3, nan3, nan3, math.nan, 0)
    d = np.concatenate([tl.deviation_m[g] for g in segments]) * 1e3
    ready = np.concatenate(
        [
            piv_ready_windows(
                tl.t_s[g], tl.deviation_m[g], config.piv_window_s, config.piv_threshold_m, config.time_tol_s
            )
            for g in segments
        ]
    )
    a = np.abs(d)

    def t3(v: np.ndarray) -> tuple[float, float, float]:
        return (float(v[0]), float(v[1]), float(v[2]))

    return PositionStats(
        duration_s=float(sum(tl.t_s[g[-1]] - tl.t_s[g[0]] for g in segments)),
        n_samples=len(d),
        n_segments=len(segments),
        rms_mm=t3(np.sqrt(np.mean(d * d, axis=0))),
        mean_mm=t3(d.mean(axis=0)),
        std_mm=t3(d.std(axis=0)),
        maxabs_mm=t3(a.max(axis=0)),
        share_within_25mm=t3((a < 25.0).mean(axis=0)),
        share_within_50mm=t3((a < 50.0).mean(axis=0)),
        piv_ready_share=float(ready.mean()) if len(ready) else math.nan,
        piv_ready_n_windows=len(ready),
    )


# --------------------------------------------------------------------------------------------
# the other quantities
# --------------------------------------------------------------------------------------------


def _flags(tl: Timeline, segments: list[np.ndarray]) -> np.ndarray:
    f = np.zeros(len(tl.t_s), dtype=bool)
    for g in segments:
        f[g] = True
    return f


def _owned(tl: Timeline, flags: np.ndarray, times_s: np.ndarray) -> np.ndarray:
    """Whether the position sample at or before each time is flagged."""
    k = np.searchsorted(tl.t_s, times_s, side="right") - 1
    return (k >= 0) & flags[np.clip(k, 0, None)]


def _mean_std(v: np.ndarray) -> MeanStd:
    v = np.asarray(v, dtype=np.float64)
    if len(v) == 0:
        return MeanStd(math.nan, math.nan, 0)
    return MeanStd(float(v.mean()), float(v.std()), len(v))


def _slope_per_min(t: np.ndarray, v: np.ndarray) -> float:
    if len(t) < 2 or np.ptp(t) == 0:
        return math.nan
    tc = t - t.mean()
    return float(np.sum(tc * (v - v.mean())) / np.sum(tc * tc) * 60.0)


def _steady_values(tl: Timeline, flags: np.ndarray, s: Series | None) -> tuple[np.ndarray, np.ndarray] | None:
    if s is None or len(s) == 0:
        return None
    m = _owned(tl, flags, s.t_s)
    return s.t_s[m], np.asarray(s.values, dtype=np.float64)[m]


def attitude_stats(flight: Flight, tl: Timeline, flags: np.ndarray) -> dict[str, MeanStd]:
    """Attitude means and spreads [deg] over the steady samples."""
    out: dict[str, MeanStd] = {}
    _, fus = _steady_values(tl, flags, flight.euler_fus_rad)
    _, pp = _steady_values(tl, flags, flight.attitude_pprz_rad)
    _, wing = _steady_values(tl, flags, flight.wing_axis_tilt_rad)
    for i, a in enumerate(("phi", "the", "psi")):
        out[f"{a}_f"] = _mean_std(np.degrees(fus[:, i]))
    for i, a in enumerate(("phi", "the", "psi")):
        out[f"{a}_p"] = _mean_std(np.degrees(pp[:, i]))
    out["wing_axis_tilt"] = _mean_std(np.degrees(wing))
    for key, series in (
        ("cmd_pitch", flight.cmd_pitch_rad),
        ("optitrack_heading", flight.heading_optitrack_rad),
        ("ahrs_heading_4Hz", flight.heading_ahrs_rad),
    ):
        sv = _steady_values(tl, flags, series)
        if sv is not None:
            out[key] = _mean_std(np.degrees(sv[1]))
    return out


def pitch_command_stats(flight: Flight, tl: Timeline, flags: np.ndarray) -> PitchCommandStats | None:
    """The pitch command's drift and its spread about it over the steady samples (None where
    the flight has no pitch command)."""
    sv = _steady_values(tl, flags, flight.cmd_pitch_rad)
    if sv is None or len(sv[0]) < 2 or np.ptp(sv[0]) == 0:
        return None
    t, v = sv[0], np.degrees(sv[1])
    drift = _slope_per_min(t, v)
    residual = v - v.mean() - drift / 60.0 * (t - t.mean())
    return PitchCommandStats(drift, float(residual.std()), len(v))


def bin_means_std(t_s: np.ndarray, values: np.ndarray, bin_s: float = 1.0, min_fill: float = 0.8) -> float:
    """Population std of the means of ``values`` in consecutive ``bin_s`` bins of ``t_s`` (from
    its first time), counting the bins that hold at least ``min_fill`` of the samples the median
    interval gives a bin; non-finite samples are left out, the times sorted; NaN with fewer than
    two such bins or no positive median interval."""
    t = np.asarray(t_s, dtype=np.float64)
    v = np.asarray(values, dtype=np.float64)
    keep = np.isfinite(t) & np.isfinite(v)
    t, v = t[keep], v[keep]
    order = np.argsort(t, kind="stable")
    t, v = t[order], v[order]
    if len(t) < 2:
        return math.nan
    step = float(np.median(np.diff(t)))
    if not step > 0.0:
        return math.nan
    per_bin = bin_s / step
    k = np.floor((t - t[0]) / bin_s + 1e-9).astype(np.int64)
    counts = np.bincount(k)
    sums = np.bincount(k, weights=v)
    full = counts >= min_fill * per_bin - 1e-9
    if np.count_nonzero(full) < 2:
        return math.nan
    return float(np.std(sums[full] / counts[full]))


def surface_command_stats(flight: Flight, tl: Timeline, flags: np.ndarray) -> SurfaceCommandStats | None:
    """The elevator and rudder commands over the steady samples (None where the flight lacks
    either)."""
    elevator = _steady_values(tl, flags, flight.elevator_command)
    rudder = _steady_values(tl, flags, flight.rudder_command)
    if elevator is None or rudder is None:
        return None
    return SurfaceCommandStats(
        elevator=_mean_std(elevator[1]),
        rudder=_mean_std(rudder[1]),
        elevator_1s_std=bin_means_std(*elevator),
        rudder_1s_std=bin_means_std(*rudder),
    )


def integrator_stats(flight: Flight, tl: Timeline, flags: np.ndarray) -> dict[str, IntegratorStats] | None:
    """The attitude loop's integrators over the steady samples (module docstring), per axis where
    the flight has it (a column of NaN, as a simulated roll integrator, is left out); None where
    the flight logs none."""
    steady = _steady_values(tl, flags, flight.attitude_integrators)
    if steady is None:
        return None
    _, values = steady
    out: dict[str, IntegratorStats] = {}
    for i, axis in enumerate(("roll", "pitch", "yaw")):
        v = values[:, i] / INTEGRATOR_CLAMP
        v = v[np.isfinite(v)]
        if len(v) == 0:
            continue
        ms = _mean_std(v)
        out[axis] = IntegratorStats(ms.mean, ms.std, float(np.mean(np.abs(v) >= AT_CLAMP_FRACTION)), ms.n)
    return out or None


def flap_line_stats(
    flight: Flight,
    tl: Timeline,
    segments: list[np.ndarray],
    flap_hz: float,
    window: int = 100,
    sample_hz: float = 10.0,
    search_hz: float = 0.5,
) -> FlapLineStats | None:
    """The flap-frequency line of the on-board attitude over the steady ``segments`` (module
    docstring); ``flap_hz``: the steady mean flap frequency. None without a full window of
    attitude samples in a segment or a finite flap frequency."""
    if not (window >= 4 and sample_hz > 0.0 and search_hz >= 0.5 * sample_hz / window):
        raise ValueError(
            f"flap_line_stats needs window >= 4, sample_hz > 0 and search_hz >= half a bin "
            f"({0.5 * sample_hz / max(window, 1):g} Hz), got {window}, {sample_hz}, {search_hz}"
        )
    att = flight.attitude_pprz_rad
    if not math.isfinite(flap_hz) or len(att) == 0:
        return None
    taper = np.hanning(window)
    x = np.arange(window, dtype=np.float64)
    sums = np.zeros((2, window // 2 + 1), dtype=np.complex128)  # pitch-heading, pitch-roll
    power = np.zeros((3, window // 2 + 1))  # roll, pitch, heading
    n = 0
    for g in segments:
        if len(g) == 0:
            continue
        m = (att.t_s >= tl.t_s[g[0]]) & (att.t_s <= tl.t_s[g[-1]])
        e = np.asarray(att.values[m], dtype=np.float64)
        if len(e) < window:
            continue
        e = np.column_stack([e[:, 0], e[:, 1], np.unwrap(e[:, 2])])
        for i0 in range(0, len(e) - window + 1, window // 2):
            w = e[i0 : i0 + window]
            fit = np.polynomial.polynomial.polyfit(x, w, 1)  # linear trend per column
            w = (w - (fit[0] + np.outer(x, fit[1]))) * taper[:, None]
            spec = np.fft.rfft(w, axis=0)  # roll, pitch, heading columns
            sums[0] += np.conj(spec[:, 1]) * spec[:, 2]
            sums[1] += np.conj(spec[:, 1]) * spec[:, 0]
            power += (np.abs(spec) ** 2).T
            n += 1
    if n == 0:
        return None
    freq = np.fft.rfftfreq(window, 1.0 / sample_hz)
    folded = flap_hz - sample_hz * round(flap_hz / sample_hz)  # < 0: seen as its mirror image
    alias = abs(folded)
    near = np.flatnonzero(np.abs(freq - alias) <= search_hz)
    k = int(near[np.argmax(np.abs(sums[0, near]))])
    sign = -1.0 if folded < 0.0 else 1.0

    def phase(z: complex) -> float:  # deg in (-180, 180]
        return float(180.0 - (180.0 - sign * math.degrees(np.angle(z))) % 360.0)

    def coherence(z: complex, a: float, b: float) -> float:
        return float(abs(z) ** 2 / (a * b)) if a > 0.0 and b > 0.0 else math.nan

    return FlapLineStats(
        alias_hz=float(freq[k]),
        heading_phase_deg=phase(sums[0, k]),
        roll_phase_deg=phase(sums[1, k]),
        heading_coherence=coherence(sums[0, k], power[1, k], power[2, k]),
        roll_coherence=coherence(sums[1, k], power[1, k], power[0, k]),
        n_windows=n,
    )


def longest_nav_run(tl: Timeline) -> tuple[int, int] | None:
    """(first, last) index of the longest NAV run (by duration): the autonomous run a replay
    flies and the start-up figures read; None without one."""
    nav_runs = runs(tl.nav)
    return max(nav_runs, key=lambda r: tl.t_s[r[1]] - tl.t_s[r[0]]) if nav_runs else None


def startup_stats(
    flight: Flight,
    tl: Timeline,
    surface: SurfaceCommandStats | None,
    config: SummaryConfig = SummaryConfig(),
) -> StartupStats | None:
    """The start-up figures of the module docstring: None where the longest NAV run holds no
    control sample or is shorter than ``config.startup_window_s`` and the end of
    ``config.startup_pitch_s``, or the on-board attitude has no sample in the first 2 s or in
    the late window (a replay lost that early has none)."""
    window, elevator_s = config.startup_window_s, config.startup_elevator_s
    late0, late1 = config.startup_pitch_s
    if not (2.0 <= late0 < late1 and 0.0 < elevator_s <= window):
        raise ValueError(
            f"SummaryConfig: startup_pitch_s must start at 2 s or later and end after it, and "
            f"startup_elevator_s be within (0, startup_window_s]; got {config.startup_pitch_s!r}, {elevator_s!r}"
        )
    run = longest_nav_run(tl)
    if run is None or not tl.control[run[0] : run[1] + 1].any():
        return None
    t0, tol = float(tl.t_s[run[0]]), config.time_tol_s
    if tl.t_s[run[1]] < t0 + max(window, late1) - tol:
        return None
    in_window = (tl.t_s >= t0) & (tl.t_s <= t0 + window + tol)
    dev = np.abs(tl.deviation_m[in_window])
    att = flight.attitude_pprz_rad
    pitch = np.degrees(np.asarray(att.values, dtype=np.float64)[:, 1])
    early = (att.t_s >= t0) & (att.t_s < t0 + 2.0) & np.isfinite(pitch)
    late = (att.t_s >= t0 + late0 - tol) & (att.t_s <= t0 + late1 + tol) & np.isfinite(pitch)
    if not early.any() or not late.any():
        return None
    excess = None
    elev = flight.elevator_command
    if elev is not None and surface is not None and math.isfinite(surface.elevator.mean):
        values = np.asarray(elev.values, dtype=np.float64)
        first = (elev.t_s >= t0) & (elev.t_s < t0 + elevator_s) & np.isfinite(values)
        if first.any():
            excess = float(np.mean(values[first]) - surface.elevator.mean)
    return StartupStats(
        start_s=t0,
        window_s=window,
        max_abs_deviation_x_m=float(np.nanmax(dev[:, 0])),
        max_abs_deviation_y_m=float(np.nanmax(dev[:, 1])),
        pitch_change_deg=float(pitch[late].mean() - pitch[early].mean()),
        pitch_late_s=(float(late0), float(late1)),
        elevator_excess=excess,
        elevator_window_s=elevator_s,
    )


def throttle_flap_stats(flight: Flight, tl: Timeline, flags: np.ndarray) -> ThrottleFlapStats:
    """Throttle and flap frequency over the steady samples, with linear drifts."""
    tt, th = _steady_values(tl, flags, flight.throttle_pct)
    tf, ff = _steady_values(tl, flags, flight.flap_freq_hz)
    sc_thr = _steady_values(tl, flags, flight.speedctrl_cmd_throttle_pct)
    sc_ff = _steady_values(tl, flags, flight.speedctrl_cmd_flapfreq_hz)
    return ThrottleFlapStats(
        throttle_pct=_mean_std(th),
        throttle_drift_pct_per_min=_slope_per_min(tt, th),
        flap_freq_hz=_mean_std(ff),
        flap_freq_drift_hz_per_min=_slope_per_min(tf, ff),
        speedctrl_cmd_throttle_pct=None if sc_thr is None else _mean_std(sc_thr[1]),
        speedctrl_cmd_flapfreq_hz=None if sc_ff is None else _mean_std(sc_ff[1]),
    )


def battery_stats(flight: Flight, tl: Timeline, window_s: float = 10.0) -> BatteryStats:
    """Battery voltage over the control interval and at rest before / after the flight."""
    bt = flight.battery_v.t_s
    bv = np.asarray(flight.battery_v.values, dtype=np.float64)
    ctrl = np.nonzero(tl.control)[0]
    v_start = v_end = sag = None
    duration = 0.0
    if len(ctrl):
        a, b = tl.t_s[ctrl[0]], tl.t_s[ctrl[-1]]
        duration = float(b - a)
        m = (bt >= a) & (bt <= b)
        x, y = bt[m], bv[m]
        if len(y):
            v_start = float(np.median(y[x <= a + window_s])) if np.any(x <= a + window_s) else float(y[0])
            v_end = float(np.median(y[x >= b - window_s])) if np.any(x >= b - window_s) else float(y[-1])
            s = _slope_per_min(x, y)
            sag = None if math.isnan(s) else s
    on = flight.motors_on if flight.motors_on is not None and len(flight.motors_on) else flight.in_flight
    on_t = on.t_s[on.values == 1]
    before = bv[bt < on_t[0]] if len(on_t) else bv[:0]
    inf = flight.in_flight
    after = bv[:0]
    if len(inf) and inf.values[-1] == 0 and np.any(inf.values == 1):
        last_flying = np.nonzero(inf.values == 1)[0][-1]
        t_land = inf.t_s[last_flying + 1]
        after = bv[bt >= t_land]
    levels = np.unique(np.round(bv, 6))
    res = float(np.round(np.min(np.diff(levels)), 6)) if len(levels) > 1 else None
    return BatteryStats(
        v_start_ctrl=v_start,
        v_end_ctrl=v_end,
        sag_v_per_min=sag,
        ctrl_duration_s=duration,
        v_rest_before=float(before[-1]) if len(before) else None,
        v_rest_after=float(after[-1]) if len(after) else None,
        resolution_v=res,
    )


def _crossing(level: float, r: np.ndarray, t: np.ndarray) -> float | None:
    above = np.nonzero(r >= level)[0]
    if len(above) == 0:
        return None
    q = int(above[0])
    if q == 0:
        return float(t[0])
    return float(t[q - 1] + (level - r[q - 1]) / (r[q] - r[q - 1]) * (t[q] - t[q - 1]))


def find_steps(flight: Flight, tl: Timeline | None = None, config: SummaryConfig = SummaryConfig()) -> list[StepStats]:
    """Every set-point step flown in nav, with its response figures."""
    tl = tl if tl is not None else timeline(flight, config.target_block)
    t, sp, pos, nav = tl.t_s, tl.setpoint_m, tl.position_m, tl.nav
    n = len(t)
    steps = []
    for k in np.nonzero(np.r_[False, np.any(np.diff(sp, axis=0) != 0, axis=1)])[0]:
        if not (nav[k] and nav[k - 1]):
            continue
        delta = sp[k] - sp[k - 1]
        ax = int(np.argmax(np.abs(delta)))
        if abs(delta[ax]) < config.step_min_m:
            continue
        j = k
        while j + 1 < n and nav[j + 1] and np.all(sp[j + 1] == sp[k]):
            j += 1
        t_cmd = 0.5 * (t[k - 1] + t[k])
        idx = np.arange(k, j + 1)
        r = (pos[idx, ax] - sp[k - 1, ax]) / delta[ax]
        tr = t[idx] - t_cmd
        r_pre = np.r_[(pos[k - 1, ax] - sp[k - 1, ax]) / delta[ax], r]
        t_pre = np.r_[t[k - 1] - t_cmd, tr]
        t10, t50, t90 = (_crossing(lv, r_pre, t_pre) for lv in (0.1, 0.5, 0.9))
        outside = np.nonzero(np.abs(r - 1.0) > config.settle_band)[0]
        if len(outside) == 0:
            settle = float(tr[0])
        elif outside[-1] == len(r) - 1:
            settle = None
        else:
            settle = float(tr[outside[-1] + 1])
        others = [i for i in range(3) if i != ax]
        cross = np.max(np.abs(pos[idx][:, others] - sp[idx][:, others]), axis=0) * 1e3
        hold = float(t[j] - t_cmd)
        blk = int(tl.block[k])
        steps.append(
            StepStats(
                t_cmd_s=float(t_cmd),
                axis=_AXES[ax],
                sp_from_m=float(sp[k - 1, ax]),
                sp_to_m=float(sp[k, ax]),
                step_m=float(delta[ax]),
                complete=hold >= config.settle_s,
                hold_s=hold,
                response_at_cmd=float(r_pre[0]),
                rise_10_90_s=None if t10 is None or t90 is None else t90 - t10,
                t10_s=t10,
                t50_s=t50,
                t90_s=t90,
                overshoot_pct=max(0.0, float((r.max() - 1.0) * 100.0)),
                settle_5pct_s=settle,
                cross_axis_max_dev_mm={_AXES[i]: float(c) for i, c in zip(others, cross, strict=True)},
                block=flight.block_names.get(blk) if blk >= 0 else None,
            )
        )
    return steps


# --------------------------------------------------------------------------------------------
# everything
# --------------------------------------------------------------------------------------------


def _interval(tl: Timeline, mask: np.ndarray) -> tuple[float, float] | None:
    i = np.nonzero(mask)[0]
    return (float(tl.t_s[i[0]]), float(tl.t_s[i[-1]])) if len(i) else None


def summarize(flight: Flight, config: SummaryConfig = SummaryConfig()) -> FlightSummary:
    """All figures of ``flight`` (logged or simulated), with the definitions of the module
    docstring."""
    tl = timeline(flight, config.target_block)
    t = tl.t_s
    segs = steady_segments(tl, config.settle_s, config.drop_end_s, config.time_tol_s)
    flags = _flags(tl, segs)
    dt_next = np.diff(np.r_[t, t[-1] + (np.median(np.diff(t)) if len(t) > 1 else 0.0)]) if len(t) else t

    sensitivity = {
        f"settle_{s:g}s": position_stats(tl, steady_segments(tl, s, config.drop_end_s, config.time_tol_s), config)
        for s in config.sensitivity_settle_s
    }

    ctrl_interval = _interval(tl, tl.control)
    switch = next(
        (
            c
            for c in flight.settings_changes
            if c.var.endswith(_YAW_DGAIN_VAR) and ctrl_interval and ctrl_interval[0] <= c.t_s <= ctrl_interval[1]
        ),
        None,
    )
    before = after = None
    if switch is not None:
        before_segs = [g[t[g] < switch.t_s] for g in segs]
        after_segs = [g[t[g] >= switch.t_s + config.settle_s - config.time_tol_s] for g in segs]
        before = position_stats(tl, [g for g in before_segs if len(g)], config)
        after = position_stats(tl, [g for g in after_segs if len(g)], config)

    steps = find_steps(flight, tl, config)
    throttle_flap = throttle_flap_stats(flight, tl, flags)
    surface = surface_command_stats(flight, tl, flags)
    return FlightSummary(
        flight=flight.name,
        kind="steps" if steps else "hold",
        wind_speed_setting_mps=flight.wind_speed_mps,
        pitch_offset_deg=math.degrees(flight.pitch_offset_rad),
        setpoint_source=flight.setpoint_source,
        nav_time_s=float(np.sum(dt_next[tl.nav])),
        nav_interval_s=_interval(tl, tl.nav),
        control_interval_s=ctrl_interval,
        steady_segments_s=tuple((float(t[g[0]]), float(t[g[-1]])) for g in segs),
        position=position_stats(tl, segs, config),
        position_settle_sensitivity=sensitivity,
        yaw_dgain_switch_t_s=None if switch is None else switch.t_s,
        yaw_dgain_after=None if switch is None else switch.value,
        position_before_yaw_dgain=before,
        position_after_yaw_dgain=after,
        attitude_deg=attitude_stats(flight, tl, flags),
        throttle_flap=throttle_flap,
        battery=battery_stats(flight, tl, config.battery_window_s),
        steps=tuple(steps),
        setting_uplinks=tuple(
            {"t_s": c.t_s, "index": c.index, "var": c.var, "value": c.value} for c in flight.settings_changes
        ),
        block_uplinks=tuple({"t_s": b.t_s, "block": b.block, "name": b.name} for b in flight.block_changes),
        pitch_command=pitch_command_stats(flight, tl, flags),
        surface_commands=surface,
        attitude_integrators=integrator_stats(flight, tl, flags),
        flap_line=flap_line_stats(flight, tl, segs, throttle_flap.flap_freq_hz.mean),
        startup=startup_stats(flight, tl, surface, config),
    )
