"""A logged flight of the paper's campaign flown again in the simulator, and the two compared.

:class:`Scenario` reads off a :class:`~delfly_gym.flightlogs.Flight` what the real vehicle was
asked to do: the tunnel speed, the firmware gains at control start (guidance and speed-thrust to
the paper's cascade, the attitude gains to the simulated vehicle's own loop,
:class:`~baselines.firmware.FirmwareGains`), every in-flight gain change at its logged time
(the hold flights' yaw D gain 0 -> 200), the set-point schedule, the autonomous (NAV) run, the
adaptation phase (the speed control's switch to CONTROL, where logged; else at
:data:`UNLOGGED_ADAPTATION_S`), the battery voltage at control start, the AHRS's heading mode
(``AHRS_USE_GPS_HEADING_ONLY``: the 11 July firmware reset the heading to the tracking's at
every packet), its roll and pitch error at control start (:data:`CONTROL_START_AHRS_ERROR_DEG`)
and the gyro-bias shift of the throttle-up (:data:`CONTROL_START_AHRS_BIAS_DEG_S`), and the
tunnel of the day (the
campaign's tuning days, :data:`~delfly_gym.plant.tunnel.TUNING_DAYS_2016_07`: steadier days
gave the paper's table, see :mod:`delfly_gym.plant.tunnel`). :func:`fly_scenario` flies it
with :class:`~baselines.CascadeController` in ``DelFly-PositionHold-v0`` and samples the
simulated flight as the telemetry sampled the real one
(:func:`delfly_gym.flightlogs.sample_like_log`), so that both go through the same statistics
(:func:`delfly_gym.flightlogs.summarize`). :func:`validate` does so for several
seeds per flight and sets every figure beside the log's, with a tolerance.

Timing: the simulated episode starts at the start of the longest NAV run of the log (control
start) and lasts until its end; simulated times are written in the log's clock, positions and
set-points in the log's tunnel coordinates (the simulated set-point starts where the logged one
was), so the two flights overlay directly.

Command line (``python -m baselines.replay --help``)::

    python -m baselines.replay validate [LOG ...] [--seeds N] [--tunnel NAME] [--settled-ahrs] [--json] [--out DIR]
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import gymnasium as gym
import numpy as np

from delfly_gym import ENV_ID
from delfly_gym.flightlogs import DenseTrace, Flight, FlightSummary, sample_like_log, summarize
from delfly_gym.flightlogs.flight import AP_MODE_NAV, SPEEDCTRL_ADAPT, SPEEDCTRL_CONTROL, pprz_from_fuselage
from delfly_gym.flightlogs.statistics import longest_nav_run, timeline
from delfly_gym.parallel import run_jobs
from delfly_gym.plant.attitude import FIRMWARE_CALL_RATE_HZ
from delfly_gym.plant.checks import is_real_number
from delfly_gym.plant.overrides import add_set_argument, plant_overrides
from delfly_gym.plant.sensors import AhrsParams
from delfly_gym.plant.tunnel import TUNING_DAYS_2016_07, TUNNEL_CONDITIONS, TunnelCondition, tunnel_condition

from .cascade import CascadeController, SwitchRule
from .firmware import FirmwareGains, heading_reset_of_defines, rate_low_pass_of_defines

BATTERY_READING_STEP_V = 0.1
"""The firmware's battery reading: whole decivolts, truncated."""
CONTROL_START_AHRS_ERROR_DEG: tuple[float, float] = (-15.0, 0.0)
"""The AHRS's roll and pitch error (Paparazzi body frame, deg) when the campaign's flights
start flapping flight (a first launch: within 0-1.5 s of control start), which the firmware's
complementary filter then removes
(:class:`~delfly_gym.plant.sensors.AhrsParams`, ``startup_*``). Roll: the filter's response
fitted to the on-board roll of the four first launches (``python -m baselines.ahrs_startup``:
13.3-17.7 deg, mean 16.1; -15 kept, within one spread: 85 against 84 of 106 replay figures at
seeds 0-9, 84 either way at seeds 10-19). Pitch: 0 (0.7; -12 before): the fits of the hold
flights' on-board pitch with the gyro-bias shift below put it at 0.1 and 1.6 deg (``python -m
baselines.ahrs_startup --axis pitch``): the pitch estimate is right at release and goes wrong
after it."""
CONTROL_START_AHRS_BIAS_DEG_S: tuple[float, float] = (0.0, -1.0)
"""The gyro-bias shift (roll, pitch of the Paparazzi frame; deg/s) that the campaign's
throttle-up brings and that the AHRS's bias estimate has not learnt
(:class:`~delfly_gym.plant.sensors.AhrsParams`, ``startup_*_bias_rad_s``; 0.7): pitch, the mean
of the hold flights' fits (-0.77 and -1.26 deg/s; ``python -m baselines.ahrs_startup --axis
pitch``; the step flights' first steps come too soon for a fit, and their start-up pitch change
is half the hold flights'); roll none (its climb fits an error at release)."""
CONTROL_START_AHRS_BIAS_TIME_S = 22.0
"""Its decay time (s): the mean of the hold flights' fits (24 and 21 s)."""
CONTROL_START_AHRS_SPREAD_DEG = 2.0
"""Its spread from flight to flight per axis (std, deg: the roll fits' 1.9)."""
UNLOGGED_ADAPTATION_S = 7.9
"""When a replay whose log does not record the speed control's mode (the 13 July 09:36 and
09:46 flights send no ``DELFLY_SPEEDCTRL``) switches from adaptation to correction (s after
control start): the mean of the three logs that record it (6.6, 8.1 and 9.0 s). The campaign
firmware's switch is the operator's (``SPEED_CONTROL_MODE_SWITCH``, a radio channel:
``delfly_control.c``), not a criterion of the flight's (0.7; before, the cascade's stillness
rule, 6-25 s, which a start-up error can hold off to 25 s)."""
FLAPPING_FLAP_HZ = 10.0
"""A logged flap frequency from which the vehicle counts as in flapping flight (it idles at
6-7 Hz before a launch, trims at 13-15 Hz)."""
SCENARIO_AHRS_FIELDS = (
    "heading_reset_on_tracking",
    "rate_low_pass",
    "startup_roll_error_rad",
    "startup_pitch_error_rad",
    "startup_error_std_rad",
    "startup_filtered_s",
)
"""The AHRS settings a replay takes from its flight (:meth:`Scenario.env_kwargs`), not from an
``ahrs`` of the plant's."""
MAX_START_OFFSET_M = 0.8
"""The largest start offset from the set-point a replay takes per axis (m; the env's safety box
is +-1 m about the set-point): a log's larger one is clipped to it."""


@dataclass(frozen=True)
class GainChange:
    """An in-flight change of the firmware gains: the time after control start (s) and the whole
    gain set from then on."""

    t_s: float
    variable: str
    value: float
    gains: FirmwareGains


