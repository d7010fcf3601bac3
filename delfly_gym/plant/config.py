"""The configuration of a simulated tunnel flight: :class:`PlantConfig`, one frozen, validated
dataclass of every switch, scale and component parameter."""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np
from numba.extending import register_jitable

from .actuators import AirframeParams, ServoParams
from .aero import AeroParams
from .attitude import AttitudeGains
from .battery import BatteryParams
from .checks import is_real_number
from .drive import DriveParams
from .sensors import AhrsParams, LinkParams
from .turbulence import tunnel_turbulence_intensity

MIN_WIND_SPEED_MPS = 0.4
MAX_WIND_SPEED_MPS = 5.0
MIN_SAMPLES_PER_FLAP = 16
# The settings that may differ between the vehicles of one simulator (one batch): the tunnel
# speed (and what defaults from it), the airframe randomisation and the battery's charge.
PER_VEHICLE_FIELDS = (
    "wind_speed_mps",
    "turbulence_intensity",
    "attitude_gains",
    "domain_randomization",
    "initial_charge",
    "initial_voltage_v",
)


def _check_range(name: str, value: float, lo: float, hi: float) -> None:
    if not (is_real_number(value) and math.isfinite(value) and lo <= value <= hi):
        raise ValueError(f"{name} must be a number in [{lo}, {hi}], got {value!r}")


# the component parameter sets and their types
_COMPONENTS = {
    "aero": AeroParams,
    "airframe": AirframeParams,
    "drive": DriveParams,
    "servo": ServoParams,
    "battery_params": BatteryParams,
    "ahrs": AhrsParams,
    "link": LinkParams,
}


