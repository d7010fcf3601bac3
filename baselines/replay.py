"""A logged flight of the paper's campaign flown again in the simulator, and the two compared.

:class:`Scenario` reads off a :class:`~delfly_gym.flightlogs.Flight` what the real vehicle was
asked to do: the tunnel speed, the firmware gains at control start (guidance and speed-thrust to
the paper's cascade, the attitude gains to the simulated vehicle's own loop,
:class:`~baselines.firmware.FirmwareGains`), every in-flight gain change at its logged time
(the hold flights' yaw D gain 0 -> 200), the set-point schedule, the autonomous (NAV) run, the
adaptation phase (the speed control's switch to CONTROL, where logged) and the battery voltage
at control start. :func:`fly_scenario` flies it with :class:`~baselines.CascadeController` in
``DelFly-PositionHold-v0`` and samples the simulated flight as the telemetry sampled the real
one (:func:`delfly_gym.flightlogs.sample_like_log`), so that both go through the same
statistics (:func:`delfly_gym.flightlogs.summarize`). :func:`validate` does so for several
seeds per flight and sets every figure beside the log's, with a tolerance.

Timing: the simulated episode starts at the start of the longest NAV run of the log (control
start) and lasts until its end; simulated times are written in the log's clock, positions and
set-points in the log's tunnel coordinates (the simulated set-point starts where the logged one
was), so the two flights overlay directly.

Command line (``python -m baselines.replay --help``)::

    python -m baselines.replay validate [LOG ...] [--seeds N] [--json] [--out DIR]
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass
from typing import Any

import gymnasium as gym
import numpy as np

from delfly_gym import ENV_ID
from delfly_gym.flightlogs import DenseTrace, Flight, FlightSummary, sample_like_log, summarize
from delfly_gym.flightlogs.flight import AP_MODE_NAV, SPEEDCTRL_ADAPT, SPEEDCTRL_CONTROL
from delfly_gym.flightlogs.statistics import timeline

from .cascade import CascadeController, SwitchRule
from .firmware import FirmwareGains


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
        adaptation_s: the logged duration of the speed control's adaptation phase; None where
            the log does not record the speed-control mode (then the cascade's default
            :class:`~baselines.cascade.SwitchRule`).
        initial_voltage_v: the logged battery voltage at control start (0.1 V resolution).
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

    @property
    def duration_s(self) -> float:
        return self.end_s - self.start_s

    @classmethod
    def from_flight(cls, flight: Flight, summary: FlightSummary | None = None) -> Scenario:
        """The scenario of a logged flight (its longest NAV run).

        Raises:
            ValueError: the flight has no tunnel-speed setting or no NAV run of at least 10 s.
        """
        if flight.wind_speed_mps is None:
            raise ValueError(f"flight {flight.name} has no tunnel-speed setting; it cannot be replayed")
        summary = summary or summarize(flight)
        tl = timeline(flight)
        runs = _runs(tl.nav)
        if not runs:
            raise ValueError(f"flight {flight.name} has no autonomous (NAV) run")
        i0, i1 = max(runs, key=lambda r: tl.t_s[r[1]] - tl.t_s[r[0]])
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
        schedule = []
        for t, p in flight.setpoint_schedule:
            if start < t < end:
                schedule.append((t - start, tuple(float(a - b) for a, b in zip(p, sp0, strict=True))))

        adaptation = None
        if flight.speedctrl_mode is not None:
            sc = flight.speedctrl_mode.between(start - 1.0, end)
            control = sc.t_s[(sc.values == SPEEDCTRL_CONTROL) & (sc.t_s >= start - 1.0)]
            if len(control):
                adaptation = max(float(control[0]) - start, 0.0)

        volt = summary.battery.v_start_ctrl
        if volt is None:
            raise ValueError(f"flight {flight.name} has no battery voltage at control start")
        return cls(
            name=flight.name,
            wind_speed_mps=float(flight.wind_speed_mps),
            pitch_offset_rad=float(flight.pitch_offset_rad),
            start_s=start,
            end_s=end,
            gains=gains,
            gain_changes=tuple(changes),
            setpoint_schedule=tuple(schedule),
            setpoint0_m=sp0,  # type: ignore[arg-type]
            adaptation_s=adaptation,
            initial_voltage_v=float(volt),
        )

    def env_kwargs(self) -> dict[str, Any]:
        """The env arguments of the scenario (tunnel speed, episode length, the vehicle's
        attitude gains at control start, the battery at its logged voltage)."""
        return {
            "wind_speed_mps": self.wind_speed_mps,
            "episode_duration_s": self.duration_s,
            "attitude_gains": self.gains.attitude_gains(),
            "initial_voltage_v": min(max(self.initial_voltage_v, 3.3), 4.1),
        }

    def switch_rule(self) -> SwitchRule:
        """The adaptation-to-correction switch: at the logged time where the log has it."""
        if self.adaptation_s is None:
            return SwitchRule()
        return SwitchRule(min_adaptation_s=self.adaptation_s, max_adaptation_s=self.adaptation_s)


def _runs(mask: np.ndarray) -> list[tuple[int, int]]:
    """(first, last) indices of each run of True."""
    idx = np.flatnonzero(np.diff(np.r_[0, mask.astype(np.int8), 0]))
    return [(int(a), int(b) - 1) for a, b in zip(idx[::2], idx[1::2], strict=True)]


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
    scenario's. ``log_flight``: the logged flight, whose flight-plan block numbers and names the
    simulated flight carries (the statistics' target block) and whose airframe defines it keeps.
    """
    kwargs = {**scenario.env_kwargs(), **(env_kwargs or {})}
    env = gym.make(env_id, **kwargs)
    try:
        return _fly(env, scenario, seed, log_flight)
    finally:
        env.close()