@dataclass(frozen=True)
class Scenario:
    """What a logged flight asked of the vehicle, in the simulator's terms.

    Attributes:
        name: the flight's name.
        wind_speed_mps: the tunnel-speed setting.
        pitch_offset_rad: the Paparazzi body frame's pitch offset (for its Euler angles).
        start_s, end_s: the autonomous run in the log's clock (s).
        gains: the firmware gains at control start.
        gain_changes: in-flight gain changes, times after control start.
        setpoint_schedule: ``(t_s, (x, y, z))`` after control start, tunnel frame, relative to
            ``setpoint0_m``.
        setpoint0_m: the logged set-point at control start (tunnel frame, m).
        start_offset_m: where the vehicle was at control start, its tracked position less
            ``setpoint0_m`` (tunnel frame, m): the replay starts it there (the shipped flights:
            11 July 0.70 and 0.84 m below the set-point, 13 July 0.29 m below at 09:36 and 0.35 /
            0.31 m to its side at 09:46 / 09:58), each axis within :data:`MAX_START_OFFSET_M`
            (:attr:`start_offset_clipped` says where a log's was clipped). Default at the
            set-point.
        adaptation_s: when the log's speed control switched to CONTROL, after control start
            (s); the replayed cascade switches then. None where the log does not record the
            speed-control mode (then the cascade's default :class:`~baselines.cascade.SwitchRule`,
            and the statistics, as the log's, count control from NAV on).
        initial_voltage_v: the battery voltage at control start: the median of the log's
            readings in the run's first 10 s (truncated to 0.1 V by the firmware) plus half a
            step.
        ahrs_heading_reset: the airframe define ``AHRS_USE_GPS_HEADING_ONLY``
            (:func:`~baselines.firmware.heading_reset_of_defines`): the AHRS reset its heading to
            the tracked heading at every packet (``AhrsParams.heading_reset_on_tracking``).
        ahrs_rate_low_pass: the airframe define ``AHRS_PROPAGATE_LOW_PASS_RATES``
            (:func:`~baselines.firmware.rate_low_pass_of_defines`): the AHRS's low-pass of the
            body rates that the attitude loop's D terms read (``AhrsParams.rate_low_pass``; 1:
            off, the 11 July firmware; 10 on 13 July).
        tunnel: the tunnel's condition on the flight's day (default the July 2016 campaign's
            tuning days, when every flight that logs a tunnel-speed setting was flown).
        attitude_call_rate_hz: the rate the on-board attitude loop runs at (default 256, the
            campaign firmware's: :class:`~delfly_gym.plant.attitude.AttitudeGains`).
        ahrs_startup_error_deg: the AHRS's roll and pitch error when the flapping flight starts
            (deg; default the campaign's, :data:`CONTROL_START_AHRS_ERROR_DEG`; ``(0, 0)`` with a
            zero spread: a settled start, as the env's default).
        ahrs_startup_spread_deg: its spread per flight and axis (std, deg).
        ahrs_startup_bias_deg_s, ahrs_startup_bias_time_s: the gyro-bias shift the run's
            throttle-up brings (roll, pitch; deg/s) and its decay time (s; default the
            campaign's, :data:`CONTROL_START_AHRS_BIAS_DEG_S`; zero with a settled AHRS).
        wind_speed_changes: uplinks of the tunnel-speed setting during the run that change it
            (``(t_s after control start, m/s)``): not replayed (a replay flies one tunnel speed,
            the setting in force at control start, :attr:`wind_speed_mps`); the validation names
            them. None of the shipped flights has one (each sets the speed once, before NAV).
        ahrs_flapping_before_s: how long the log shows the vehicle in flapping flight before
            control start (flap frequency from :data:`FLAPPING_FLAP_HZ`: the launch's throttle-up,
            0-1.5 s in the shipped first launches, and any earlier launch in the same log): the
            AHRS's filter has been removing the start-up error that long
            (``AhrsParams.startup_filtered_s``). Idle (6-7 Hz) and rest in between are taken not
            to move it (an assumption: at rest the filter would run ~5x faster, towards whatever
            made the error); the 13 July 09:36 run, 25.8 s of a first launch and 15.5 s at idle
            before its own, climbs in roll by about half as much as the first launches do.
    """

    name: str
    wind_speed_mps: float
    pitch_offset_rad: float
    start_s: float
    end_s: float
    gains: FirmwareGains
    gain_changes: tuple[GainChange, ...]
    setpoint_schedule: tuple[tuple[float, tuple[float, float, float]], ...]
    setpoint0_m: tuple[float, float, float]
    adaptation_s: float | None
    initial_voltage_v: float
    ahrs_heading_reset: bool = False
    ahrs_rate_low_pass: float = 1.0
    tunnel: TunnelCondition = TUNING_DAYS_2016_07
    attitude_call_rate_hz: float = FIRMWARE_CALL_RATE_HZ
    ahrs_startup_error_deg: tuple[float, float] = CONTROL_START_AHRS_ERROR_DEG
    ahrs_startup_spread_deg: float = CONTROL_START_AHRS_SPREAD_DEG
    ahrs_flapping_before_s: float = 0.0
    wind_speed_changes: tuple[tuple[float, float], ...] = ()
    start_offset_m: tuple[float, float, float] = (0.0, 0.0, 0.0)
    start_offset_clipped: bool = False
    ahrs_startup_bias_deg_s: tuple[float, float] = CONTROL_START_AHRS_BIAS_DEG_S
    ahrs_startup_bias_time_s: float = CONTROL_START_AHRS_BIAS_TIME_S

    def __post_init__(self) -> None:
        if not isinstance(self.tunnel, TunnelCondition):
            raise ValueError(f"Scenario.tunnel must be a TunnelCondition (tunnel_condition(name)), got {self.tunnel!r}")
        rate = self.attitude_call_rate_hz
        if not (is_real_number(rate) and math.isfinite(rate) and rate > 0.0):
            raise ValueError(f"Scenario.attitude_call_rate_hz must be a finite number > 0 (Hz), got {rate!r}")
        err = self.ahrs_startup_error_deg
        if not (
            isinstance(err, tuple)
            and len(err) == 2
            and all(is_real_number(e) and math.isfinite(e) and abs(e) <= 28.0 for e in err)
        ):
            raise ValueError(f"Scenario.ahrs_startup_error_deg must be (roll, pitch) within +-28 deg, got {err!r}")
        spread = self.ahrs_startup_spread_deg
        if not (is_real_number(spread) and math.isfinite(spread) and 0.0 <= spread <= 11.0):
            raise ValueError(f"Scenario.ahrs_startup_spread_deg must be in [0, 11] deg, got {spread!r}")
        before = self.ahrs_flapping_before_s
        if not (is_real_number(before) and math.isfinite(before) and 0.0 <= before <= 3600.0):
            raise ValueError(f"Scenario.ahrs_flapping_before_s must be in [0, 3600] s, got {before!r}")
        off = self.start_offset_m
        if not (
            isinstance(off, tuple)
            and len(off) == 3
            and all(is_real_number(o) and math.isfinite(o) and abs(o) <= MAX_START_OFFSET_M for o in off)
        ):
            raise ValueError(
                f"Scenario.start_offset_m must be three numbers within +-{MAX_START_OFFSET_M} m, got {off!r}"
            )
        shift, shift_time = self.ahrs_startup_bias_deg_s, self.ahrs_startup_bias_time_s
        if not (
            isinstance(shift, tuple)
            and len(shift) == 2
            and all(is_real_number(b) and math.isfinite(b) and abs(b) <= 11.0 for b in shift)
        ):
            raise ValueError(f"Scenario.ahrs_startup_bias_deg_s must be (roll, pitch) within +-11 deg/s, got {shift!r}")
        if not (is_real_number(shift_time) and math.isfinite(shift_time) and 0.0 < shift_time <= 3600.0):
            raise ValueError(f"Scenario.ahrs_startup_bias_time_s must be in (0, 3600] s, got {shift_time!r}")
        object.__setattr__(self, "ahrs_startup_bias_deg_s", (float(shift[0]), float(shift[1])))
        object.__setattr__(self, "ahrs_startup_bias_time_s", float(shift_time))
        object.__setattr__(self, "start_offset_m", tuple(float(o) for o in off))
        # numpy scalars accepted, stored as floats (the validation's JSON)
        object.__setattr__(self, "ahrs_startup_error_deg", (float(err[0]), float(err[1])))
        object.__setattr__(self, "ahrs_startup_spread_deg", float(spread))
        object.__setattr__(self, "ahrs_flapping_before_s", float(before))

    def settled(self) -> Scenario:
        """The scenario with a settled AHRS at control start (no start-up error)."""
        return dataclasses.replace(
            self,
            ahrs_startup_error_deg=(0.0, 0.0),
            ahrs_startup_spread_deg=0.0,
            ahrs_flapping_before_s=0.0,
            ahrs_startup_bias_deg_s=(0.0, 0.0),
        )

    @property
    def duration_s(self) -> float:
        return self.end_s - self.start_s

    @classmethod
    def from_flight(cls, flight: Flight) -> Scenario:
        """The scenario of a logged flight (its longest NAV run).

        Raises:
            ValueError: the flight has no tunnel-speed setting or no NAV run of at least 10 s.
        """
        uplinks = flight.wind_speed_uplinks
        if not uplinks:
            raise ValueError(f"flight {flight.name} has no tunnel-speed setting; it cannot be replayed")
        tl = timeline(flight)
        longest = longest_nav_run(tl)
        if longest is None:
            raise ValueError(f"flight {flight.name} has no autonomous (NAV) run")
        i0, i1 = longest
        start, end = float(tl.t_s[i0]), float(tl.t_s[i1])
        if end - start < 10.0:
            raise ValueError(f"flight {flight.name}: its longest NAV run lasts {end - start:.1f} s, under 10 s")

        gains = FirmwareGains.from_defines(flight.gains)
        changes: list[GainChange] = []
        for c in flight.settings_changes:
            if not FirmwareGains.knows_setting(c.var):
                continue
            gains_after = (gains if not changes else changes[-1].gains).with_setting(c.var, c.value)
            if c.t_s <= start:
                gains = gains_after
            elif c.t_s < end:
                changes.append(GainChange(c.t_s - start, c.var, c.value, gains_after))

        sp0 = tuple(float(v) for v in np.asarray(flight.setpoint_m.hold(start), dtype=np.float64))
        # the vehicle where the tracking system saw it at control start (the timeline's samples
        # are the position samples), within the replay's bounds
        pos0 = np.asarray(flight.position_m.hold(start), dtype=np.float64)
        raw_offset = pos0 - np.asarray(sp0)
        offset = np.clip(raw_offset, -MAX_START_OFFSET_M, MAX_START_OFFSET_M)
        schedule = []
        for t, p in flight.setpoint_schedule:
            if start < t < end:
                schedule.append((t - start, tuple(float(a - b) for a, b in zip(p, sp0, strict=True))))

        # the speed control's switch to CONTROL within the run: the first CONTROL sample after the
        # last other sample at or after the run's start (the log's clock, so the replay switches
        # when the real one did)
        adaptation = None
        if flight.speedctrl_mode is not None:
            sc = flight.speedctrl_mode.between(start, end)
            if len(sc):
                other = np.flatnonzero(sc.values != SPEEDCTRL_CONTROL)
                first = int(other[0]) if len(other) else 0
                later = np.flatnonzero(sc.values[first:] == SPEEDCTRL_CONTROL)
                if len(other) == 0:
                    adaptation = 0.0
                elif len(later):
                    adaptation = max(float(sc.t_s[first + later[0]]) - start, 0.0)

        # the battery at the run's start: the median reading of its first 10 s; the firmware
        # truncates it to whole decivolts, so the voltage lies on average half a step above
        readings = flight.battery_v.between(start, start + 10.0).values
        if len(readings) == 0:
            readings = np.atleast_1d(flight.battery_v.hold(start))
        volt = float(np.median(readings)) + 0.5 * BATTERY_READING_STEP_V

        # flapping flight before control start (an earlier launch): the AHRS's filter at work
        flap = flight.flap_freq_hz
        # (each sample holds until the next one, up to control start and at most 1 s: a gap in
        # the log does not count; time at idle or at rest does not move the filter here)
        held = np.minimum(np.diff(flap.t_s, append=flap.t_s[-1]), 1.0) if len(flap) else np.zeros(0)
        held = np.minimum(held, np.maximum(start - flap.t_s, 0.0))
        flapping_before = float(held[(flap.t_s < start) & (flap.values >= FLAPPING_FLAP_HZ)].sum())

        # the tunnel-speed setting in force at control start, and its changes during the run (the
        # last uplink of a log may come after the run); set only during the run, its first
        # setting counts from the start and is named as a change too
        before = [v for t, v in uplinks if t <= start]
        during = [(t, v) for t, v in uplinks if start < t < end]
        if not before and not during:
            raise ValueError(f"flight {flight.name} sets no tunnel speed before the end of its NAV run at {end:.1f} s")
        wind = before[-1] if before else during[0][1]
        wind_changes = []
        last = wind if before else None
        for t, v in during:
            if v != last:
                wind_changes.append((t - start, float(v)))
                last = v

        if gains.pitch_offset_deg is None:  # the frame the flight flew in
            gains = dataclasses.replace(gains, pitch_offset_deg=math.degrees(flight.pitch_offset_rad))
        return cls(
            name=flight.name,
            wind_speed_mps=float(wind),
            pitch_offset_rad=float(flight.pitch_offset_rad),
            start_s=start,
            end_s=end,
            gains=gains,
            gain_changes=tuple(changes),
            setpoint_schedule=tuple(schedule),
            setpoint0_m=sp0,  # type: ignore[arg-type]
            adaptation_s=adaptation,
            initial_voltage_v=float(volt),
            ahrs_heading_reset=heading_reset_of_defines(flight.gains),
            ahrs_rate_low_pass=rate_low_pass_of_defines(flight.gains),
            ahrs_flapping_before_s=flapping_before,
            wind_speed_changes=tuple(wind_changes),
            start_offset_m=tuple(float(o) for o in offset),  # type: ignore[arg-type]
            start_offset_clipped=bool(np.any(offset != raw_offset)),
        )

    def env_kwargs(self, ahrs: AhrsParams | None = None) -> dict[str, Any]:
        """The env arguments of the scenario (tunnel speed, episode length, the vehicle's
        attitude gains at control start, the battery at its logged voltage, the AHRS with the
        firmware's heading mode, rate low-pass and the flight's start-up error: ``ahrs``, default
        the plant's, with ``heading_reset_on_tracking`` set to :attr:`ahrs_heading_reset`,
        ``rate_low_pass`` to :attr:`ahrs_rate_low_pass` and ``startup_*``
        to :attr:`ahrs_startup_error_deg` and :attr:`ahrs_startup_spread_deg`; the day's
        tunnel)."""
        roll_deg, pitch_deg = self.ahrs_startup_error_deg
        ahrs = dataclasses.replace(
            ahrs or AhrsParams(),
            heading_reset_on_tracking=self.ahrs_heading_reset,
            rate_low_pass=self.ahrs_rate_low_pass,
            startup_roll_error_rad=math.radians(roll_deg),
            startup_pitch_error_rad=math.radians(pitch_deg),
            startup_error_std_rad=math.radians(self.ahrs_startup_spread_deg),
            startup_filtered_s=self.ahrs_flapping_before_s,
            startup_roll_bias_rad_s=math.radians(self.ahrs_startup_bias_deg_s[0]),
            startup_pitch_bias_rad_s=math.radians(self.ahrs_startup_bias_deg_s[1]),
            startup_bias_time_s=self.ahrs_startup_bias_time_s,
        )
        return {
            **self.tunnel.env_kwargs(),
            "wind_speed_mps": self.wind_speed_mps,
            "episode_duration_s": self.duration_s,
            "attitude_gains": self.gains.attitude_gains(self.attitude_call_rate_hz),
            "initial_voltage_v": min(max(self.initial_voltage_v, 3.3), 4.1),
            "ahrs": ahrs,
        }

    def switch_rule(self) -> SwitchRule:
        """The adaptation-to-correction switch: at the logged time where the log has it, else at
        :data:`UNLOGGED_ADAPTATION_S` (the firmware's switch is the operator's, on the radio)."""
        t = UNLOGGED_ADAPTATION_S if self.adaptation_s is None else self.adaptation_s
        return SwitchRule(min_adaptation_s=t, max_adaptation_s=t)