@dataclass(frozen=True)
class PlantConfig:
    """Everything that defines the simulated tunnel flight; every disturbance can be switched off
    (0 / False) or scaled.

    Attributes:
        wind_speed_mps: tunnel speed V_W, [0.4, 5.0] m/s.
        control_rate_hz: rate of the outer-loop commands (the tracking uplink runs at 30 Hz
            regardless), [1, 120] Hz.
        physics_substeps: physics substeps per control period; the physics rate
            ``control_rate_hz * physics_substeps`` must give at least 16 samples per flap cycle
            at the drive's maximum frequency. The on-board attitude loop runs at the physics rate.
        turbulence_intensity: gust std as a fraction of V_W, [0, 0.2]; None (default) takes
            the value calibrated for V_W
            (:func:`~delfly_gym.plant.turbulence.tunnel_turbulence_intensity`).
        turbulence_length_scale_m: Dryden length scale, [0.01, 10] m (calibrated: 0.5 m).
        lateral_gust_floor_mps: the open jet's lateral unsteadiness that does not scale with
            the tunnel speed, [0, 0.5] m/s: the lateral gusts' std is
            ``sqrt((turbulence_intensity V_W)^2 + floor^2)`` (at 0.8 m/s the jet meanders
            sideways more than its turbulence intensity says; identified on the flight logs).
        lateral_gust_floor_time_s: the floor's correlation time, [0, 600] s. 0 (default): the
            floor is part of the Dryden lateral gust (its filter, its time scale ``L / V_W``);
            > 0: it is the jet's own meander, an Ornstein-Uhlenbeck process of that time
            (the whole jet sways: a time set by the nozzle, not by the turbulence's 0.5 m),
            added to the Dryden lateral gust (then the turbulence's alone); its normal is
            drawn from the vehicle's stream once a control period and once at reset, only
            where it is on.
        wind_drift: std of the slow mean-speed drift as a fraction of V_W, [0, 0.2]
            (calibrated on the paper's table: 0.017).
        wind_drift_time_s: its correlation time, [0.1, 600] s.
        intermittency_calm_s, intermittency_gusty_s: the open jet's slow unsteadiness in
            episodes (off while both are 0, the default): the mean dwell times (s, both in
            [0.5, 600] when on) of the calm and the gusty spells of a two-state Markov chain
            whose intensity scales the mean-speed drift and the lateral gust floor (the drift
            by the intensity, the floor's share of the lateral gusts' variance by its square).
            The gusty spells' intensity (:attr:`intermittency_gusty_scale`) keeps the mean
            square intensity at 1 for sudden switches: over a long flight the drift's and the
            floor's stds are ``wind_drift`` and ``lateral_gust_floor_mps``, redistributed into
            spells (the ramp between spells lowers them by a few per cent).
        intermittency_calm_scale: the calm spells' intensity, [0, 1].
        intermittency_ramp_s: the intensity's time constant between spells, [0, 60] s.
        link_latency_scale: multiplies the network delay of every packet, [0, 10] (0: none).
        link_loss_probability: i.i.d. packet loss, [0, 0.9].
        link_outage_rate_hz: rate of multi-second link outages, [0, 1] per s.
        sensor_noise: scales marker noise, gyro noise and bias, AHRS errors (of the AHRS's
            start-up error only its spread), [0, 10].
        battery: simulate the LiPo's sag; False holds ``fixed_voltage_v``.
        initial_charge: state of charge at reset, [0.05, 1].
        initial_voltage_v: the loaded battery voltage at reset instead, [3.3, 4.1] V (e.g. a
            flight log's at control start); the charge is then the one that gives it in trim,
            and ``initial_charge`` is not used. None (default): from ``initial_charge``.
        fixed_voltage_v: battery voltage when ``battery`` is False, [3.0, 4.2] V.
        rocking: scales the flapping harmonic (the airframe's pitch and roll rocking and the
            autopilot board's rocking on its mount), [0, 5].
        misalignment: scales the airframe imperfections, [0, 5].
        domain_randomization: scale of per-episode airframe randomisation, [0, 3] (0: off).
        aero, airframe, drive, servo, battery_params, ahrs, link: component parameters.
        attitude_gains: the on-board loop's gains; None selects the paper's set for V_W.
    """

    wind_speed_mps: float = 1.2
    control_rate_hz: float = 30.0
    physics_substeps: int = 16
    turbulence_intensity: float | None = None
    turbulence_length_scale_m: float = 0.5
    lateral_gust_floor_mps: float = 0.015
    lateral_gust_floor_time_s: float = 0.0
    wind_drift: float = 0.017
    wind_drift_time_s: float = 10.0
    intermittency_calm_s: float = 0.0
    intermittency_gusty_s: float = 0.0
    intermittency_calm_scale: float = 0.3
    intermittency_ramp_s: float = 1.0
    link_latency_scale: float = 1.0
    link_loss_probability: float = 0.008
    link_outage_rate_hz: float = 1.0 / 120.0
    sensor_noise: float = 1.0
    battery: bool = True
    initial_charge: float = 0.85
    initial_voltage_v: float | None = None
    fixed_voltage_v: float = 3.7
    rocking: float = 1.0
    misalignment: float = 1.0
    domain_randomization: float = 0.0
    aero: AeroParams = field(default_factory=AeroParams.fitted)
    airframe: AirframeParams = field(default_factory=AirframeParams)
    drive: DriveParams = field(default_factory=DriveParams)
    servo: ServoParams = field(default_factory=ServoParams)
    battery_params: BatteryParams = field(default_factory=BatteryParams)
    ahrs: AhrsParams = field(default_factory=AhrsParams)
    link: LinkParams = field(default_factory=LinkParams)
    attitude_gains: AttitudeGains | None = None

    def __post_init__(self) -> None:
        for name, cls in _COMPONENTS.items():
            component = getattr(self, name)
            if not isinstance(component, cls):
                raise ValueError(f"{name} must be of type {cls.__name__}, got {component!r}")
            for f in dataclasses.fields(component):  # every number finite: checked before use
                values = getattr(component, f.name)
                if f.type in (bool, "bool"):  # a switch (AhrsParams.heading_reset_on_tracking)
                    if not isinstance(values, bool):
                        raise ValueError(f"{name}.{f.name} must be True or False, got {values!r}")
                    continue
                for v in values if isinstance(values, tuple) else (values,):
                    if not (is_real_number(v) and math.isfinite(v)):
                        raise ValueError(f"{name}.{f.name} must be a finite number, got {values!r}")
        if not (self.attitude_gains is None or isinstance(self.attitude_gains, AttitudeGains)):
            raise ValueError(f"attitude_gains must be an AttitudeGains or None, got {self.attitude_gains!r}")
        _check_range("wind_speed_mps", self.wind_speed_mps, MIN_WIND_SPEED_MPS, MAX_WIND_SPEED_MPS)
        _check_range("control_rate_hz", self.control_rate_hz, 1.0, 120.0)
        n_sub = self.physics_substeps
        if not (is_real_number(n_sub) and int(n_sub) == n_sub and 1 <= n_sub <= 1000):
            raise ValueError(f"physics_substeps must be an integer in [1, 1000], got {n_sub!r}")
        object.__setattr__(self, "physics_substeps", int(n_sub))
        physics_hz = self.control_rate_hz * self.physics_substeps
        needed = MIN_SAMPLES_PER_FLAP * self.drive.max_flap_hz
        if physics_hz < needed:
            raise ValueError(
                f"physics_substeps must make control_rate_hz * physics_substeps >= {needed:g} Hz "
                f"({MIN_SAMPLES_PER_FLAP} samples per flap cycle at {self.drive.max_flap_hz:g} Hz), "
                f"got {physics_hz:g} Hz"
            )
        if self.turbulence_intensity is None:
            object.__setattr__(self, "turbulence_intensity", tunnel_turbulence_intensity(self.wind_speed_mps))
        _check_range("turbulence_intensity", self.turbulence_intensity, 0.0, 0.2)
        _check_range("turbulence_length_scale_m", self.turbulence_length_scale_m, 0.01, 10.0)
        _check_range("lateral_gust_floor_mps", self.lateral_gust_floor_mps, 0.0, 0.5)
        _check_range("lateral_gust_floor_time_s", self.lateral_gust_floor_time_s, 0.0, 600.0)
        _check_range("wind_drift", self.wind_drift, 0.0, 0.2)
        _check_range("wind_drift_time_s", self.wind_drift_time_s, 0.1, 600.0)
        check_intermittency(self.intermittency_calm_s, self.intermittency_gusty_s, "")
        _check_range("intermittency_calm_scale", self.intermittency_calm_scale, 0.0, 1.0)
        _check_range("intermittency_ramp_s", self.intermittency_ramp_s, 0.0, 60.0)
        _check_range("link_latency_scale", self.link_latency_scale, 0.0, 10.0)
        _check_range("link_loss_probability", self.link_loss_probability, 0.0, 0.9)
        _check_range("link_outage_rate_hz", self.link_outage_rate_hz, 0.0, 1.0)
        _check_range("sensor_noise", self.sensor_noise, 0.0, 10.0)
        if not isinstance(self.battery, (bool, np.bool_)):
            raise ValueError(f"battery must be True or False, got {self.battery!r}")
        _check_range("initial_charge", self.initial_charge, 0.05, 1.0)
        if self.initial_voltage_v is not None:
            _check_range("initial_voltage_v", self.initial_voltage_v, 3.3, 4.1)
            if not self.battery:
                raise ValueError("initial_voltage_v needs battery=True (with battery=False use fixed_voltage_v)")
        _check_range("fixed_voltage_v", self.fixed_voltage_v, 3.0, 4.2)
        _check_range("rocking", self.rocking, 0.0, 5.0)
        _check_range("misalignment", self.misalignment, 0.0, 5.0)
        _check_range("domain_randomization", self.domain_randomization, 0.0, 3.0)
        object.__setattr__(self, "battery", bool(self.battery))
        for f in dataclasses.fields(self):  # numpy scalars as Python floats, one type downstream
            v = getattr(self, f.name)
            if f.name != "physics_substeps" and is_real_number(v):
                object.__setattr__(self, f.name, float(v))

    @property
    def physics_dt_s(self) -> float:
        return 1.0 / (self.control_rate_hz * self.physics_substeps)

    @property
    def intermittent(self) -> bool:
        """Whether the tunnel's slow unsteadiness comes in calm and gusty spells."""
        return self.intermittency_calm_s > 0.0

    @property
    def intermittency_gusty_scale(self) -> float:
        """The gusty spells' intensity (1.0 while the option is off): :func:`gusty_spell_intensity`."""
        if not self.intermittent:
            return 1.0
        return gusty_spell_intensity(
            self.intermittency_calm_s, self.intermittency_gusty_s, self.intermittency_calm_scale
        )

    @property
    def lateral_gust_std_mps(self) -> float:
        """The Dryden lateral gust's std (m/s): the turbulence's and the lateral floor's, or the
        turbulence's alone where the floor is the jet's meander (``lateral_gust_floor_time_s``
        > 0: :attr:`lateral_meander_std_mps`)."""
        if self.lateral_gust_floor_time_s > 0.0:
            return self.turbulence_intensity * self.wind_speed_mps
        return math.hypot(self.turbulence_intensity * self.wind_speed_mps, self.lateral_gust_floor_mps)

    @property
    def lateral_meander_std_mps(self) -> float:
        """The jet meander's std (m/s): the lateral floor where it has its own time, else 0."""
        return self.lateral_gust_floor_mps if self.lateral_gust_floor_time_s > 0.0 else 0.0

    @property
    def control_dt_s(self) -> float:
        return 1.0 / self.control_rate_hz

    def gains(self) -> AttitudeGains:
        """The on-board loop's configuration: ``attitude_gains`` or the paper's set for the
        tunnel speed, with the tunnel speed's pitch offset where it has none."""
        g = self.attitude_gains or AttitudeGains.for_wind_speed(self.wind_speed_mps)
        return g.resolved(self.wind_speed_mps)