def _fly(env: gym.Env, scenario: Scenario, seed: int, log_flight: Flight | None) -> SimulatedFlight:
    base = env.unwrapped
    controller = CascadeController.from_firmware(env, scenario.gains, switch=scenario.switch_rule())
    obs, info = env.reset(seed=seed)
    controller.reset()
    schedule = list(scenario.setpoint_schedule)
    changes = list(scenario.gain_changes)
    dt = float(base.config.control_dt_s)
    sp0 = np.asarray(scenario.setpoint0_m)
    n_max = int(math.ceil(scenario.duration_s / dt)) + 1
    t = np.empty(n_max)
    pos, sp, vel, att = (np.empty((n_max, 3)) for _ in range(4))
    heading, throttle, flap, volt, cmd_pitch = (np.empty(n_max) for _ in range(5))
    mode = np.empty(n_max, dtype=np.int64)
    k = 0
    terminated = truncated = False
    while not (terminated or truncated):
        now = k * dt
        while schedule and schedule[0][0] <= now + 1e-9:
            obs = base.move_set_point(np.asarray(schedule.pop(0)[1], dtype=np.float64))
        while changes and changes[0].t_s <= now + 1e-9:
            change = changes.pop(0)
            base.set_attitude_gains(change.gains.attitude_gains())
            controller.set_gains(change.gains.cascade_gains())
        action, _ = controller.predict(obs)
        obs, _, terminated, truncated, info = env.step(action)
        t[k] = scenario.start_s + info["sim_time_s"]
        set_point = base.set_point_m + sp0
        sp[k] = set_point
        pos[k] = info["position_error_m"] + set_point
        vel[k] = info["velocity_mps"]
        att[k] = obs[7:10]  # the AHRS estimate, as the vehicle logged its attitude
        heading[k] = math.radians(info["attitude_deg"][2])  # the tracking system's heading
        throttle[k] = info["throttle_pct"]
        flap[k] = info["flap_frequency_hz"]
        volt[k] = info["battery_voltage_v"]
        cmd_pitch[k] = math.radians(controller.last_command[0, 0])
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
        speedctrl_mode=mode[:n],
        block=block,
        velocity_mps=vel[:n],
        cmd_pitch_rad=cmd_pitch[:n],
        heading_optitrack_rad=heading[:n],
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
    (absolute ``abs_tol`` or relative ``rel_tol``; the larger applies)."""

    name: str
    unit: str
    getter: Any
    abs_tol: float = 0.0
    rel_tol: float = 0.0

    def tolerance(self, log_value: float) -> float:
        return max(self.abs_tol, self.rel_tol * abs(log_value))

    def describe_tolerance(self) -> str:
        parts = []
        if self.rel_tol:
            parts.append(f"{100 * self.rel_tol:.0f} %")
        if self.abs_tol:
            parts.append(f"{self.abs_tol:g} {self.unit}".strip())
        return " or ".join(parts)