@dataclass(frozen=True)
class SimulatedFlight:
    """One seeded replay: the simulated flight sampled like the log, its figures, and whether
    the episode ended early (``end_reason``)."""

    seed: int
    flight: Flight
    summary: FlightSummary
    terminated: bool
    end_reason: str


def fly_scenario(
    scenario: Scenario,
    seed: int,
    env_kwargs: dict[str, Any] | None = None,
    log_flight: Flight | None = None,
    env_id: str = ENV_ID,
) -> SimulatedFlight:
    """Fly ``scenario`` once (seed ``seed``) with the paper's cascade on the scenario's gains.

    ``env_kwargs``: further env arguments (plant parameters, disturbances), overriding the
    scenario's; an ``ahrs`` among them keeps the flight's firmware heading mode and rate
    low-pass (:attr:`Scenario.ahrs_heading_reset`, :attr:`Scenario.ahrs_rate_low_pass`:
    properties of the firmware the flight flew, not of the plant; replace them in the scenario
    to fly the other). ``log_flight``: the logged
    flight, whose flight-plan block numbers and names the simulated flight carries (the
    statistics' target block) and whose airframe defines it keeps.
    """
    extra = dict(env_kwargs or {})
    kwargs = {**scenario.env_kwargs(extra.pop("ahrs", None)), **extra}
    env = gym.make(env_id, **kwargs)
    try:
        return _fly(env, scenario, seed, log_flight)
    finally:
        env.close()