@register_jitable
def gusty_spell_intensity(calm_s: float, gusty_s: float, calm_scale: float) -> float:
    """The gusty spells' intensity that keeps the calm-and-gusty chain's mean square intensity
    at 1 (for sudden switches; mean dwell times ``calm_s`` and ``gusty_s`` > 0, the calm
    spells' intensity ``calm_scale``): the one formula, for the configuration and the kernel."""
    p_calm = calm_s / (calm_s + gusty_s)
    return math.sqrt((1.0 - p_calm * calm_scale * calm_scale) / (1.0 - p_calm))


def check_intermittency(calm_s: float, gusty_s: float, owner: str) -> None:
    """``ValueError`` unless the two mean dwell times are both 0 (off) or both in [0.5, 600] s
    (``owner``: the class name to prefix the fields with, e.g. ``"TunnelCondition."``)."""
    _check_range(f"{owner}intermittency_calm_s", calm_s, 0.0, 600.0)
    _check_range(f"{owner}intermittency_gusty_s", gusty_s, 0.0, 600.0)
    if calm_s == 0.0 and gusty_s == 0.0:
        return
    for name, v in (("intermittency_calm_s", calm_s), ("intermittency_gusty_s", gusty_s)):
        if v < 0.5:
            raise ValueError(
                f"{owner}{name} must be in [0.5, 600] s when the intermittency is on "
                f"(both dwell times 0: off), got {v!r}"
            )


def check_compatible(configs: Sequence[PlantConfig]) -> None:
    """Raise ``ValueError`` unless ``configs`` differ only in :data:`PER_VEHICLE_FIELDS` (the
    vehicles of one simulator share the physics rates, the disturbances and the components)."""
    first = configs[0]
    same = {k: getattr(first, k) for k in PER_VEHICLE_FIELDS}
    for i, c in enumerate(configs[1:], start=1):
        if not isinstance(c, PlantConfig):
            raise ValueError(f"configs[{i}] must be a PlantConfig, got {type(c).__name__}")
        if dataclasses.replace(c, **same) != first:
            diff = [
                f.name
                for f in dataclasses.fields(PlantConfig)
                if f.name not in PER_VEHICLE_FIELDS and getattr(c, f.name) != getattr(first, f.name)
            ]
            raise ValueError(
                f"the vehicles of one batch may differ only in {', '.join(PER_VEHICLE_FIELDS)}; "
                f"configs[{i}] differs from configs[0] in {', '.join(diff)}"
            )