def _fly(env: gym.Env, scenario: Scenario, seed: int, log_flight: Flight | None) -> SimulatedFlight:
    base = env.unwrapped
    controller = CascadeController.from_firmware(env, scenario.gains, switch=scenario.switch_rule())
    # the env's frame has its origin where the vehicle starts: the logged position at control
    # start, ``start_offset_m`` from the set-point
    start = np.asarray(scenario.start_offset_m, dtype=np.float64)
    obs, info = env.reset(seed=seed, options={"set_point_m": -start})
    controller.reset()
    schedule = [(t, np.asarray(p, dtype=np.float64) - start) for t, p in scenario.setpoint_schedule]
    changes = list(scenario.gain_changes)
    dt = float(base.config.control_dt_s)
    origin = np.asarray(scenario.setpoint0_m) + start  # of the env's frame, in the tunnel's
    n_max = int(math.ceil(scenario.duration_s / dt)) + 1
    t = np.empty(n_max)
    pos, sp, vel, att, true_att = (np.empty((n_max, 3)) for _ in range(5))
    throttle, flap, volt, cmd_pitch, elevator, rudder = (np.empty(n_max) for _ in range(6))
    integrators = np.full((n_max, 3), np.nan)  # roll, pitch, yaw: the loop has no roll integrator
    mode = np.empty(n_max, dtype=np.int64)
    k = 0
    terminated = truncated = False
    while not (terminated or truncated):
        now = k * dt
        while schedule and schedule[0][0] <= now + 1e-9:
            obs = base.move_set_point(schedule.pop(0)[1])
        while changes and changes[0].t_s <= now + 1e-9:
            change = changes.pop(0)
            base.set_attitude_gains(change.gains.attitude_gains(scenario.attitude_call_rate_hz))
            controller.set_gains(change.gains.cascade_gains())
        action, _ = controller.predict(obs)
        obs, _, terminated, truncated, info = env.step(action)
        t[k] = scenario.start_s + info["sim_time_s"]
        set_point = base.set_point_m + origin
        sp[k] = set_point
        pos[k] = info["position_error_m"] + set_point
        vel[k] = info["velocity_mps"]
        att[k] = obs[7:10]  # the AHRS estimate, as the vehicle logged its attitude
        true_att[k] = info["attitude_deg"]
        throttle[k] = info["throttle_pct"]
        flap[k] = info["flap_frequency_hz"]
        volt[k] = info["battery_voltage_v"]
        cmd_pitch[k] = math.radians(controller.last_command[0, 0])
        elevator[k], rudder[k] = base.sim.surface_commands(0)  # a snapshot, as the telemetry's
        integrators[k, 1:] = base.sim.attitude_integrators(0)
        mode[k] = SPEEDCTRL_CONTROL if controller.correcting[0] else SPEEDCTRL_ADAPT
        k += 1
    reason = ""
    if terminated:
        reason = next(
            (f for f in ("numerical_error", "crashed", "out_of_bounds", "battery_empty") if info.get(f)), "terminated"
        )
    n = k
    block = None
    block_names: dict[int, str] = {}
    gains: dict[str, str] = {}
    if log_flight is not None:
        if log_flight.block is not None:
            block = np.asarray(log_flight.block.hold(t[:n]), dtype=np.int64)
        block_names = dict(log_flight.block_names)
        gains = dict(log_flight.gains)
    # the headings of the Paparazzi body frame: the tracking system's from the true attitude,
    # the AHRS's from the estimate (the firmware works in that frame, and the tracking system's
    # heading was defined in it: the 11 July firmware reset its AHRS heading to it)
    offset = scenario.pitch_offset_rad
    heading_tracked = pprz_from_fuselage(np.radians(true_att[:n]), offset)[:, 2]
    heading_ahrs = pprz_from_fuselage(att[:n], offset)[:, 2]
    trace = DenseTrace(
        t_s=t[:n],
        position_m=pos[:n],
        setpoint_m=sp[:n],
        euler_fus_rad=att[:n],
        throttle_pct=throttle[:n],
        flap_freq_hz=flap[:n],
        battery_v=volt[:n],
        ap_mode=np.full(n, AP_MODE_NAV, dtype=np.int64),
        in_flight=np.ones(n, dtype=np.int64),
        # only where the log has it: else the log's statistics count control from NAV on, and
        # the simulated flight's must too
        speedctrl_mode=mode[:n] if scenario.adaptation_s is not None else None,
        block=block,
        velocity_mps=vel[:n],
        cmd_pitch_rad=cmd_pitch[:n],
        heading_optitrack_rad=heading_tracked,
        heading_ahrs_rad=heading_ahrs,
        elevator_command=elevator[:n],
        rudder_command=rudder[:n],
        attitude_integrators=integrators[:n],
    )
    flight = sample_like_log(
        trace,
        pitch_offset_rad=scenario.pitch_offset_rad,
        name=f"{scenario.name} (simulated, seed {seed})",
        wind_speed_mps=scenario.wind_speed_mps,
        gains=gains,
        block_names=block_names,
    )
    if log_flight is not None:
        flight = dataclasses.replace(flight, settings_changes=_changes_in(log_flight, scenario))
    return SimulatedFlight(seed, flight, summarize(flight), bool(terminated), reason)


def _changes_in(flight: Flight, scenario: Scenario) -> tuple:
    """The logged settings changes within the replayed run (the statistics split on them)."""
    return tuple(c for c in flight.settings_changes if scenario.start_s < c.t_s < scenario.end_s)


# -- validation ----------------------------------------------------------------------------------
@dataclass(frozen=True)
class Quantity:
    """One figure compared: its name, unit, how to read it off a summary and its tolerance
    (absolute ``abs_tol`` or relative ``rel_tol``; the larger applies). ``scored`` False: a
    figure reported beside the log's without a tolerance (no verdict, not counted).
    ``circular``: an angle in degrees (a phase): the seeds' values are taken about their circular
    mean, and that within half a turn of the log's."""

    name: str
    unit: str
    getter: Any
    abs_tol: float = 0.0
    rel_tol: float = 0.0
    scored: bool = True
    circular: bool = False

    def tolerance(self, log_value: float) -> float:
        return max(self.abs_tol, self.rel_tol * abs(log_value))

    def describe_tolerance(self) -> str:
        if not self.scored:
            return "reported"
        parts = []
        if self.rel_tol:
            parts.append(f"{100 * self.rel_tol:.0f} %")
        if self.abs_tol:
            parts.append(f"{self.abs_tol:g} points" if self.unit == "%" else f"{self.abs_tol:g} {self.unit}")
        return " or ".join(parts)


def _nearest_turn(angle_deg: float, reference_deg: float) -> float:
    """``angle_deg`` plus the whole turns that bring it within half a turn of ``reference_deg``."""
    return reference_deg + (angle_deg - reference_deg + 180.0) % 360.0 - 180.0


def _reported(name: str, unit: str, part: str, read: Any, circular: bool = False) -> Quantity:
    """A figure reported without a verdict: ``read`` of the summary's ``part`` (None where a
    summary has none)."""

    def getter(s: FlightSummary) -> float | None:
        value = getattr(s, part)
        return None if not value else read(value)

    return Quantity(name, unit, getter, scored=False, circular=circular)


def _std(summary: FlightSummary, key: str) -> float | None:
    m = summary.attitude_deg.get(key)
    return None if m is None or m.n == 0 else float(m.std)


def _heading_key(summary: FlightSummary) -> str:
    """The heading the log has: the tracking system's (13 July), else the AHRS's."""
    return "optitrack_heading" if "optitrack_heading" in summary.attitude_deg else "ahrs_heading_4Hz"


def flight_quantities(log: FlightSummary) -> list[Quantity]:
    """The figures compared for a flight, with the issue's tolerances: steady rms per axis
    (35 % or 8 mm), PIV-ready share (15 points), heading and wing-axis-tilt spreads (40 %), the
    pitch command's spread where the log has it (40 %: what the fore/aft loop had to do), and
    that spread split into the command's drift (2 deg/min) and its spread about the drift (40 %),
    throttle mean (4 points), std (40 %) and creep (1 %/min), flap frequency (0.5 Hz), battery
    sag (35 %); the lateral rms before the yaw D gain switch of the hold flights (35 % or
    8 mm); per complete step its 10-90 % rise time (30 %), overshoot (15 points) and cross-axis
    excursion (50 %). Reported beside them without a verdict (the issue sets them no
    tolerance): the rudder command's mean, std and std of its 1 s means, the elevator command's
    mean and std of 1 s means (% of full deflection), the flap line's heading and roll phases to
    pitch (deg), the pitch and yaw integrators' means (% of their clamp), and the start-up's
    largest fore/aft and lateral deviation (mm), on-board pitch change (deg) and elevator
    command over its steady mean (% of full; :func:`~delfly_gym.flightlogs.statistics.startup_stats`)."""
    q: list[Quantity] = []
    for i, axis in enumerate("xyz"):
        q.append(Quantity(f"steady rms {axis}", "mm", lambda s, i=i: s.position.rms_mm[i], 8.0, 0.35))
    q.append(Quantity("PIV-ready share", "%", lambda s: 100.0 * s.position.piv_ready_share, 15.0))
    heading = _heading_key(log)
    label = "tracking" if heading == "optitrack_heading" else "AHRS"
    q.append(Quantity(f"heading std ({label})", "deg", lambda s, k=heading: _std(s, k), 0.0, 0.40))
    if heading != "ahrs_heading_4Hz":
        q.append(Quantity("heading std (AHRS)", "deg", lambda s: _std(s, "ahrs_heading_4Hz"), 0.0, 0.40))
    q.append(Quantity("wing-axis tilt std", "deg", lambda s: _std(s, "wing_axis_tilt"), 0.0, 0.40))
    if "cmd_pitch" in log.attitude_deg:
        q.append(Quantity("pitch command std", "deg", lambda s: _std(s, "cmd_pitch"), 0.0, 0.40))
    if log.pitch_command is not None:  # the std above split into a slow climb and the spread about it
        q.append(
            Quantity(
                "pitch command drift",
                "deg/min",
                lambda s: None if s.pitch_command is None else s.pitch_command.drift_deg_per_min,
                2.0,
            )
        )
        q.append(
            Quantity(
                "pitch command std about its drift",
                "deg",
                lambda s: None if s.pitch_command is None else s.pitch_command.detrended_std_deg,
                0.0,
                0.40,
            )
        )
    q.append(Quantity("throttle mean", "%", lambda s: s.throttle_flap.throttle_pct.mean, 4.0))
    q.append(Quantity("throttle std", "%", lambda s: s.throttle_flap.throttle_pct.std, 0.0, 0.40))
    q.append(Quantity("throttle creep", "%/min", lambda s: s.throttle_flap.throttle_drift_pct_per_min, 1.0))
    q.append(Quantity("flap frequency", "Hz", lambda s: s.throttle_flap.flap_freq_hz.mean, 0.5))
    q.append(Quantity("battery sag", "V/min", lambda s: s.battery.sag_v_per_min, 0.0, 0.35))
    if log.surface_commands is not None:
        for name, read in (
            ("rudder command mean", lambda c: 100.0 * c.rudder.mean),
            ("rudder command std", lambda c: 100.0 * c.rudder.std),
            ("rudder command std of 1 s means", lambda c: 100.0 * c.rudder_1s_std),
            ("elevator command mean", lambda c: 100.0 * c.elevator.mean),
            ("elevator command std of 1 s means", lambda c: 100.0 * c.elevator_1s_std),
        ):
            q.append(_reported(name, "% of full", "surface_commands", read))
    if log.flap_line is not None:  # the rocking's form: the on-board attitude's flap line
        for name, read in (
            ("AHRS flap line: heading phase to pitch", lambda f: f.heading_phase_deg),
            ("AHRS flap line: roll phase to pitch", lambda f: f.roll_phase_deg),
        ):
            q.append(_reported(name, "deg", "flap_line", read, circular=True))
    for axis in ("pitch", "yaw"):  # the trim the loop holds (the plant has no roll integrator)
        if log.attitude_integrators is not None and axis in log.attitude_integrators:
            name = f"{axis} integrator mean"
            q.append(
                _reported(
                    name,
                    "% of its clamp",
                    "attitude_integrators",
                    lambda d, a=axis: 100.0 * d[a].mean if a in d else None,
                )
            )
    if log.startup is not None:  # the first 15 s of the run: the launch's transient
        for name, unit, read in (
            ("start-up: largest fore/aft deviation", "mm", lambda u: 1000.0 * u.max_abs_deviation_x_m),
            ("start-up: largest lateral deviation", "mm", lambda u: 1000.0 * u.max_abs_deviation_y_m),
            ("start-up: on-board pitch change", "deg", lambda u: u.pitch_change_deg),
            (
                "start-up: elevator command over its steady mean",
                "% of full",
                lambda u: None if u.elevator_excess is None else 100.0 * u.elevator_excess,
            ),
        ):
            q.append(_reported(name, unit, "startup", read))
    if log.position_before_yaw_dgain is not None:
        q.append(
            Quantity(
                "lateral rms before the yaw D switch",
                "mm",
                lambda s: None if s.position_before_yaw_dgain is None else s.position_before_yaw_dgain.rms_mm[1],
                8.0,
                0.35,
            )
        )
    for j, step in enumerate(log.steps):
        if not step.complete:
            continue
        tag = f"step {j + 1} ({step.axis} {step.step_m:+.1f} m)"

        def _step(s: FlightSummary, j: int = j, axis: str = step.axis) -> Any:
            return s.steps[j] if j < len(s.steps) and s.steps[j].axis == axis else None

        q.append(Quantity(f"{tag} rise 10-90", "s", lambda s, f=_step: getattr(f(s), "rise_10_90_s", None), 0.0, 0.30))
        q.append(Quantity(f"{tag} overshoot", "%", lambda s, f=_step: getattr(f(s), "overshoot_pct", None), 15.0))
        for other in step.cross_axis_max_dev_mm:
            q.append(
                Quantity(
                    f"{tag} {other} excursion",
                    "mm",
                    lambda s, f=_step, o=other: f(s).cross_axis_max_dev_mm.get(o) if f(s) is not None else None,
                    0.0,
                    0.50,
                )
            )
    return q


@dataclass(frozen=True)
class Comparison:
    """One figure of a flight, logged and simulated: the simulation's mean and 10-90 % band
    over the seeds that gave a value, and whether the mean is within the tolerance."""

    quantity: str
    unit: str
    log: float | None
    sim_mean: float | None
    sim_p10: float | None
    sim_p90: float | None
    n_sim: int
    tolerance: float | None
    tolerance_text: str
    ok: bool | None
    scored: bool = True

    def as_dict(self) -> dict[str, Any]:
        return dataclasses.asdict(self)


def _finite(v: Any) -> float | None:
    return float(v) if v is not None and math.isfinite(float(v)) else None


def compare(log: FlightSummary, sims: Sequence[FlightSummary]) -> list[Comparison]:
    """Every :func:`flight_quantities` figure of ``log`` beside the simulated flights'."""
    out = []
    for q in flight_quantities(log):
        lv = _finite(q.getter(log))
        values = [v for v in (_finite(q.getter(s)) for s in sims) if v is not None]
        if values and q.circular:
            ang = np.radians(values)
            centre = math.degrees(math.atan2(float(np.mean(np.sin(ang))), float(np.mean(np.cos(ang)))))
            centre = centre if lv is None else _nearest_turn(centre, lv)
            values = [_nearest_turn(v, centre) for v in values]
        if values:
            mean = float(np.mean(values))
            p10, p90 = (float(x) for x in np.percentile(values, [10, 90]))
        else:
            mean = p10 = p90 = None
        tol = q.tolerance(lv) if lv is not None and q.scored else None
        ok = None if tol is None or mean is None else bool(abs(mean - lv) <= tol)
        out.append(
            Comparison(q.name, q.unit, lv, mean, p10, p90, len(values), tol, q.describe_tolerance(), ok, q.scored)
        )
    return out


@dataclass(frozen=True)
class FlightValidation:
    """A logged flight, its scenario, its replays and the comparison of their figures."""

    name: str
    scenario: Scenario
    log: Flight
    log_summary: FlightSummary
    replays: tuple[SimulatedFlight, ...]
    comparisons: tuple[Comparison, ...]

    @property
    def crashes(self) -> int:
        return sum(r.terminated for r in self.replays)

    def as_dict(self) -> dict[str, Any]:
        return {
            "flight": self.name,
            "wind_speed_mps": self.scenario.wind_speed_mps,
            "replayed_s": [self.scenario.start_s, self.scenario.end_s],
            "adaptation_s": self.scenario.adaptation_s,
            "initial_voltage_v": self.scenario.initial_voltage_v,
            "ahrs_heading_reset": self.scenario.ahrs_heading_reset,
            "ahrs_rate_low_pass": self.scenario.ahrs_rate_low_pass,
            "ahrs_startup_error_deg": list(self.scenario.ahrs_startup_error_deg),
            "ahrs_startup_spread_deg": self.scenario.ahrs_startup_spread_deg,
            "ahrs_startup_bias_deg_s": list(self.scenario.ahrs_startup_bias_deg_s),
            "ahrs_startup_bias_time_s": self.scenario.ahrs_startup_bias_time_s,
            "ahrs_flapping_before_s": self.scenario.ahrs_flapping_before_s,
            "start_offset_m": list(self.scenario.start_offset_m),
            "start_offset_clipped": self.scenario.start_offset_clipped,
            "wind_speed_changes": [list(c) for c in self.scenario.wind_speed_changes],
            "gain_changes": [
                {"t_s": self.scenario.start_s + c.t_s, "variable": c.variable, "value": c.value}
                for c in self.scenario.gain_changes
            ],
            "seeds": [r.seed for r in self.replays],
            "crashes": self.crashes,
            "end_reasons": [r.end_reason for r in self.replays if r.terminated],
            "quantities": [c.as_dict() for c in self.comparisons],
        }


def _replay_job(args: tuple) -> SimulatedFlight:
    path, seed, env_kwargs, tunnel, call_rate, settled, startup_error = args  # tunnel: a TunnelCondition or None
    from delfly_gym.flightlogs import read_flight

    flight = read_flight(path)
    scenario = Scenario.from_flight(flight)
    if settled:
        scenario = scenario.settled()
    elif startup_error is not None:
        scenario = dataclasses.replace(scenario, ahrs_startup_error_deg=startup_error)
    if tunnel is not None:
        scenario = dataclasses.replace(scenario, tunnel=tunnel)
    if call_rate is not None:
        scenario = dataclasses.replace(scenario, attitude_call_rate_hz=call_rate)
    return fly_scenario(scenario, seed, env_kwargs=env_kwargs, log_flight=flight)


def validate(
    log_paths: Sequence[str],
    seeds: int = 10,
    first_seed: int = 0,
    env_kwargs: dict[str, Any] | None = None,
    workers: int = 1,
    progress: bool = True,
    pool: Any = None,
    tunnel: str | TunnelCondition | None = None,
    attitude_call_rate_hz: float | None = None,
    ahrs_startup: bool = True,
    ahrs_startup_error_deg: tuple[float, float] | None = None,
) -> list[FlightValidation]:
    """Replay every flight ``seeds`` times (seeds ``first_seed ..``) and compare its figures
    with the log's (:func:`compare`). ``workers`` > 1 flies the replays in spawned processes;
    ``pool``: an executor to fly them in instead (kept across calls by a fit). ``tunnel``: the
    tunnel condition to fly, or its name (:data:`~delfly_gym.plant.tunnel.TUNNEL_CONDITIONS`;
    None: the scenario's, the campaign's tuning days); ``env_kwargs`` override it.
    ``attitude_call_rate_hz``: the rate the on-board attitude loop runs at
    (:class:`~delfly_gym.plant.attitude.AttitudeGains`; None: the scenario's, 256 Hz).
    ``ahrs_startup``: start each replay with the campaign's AHRS error at control start
    (:data:`CONTROL_START_AHRS_ERROR_DEG`); False: a settled AHRS (:meth:`Scenario.settled`).
    ``ahrs_startup_error_deg``: another mean start-up error (roll, pitch; deg) for every flight
    (None: the campaign's; each flight's draw of the spread and its flapping before control start
    still apply; ignored with a settled AHRS).

    Raises:
        ValueError: ``seeds`` or ``workers`` below 1, or a log that cannot be replayed.
    """
    from delfly_gym.flightlogs import read_flight

    if seeds < 1:
        raise ValueError(f"seeds must be >= 1, got {seeds}")
    if workers < 1:
        raise ValueError(f"workers must be >= 1, got {workers}")
    if tunnel is not None:
        tunnel = tunnel_condition(tunnel)  # a clear error before any flying
    flights = [read_flight(p) for p in log_paths]
    summaries = [summarize(f) for f in flights]
    scenarios = [Scenario.from_flight(f) for f in flights]
    if tunnel is not None:
        scenarios = [dataclasses.replace(sc, tunnel=tunnel) for sc in scenarios]
    if attitude_call_rate_hz is not None:  # checked by the scenario, before any flying
        scenarios = [dataclasses.replace(sc, attitude_call_rate_hz=attitude_call_rate_hz) for sc in scenarios]
    if not ahrs_startup:
        scenarios = [sc.settled() for sc in scenarios]
        ahrs_startup_error_deg = None
    elif ahrs_startup_error_deg is not None:  # checked by the scenario, before any flying
        if isinstance(ahrs_startup_error_deg, list):
            ahrs_startup_error_deg = tuple(ahrs_startup_error_deg)
        scenarios = [dataclasses.replace(sc, ahrs_startup_error_deg=ahrs_startup_error_deg) for sc in scenarios]
        ahrs_startup_error_deg = scenarios[0].ahrs_startup_error_deg if scenarios else None
    jobs = [
        (str(p), first_seed + k, env_kwargs, tunnel, attitude_call_rate_hz, not ahrs_startup, ahrs_startup_error_deg)
        for p in log_paths
        for k in range(seeds)
    ]
    results: list[SimulatedFlight] = run_jobs(
        _replay_job, jobs, workers, desc="replaying flights", unit="flight", progress=progress, pool=pool
    )
    out = []
    for i, (flight, summary, scenario) in enumerate(zip(flights, summaries, scenarios, strict=True)):
        replays = tuple(results[i * seeds : (i + 1) * seeds])
        sims = [r.summary for r in replays]
        out.append(FlightValidation(flight.name, scenario, flight, summary, replays, tuple(compare(summary, sims))))
    return out


def lateral_d_gain_effect(validations: Sequence[FlightValidation]) -> Comparison | None:
    """The campaign's lateral D gain effect at 0.8 m/s: the steady lateral rms of the hold
    flight flown with lateral D gain 0 (before its yaw D switch) over the mean of the step
    flights' (D 0.75), logged and simulated (tolerance 35 %); None without both kinds."""
    holds = [v for v in validations if v.log_summary.kind == "hold" and abs(v.scenario.wind_speed_mps - 0.8) < 1e-6]
    steps = [v for v in validations if v.log_summary.kind == "steps" and abs(v.scenario.wind_speed_mps - 0.8) < 1e-6]
    holds = [v for v in holds if v.scenario.gains.lateral_d == 0.0]
    steps = [v for v in steps if v.scenario.gains.lateral_d > 0.0]
    if not holds or not steps:
        return None

    def hold_rms(s: FlightSummary) -> float:
        p = s.position_before_yaw_dgain or s.position
        return p.rms_mm[1]

    log_ratio = np.mean([hold_rms(v.log_summary) for v in holds]) / np.mean(
        [v.log_summary.position.rms_mm[1] for v in steps]
    )
    n = min(len(v.replays) for v in holds + steps)
    ratios = []
    for k in range(n):
        num = np.mean([hold_rms(v.replays[k].summary) for v in holds])
        den = np.mean([v.replays[k].summary.position.rms_mm[1] for v in steps])
        if math.isfinite(num) and math.isfinite(den) and den > 0:
            ratios.append(num / den)
    if not ratios:
        return None
    mean = float(np.mean(ratios))
    tol = 0.35 * float(log_ratio)
    p10, p90 = (float(x) for x in np.percentile(ratios, [10, 90]))
    return Comparison(
        "lateral rms, hold (lateral D 0) / steps (D 0.75), 0.8 m/s",
        "-",
        float(log_ratio),
        mean,
        p10,
        p90,
        len(ratios),
        tol,
        "35 %",
        bool(abs(mean - log_ratio) <= tol),
    )


def _fmt(v: float | None, digits: int = 2) -> str:
    return "-" if v is None else f"{v:.{digits}f}"


def _startup_note(s: Scenario) -> str:
    roll, pitch = s.ahrs_startup_error_deg
    shift = s.ahrs_startup_bias_deg_s
    if roll == pitch == 0.0 and s.ahrs_startup_spread_deg == 0.0 and not any(shift):
        return ", AHRS settled at control start"
    note = f", AHRS off by {roll:g} / {pitch:g} deg (roll / pitch) at the flapping's start"
    if any(shift):
        note += (
            f" with a gyro-bias shift of {shift[0]:g} / {shift[1]:g} deg/s decaying in {s.ahrs_startup_bias_time_s:g} s"
        )
    note += f", {s.ahrs_flapping_before_s:.1f} s of flapping before control" if s.ahrs_flapping_before_s else ""
    if any(s.start_offset_m):
        x, y, z = s.start_offset_m
        note += f"; starting {x:+.2f} / {y:+.2f} / {z:+.2f} m (x / y / z) from the set-point, as logged"
        note += f" (clipped to +-{MAX_START_OFFSET_M:g} m)" if s.start_offset_clipped else ""
    if s.wind_speed_changes:
        changes = ", ".join(f"{v:g} m/s at {t:.1f} s" for t, v in s.wind_speed_changes)
        note += f"; the tunnel-speed setting changes during the run, not replayed: {changes}"
    return note


def format_validation(v: FlightValidation) -> str:
    """A flight's table (markdown): quantity | log | simulation mean [10-90 %] | tolerance | ok."""
    s = v.scenario
    lines = [
        f"### {v.name}: {v.log_summary.kind} at {s.wind_speed_mps:.1f} m/s, {len(v.replays)} seeds, "
        f"{v.crashes} crashed"
        + (", AHRS heading reset at every tracking packet" if s.ahrs_heading_reset else "")
        + (f", AHRS rate low-pass {s.ahrs_rate_low_pass:g}" if s.ahrs_rate_low_pass > 1.0 else "")
        + _startup_note(s),
        "",
        "| quantity | log | simulation mean [10-90 %] | tolerance | ok |",
        "|---|---|---|---|---|",
    ]
    for c in v.comparisons:
        digits = 3 if c.unit == "V/min" else (2 if c.unit in ("deg", "Hz", "%/min", "s") else 1)
        sim = (
            "-"
            if c.sim_mean is None
            else f"{_fmt(c.sim_mean, digits)} [{_fmt(c.sim_p10, digits)}, {_fmt(c.sim_p90, digits)}]"
        )
        ok = "-" if c.ok is None else ("yes" if c.ok else "**no**")
        lines.append(f"| {c.quantity} [{c.unit}] | {_fmt(c.log, digits)} | {sim} | {c.tolerance_text} | {ok} |")
    return "\n".join(lines)


_SUMMARY_ROWS = (
    "steady rms x",
    "steady rms y",
    "steady rms z",
    "PIV-ready share",
    "heading std (tracking)",
    "heading std (AHRS)",
    "wing-axis tilt std",
    "pitch command std",
    "pitch command drift",
    "pitch command std about its drift",
    "throttle mean",
    "throttle std",
    "throttle creep",
    "flap frequency",
    "battery sag",
    "lateral rms before the yaw D switch",
    "rudder command mean",
    "rudder command std",
    "rudder command std of 1 s means",
    "elevator command mean",
    "elevator command std of 1 s means",
    "pitch integrator mean",
    "yaw integrator mean",
    "AHRS flap line: heading phase to pitch",
    "AHRS flap line: roll phase to pitch",
    "start-up: largest fore/aft deviation",
    "start-up: largest lateral deviation",
    "start-up: on-board pitch change",
    "start-up: elevator command over its steady mean",
)
_MONTHS = ("Jan", "Feb", "Mar", "Apr", "May", "Jun", "Jul", "Aug", "Sep", "Oct", "Nov", "Dec")


def _flight_label(v: FlightValidation) -> str:
    """``11 Jul 20:19, hold 0.8 m/s`` for a Paparazzi log name ``16_07_11__20_19_38``."""
    parts = v.name.split("_")
    when = v.name
    if len(parts) >= 6 and all(p.isdigit() for p in parts[:3] + parts[4:6]) and 1 <= int(parts[1]) <= 12:
        when = f"{int(parts[2])} {_MONTHS[int(parts[1]) - 1]} {parts[4]}:{parts[5]}"
    return f"{when}, {v.log_summary.kind} {v.scenario.wind_speed_mps:g} m/s"


def summary_table(results: Sequence[FlightValidation], effect: Comparison | None = None) -> str:
    """Every flight as a column (markdown): ``log / simulation mean`` per figure, ``**x**``
    where outside its tolerance, ``-`` where the log lacks it; the step figures and all figures
    as counts within tolerance; then the campaign's figure (``effect``, the lateral D-gain
    effect) and the count over everything."""
    head = "| log / simulation (mean) | " + " | ".join(_flight_label(v) for v in results) + " | tolerance |"
    lines = [head, "|" + "---|" * (len(results) + 2)]
    tables = [{c.quantity: c for c in v.comparisons} for v in results]
    for name in _SUMMARY_ROWS:
        found = [t[name] for t in tables if name in t]
        if not found:
            continue
        unit, tolerance = found[0].unit, found[0].tolerance_text
        digits = 3 if unit == "V/min" else (2 if unit in ("deg", "Hz", "%/min") else 1)
        cells = []
        for t in tables:
            c = t.get(name)
            if c is None or c.log is None:
                cells.append("-")
            else:
                cells.append(
                    f"{_fmt(c.log, digits)} / {_fmt(c.sim_mean, digits)}" + ("" if c.ok or not c.scored else " **x**")
                )
        lines.append(f"| {name} [{unit}] | " + " | ".join(cells) + f" | {tolerance} |")

    def count(v: FlightValidation, steps: bool) -> str:
        rows = [c for c in v.comparisons if c.ok is not None and c.quantity.startswith("step ") == steps]
        return f"{sum(c.ok for c in rows)}/{len(rows)}" if rows else "-"

    lines.append(
        "| step figures within tolerance (rise 10-90, overshoot, cross-axis excursion) | "
        + " | ".join(count(v, True) for v in results)
        + " | 30 %, 15 points, 50 % |"
    )
    every = [sum(bool(c.ok) for c in v.comparisons) for v in results]
    known = [sum(c.ok is not None for c in v.comparisons) for v in results]
    lines.append(
        "| all figures within tolerance | " + " | ".join(f"{a}/{b}" for a, b in zip(every, known, strict=True)) + " | |"
    )
    n_ok, n_all = sum(every), sum(known)
    if effect is not None:
        lines.append("")
        lines.append(
            f"Campaign: {effect.quantity}: log {_fmt(effect.log)}, simulation {_fmt(effect.sim_mean)} "
            f"[{_fmt(effect.sim_p10)}, {_fmt(effect.sim_p90)}], tolerance {effect.tolerance_text}: "
            f"{'within' if effect.ok else 'outside'}."
        )
        n_ok, n_all = n_ok + int(bool(effect.ok)), n_all + 1
    lines.append("")
    lines.append(f"{n_ok}/{n_all} figures within tolerance in all.")
    return "\n".join(lines)


def main(argv: Sequence[str] | None = None) -> int:
    """``python -m baselines.replay validate [LOG ...] [--seeds N] [--json] [--out DIR]``."""
    import argparse
    import json
    import os
    from pathlib import Path

    from delfly_gym.flightlogs import resolve_log, shipped_log_paths
    from delfly_gym.flightlogs.plots import overlay_figure, startup_figure, step_overlay_figure

    parser = argparse.ArgumentParser(
        prog="python -m baselines.replay",
        description="Replay logged flights of the paper's campaign in the simulator and compare their figures.",
    )
    sub = parser.add_subparsers(dest="command", required=True)
    p = sub.add_parser("validate", help="replay flights and print log | simulation | tolerance | ok per flight")
    p.add_argument(
        "logs",
        nargs="*",
        help="Paparazzi .log files (their .data beside them) or names of shipped flights (default: the shipped five)",
    )
    p.add_argument("--seeds", type=int, default=10, help="simulated flights per log (default 10)")
    p.add_argument("--first-seed", type=int, default=0, help="the first seed (default 0)")
    p.add_argument("--json", action="store_true", help="print machine-readable results instead of tables")
    p.add_argument("--out", type=Path, default=Path("results/replay"), help="folder for JSON, tables and figures")
    p.add_argument("--workers", type=int, default=os.cpu_count() or 1, help="processes (default: all cores)")
    p.add_argument("--no-figures", action="store_true", help="skip the figures")
    p.add_argument(
        "--tunnel",
        choices=sorted(TUNNEL_CONDITIONS),
        default=TUNING_DAYS_2016_07.name,
        help="the tunnel's condition to fly (default: the campaign's tuning days, when the logs were flown; "
        "piv-days: the plant's defaults, calibrated on the paper's PIV flights; tuning-days-2016-07-intermittent: "
        "the tuning days with calm and gusty spells, as the 13 July flights show them)",
    )
    p.add_argument(
        "--attitude-call-rate",
        type=float,
        default=FIRMWARE_CALL_RATE_HZ,
        metavar="HZ",
        help="the rate the on-board attitude loop runs at: 256 (default, the campaign firmware's: its speed "
        "control calls it at 256 Hz) or 512 (the nominal rate its reference model and integrator assume)",
    )
    p.add_argument(
        "--settled-ahrs",
        action="store_true",
        help="start every replay with a settled AHRS instead of the campaign's roll and pitch error at control "
        "start, which the firmware's complementary filter removes in about 44 s (the plant's 0.3 replays)",
    )
    p.add_argument(
        "--ahrs-startup-error",
        metavar="ROLL,PITCH",
        help="start every replay with this mean AHRS roll and pitch error (deg, Paparazzi frame) instead of the "
        "campaign's (each flight's draw of its spread and its flapping before control start still apply; "
        "--settled-ahrs for none; write a negative one with '=': --ahrs-startup-error="
        f"{CONTROL_START_AHRS_ERROR_DEG[0]:g},{CONTROL_START_AHRS_ERROR_DEG[1]:g})",
    )
    add_set_argument(p)
    args = parser.parse_args(argv)
    startup_error = None
    if args.ahrs_startup_error is not None:
        if args.settled_ahrs:
            parser.error("--ahrs-startup-error and --settled-ahrs exclude each other")
        parts = args.ahrs_startup_error.split(",")
        try:
            startup_error = tuple(float(x) for x in parts)
        except ValueError:
            startup_error = ()
        if len(startup_error) != 2 or not all(math.isfinite(x) for x in startup_error):
            parser.error(
                f"--ahrs-startup-error must be ROLL,PITCH in deg (two finite numbers), got {args.ahrs_startup_error!r}"
            )
    try:
        overrides = plant_overrides(args.set)
    except ValueError as exc:
        parser.error(str(exc))
    for x in args.set:  # what each flight's firmware and start set (Scenario.env_kwargs) is not the plant's
        name = x.partition("=")[0].strip()
        if name in {f"ahrs.{f}" for f in SCENARIO_AHRS_FIELDS}:
            parser.error(
                f"--set {x!r}: a replay takes {name} from the flight (its airframe defines and the campaign's "
                "start-up error; --settled-ahrs starts settled, --ahrs-startup-error=ROLL,PITCH sets another)"
            )
    if not (math.isfinite(args.attitude_call_rate) and args.attitude_call_rate > 0.0):
        parser.error(f"--attitude-call-rate must be a finite number > 0 (Hz), got {args.attitude_call_rate}")

    paths = [str(resolve_log(x)) for x in args.logs] or [str(x) for x in shipped_log_paths()]
    for path in paths:
        if not Path(path).is_file():
            parser.error(
                f"no such log: {path} (a .log path with its .data beside it, or a shipped flight's name: "
                "python -m delfly_gym.flightlogs list)"
            )
    try:
        results = validate(
            paths,
            seeds=args.seeds,
            first_seed=args.first_seed,
            env_kwargs=overrides or None,
            workers=args.workers,
            progress=True,
            tunnel=args.tunnel,
            attitude_call_rate_hz=args.attitude_call_rate,
            ahrs_startup=not args.settled_ahrs,
            ahrs_startup_error_deg=startup_error,
        )
    except ValueError as exc:
        parser.error(str(exc))
    effect = lateral_d_gain_effect(results)
    doc = {
        "command": "python -m baselines.replay " + " ".join(argv if argv is not None else __import__("sys").argv[1:]),
        "seeds": list(range(args.first_seed, args.first_seed + args.seeds)),
        "tunnel": dataclasses.asdict(tunnel_condition(args.tunnel)),
        "attitude_call_rate_hz": args.attitude_call_rate,
        "ahrs_startup_error_deg": [0.0, 0.0]
        if args.settled_ahrs
        else list(startup_error if startup_error is not None else CONTROL_START_AHRS_ERROR_DEG),
        "ahrs_startup_spread_deg": 0.0 if args.settled_ahrs else CONTROL_START_AHRS_SPREAD_DEG,
        "ahrs_startup_bias_deg_s": [0.0, 0.0] if args.settled_ahrs else list(CONTROL_START_AHRS_BIAS_DEG_S),
        "ahrs_startup_bias_time_s": CONTROL_START_AHRS_BIAS_TIME_S,
        "set": list(args.set),
        "flights": [v.as_dict() for v in results],
        "campaign": [effect.as_dict()] if effect else [],
    }
    n_ok = sum(bool(c.ok) for v in results for c in v.comparisons) + int(bool(effect and effect.ok))
    n_all = sum(c.ok is not None for v in results for c in v.comparisons) + int(effect is not None)
    doc["within_tolerance"] = [n_ok, n_all]
    args.out.mkdir(parents=True, exist_ok=True)
    (args.out / "validation.json").write_text(json.dumps(doc, indent=2) + "\n")
    tables = [format_validation(v) for v in results]
    if effect:
        tables.append(
            "### campaign\n\n| quantity | log | simulation mean [10-90 %] | tolerance | ok |\n|---|---|---|---|---|\n"
            f"| {effect.quantity} | {effect.log:.2f} | {effect.sim_mean:.2f} [{effect.sim_p10:.2f}, "
            f"{effect.sim_p90:.2f}] | {effect.tolerance_text} | {'yes' if effect.ok else '**no**'} |"
        )
    tables.append(
        f"{n_ok}/{n_all} figures within tolerance (tunnel: {args.tunnel}; "
        f"attitude loop at {args.attitude_call_rate:g} Hz; "
        + (
            "settled AHRS"
            if args.settled_ahrs
            else "the campaign's AHRS start-up error"
            if startup_error is None
            else f"AHRS start-up error {startup_error[0]:g} / {startup_error[1]:g} deg"
        )
        + "".join(f"; {x}" for x in args.set)
        + ")"
    )
    (args.out / "validation.md").write_text("\n\n".join(tables) + "\n")
    summary = summary_table(results, effect)
    (args.out / "validation_summary.md").write_text(summary + "\n")
    if not args.no_figures:
        for v in results:
            sims = [r.flight for r in v.replays]
            overlay_figure(v.log, sims, args.out / f"{v.name}.png")
            step_overlay_figure(v.log, sims, args.out / f"{v.name}_steps.png")
            startup_figure(v.log, sims, args.out / f"{v.name}_startup.png")
    if args.json:
        print(json.dumps(doc, indent=2))
    else:
        print("\n\n".join(tables))
        print("\n" + summary)
        print(
            f"wrote {args.out}/validation.json, validation.md, validation_summary.md"
            + ("" if args.no_figures else " and the figures")
        )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
