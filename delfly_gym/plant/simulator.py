"""The DelFly-in-the-tunnel plant: MuJoCo rigid bodies plus every component, for a batch of
vehicles. Free of Gymnasium: the env builds observations, rewards and terminations from it.

The vehicles of one batch may fly different tunnel speeds, airframe randomisations and battery
charges (:data:`~delfly_gym.plant.config.PER_VEHICLE_FIELDS`); each distinct configuration's
nominal airframe, gains, turbulence filter and trims are computed once (:class:`_Variant`).
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Sequence
from dataclasses import dataclass

import mujoco
import numpy as np

from .aero import ROLL_BIAS, YAW_BIAS
from .attitude import A_INT_PS, A_INT_TH, N_GAINS, AttitudeGains
from .battery import battery_current, charge_of_open_circuit_voltage, open_circuit_voltage
from .config import (
    MAX_WIND_SPEED_MPS,
    MIN_SAMPLES_PER_FLAP,
    MIN_WIND_SPEED_MPS,
    PER_VEHICLE_FIELDS,
    PlantConfig,
    check_compatible,
    is_real_number,
)
from .drive import throttle_of_frequency
from .dynamics import (
    C_ELEV,
    C_HEADING,
    C_MODE,
    C_PITCH,
    C_RUDDER,
    C_THROTTLE,
    HAVE_COMPILED_STEP,
    N_CMD,
    N_PLANT,
    N_SCRATCH,
    N_STATE,
    N_SUMMARY,
    Q_FINITE,
    S_ATT,
    S_ELEV_CMD,
    S_RUDDER,
    S_RUDDER_CMD,
    S_TIME,
    S_VOLT,
    CompiledPeriod,
    P,
    control_period,
    derive_plant,
    period_normals,
    summarize,
    turbulence_substeps,
)
from .mjcf import physics_model
from .randomisation import RANDOMISED_AERO, randomise_airframe
from .reset import (
    INIT_ATTITUDE,
    INIT_DRIVE_GAIN,
    INIT_FLAP_HZ,
    INIT_PITCH,
    INIT_POSITION,
    INIT_VELOCITY,
    INIT_VOLT,
    N_INIT,
    N_RESET,
    N_RESET_NORMALS,
    N_RESET_UNIFORMS,
    R_AVIONICS,
    R_CHARGE,
    R_DRIVE_POWER,
    R_EXACT,
    R_INT_LIMIT,
    R_K_I_THETA,
    R_LAST_SAMPLE_T,
    R_OFFSET,
    R_PITCH_OFFSET,
    R_PITCH_STD,
    R_SEND_PERIOD,
    R_SIGMA,
    R_VEL_STD,
    R_YAW_STD,
    write_resets,
)
from .sensors import (
    K_OUTAGE_UNTIL,
    N_CAPTURE_FIELDS,
    N_LINK_PARAMS,
    N_LINK_STATE,
    N_PACKET_FIELDS,
    PENDING_SIZE,
    RING_SIZE,
    LinkParams,
)
from .streams import N_STREAM_STATE, stream_seed
from .trim import Trim, solve_trim
from .turbulence import N_TURB_COEF, DrydenDiscretisation, discretise_dryden

_P_DRIVE_GAIN = P["drive_gain_hz_per_pct_v"]
_NO_ROWS = np.zeros(0, dtype=np.int64)
# vehicles per MuJoCo model: larger batches are split over several models (one model of 4,096
# free bodies fails to allocate; compiling one costs time quadratic in its bodies)
MAX_VEHICLES_PER_MODEL = 1024


class _Shard:
    """Vehicles ``lo .. hi - 1`` of a batch: their own MuJoCo model and data, and views of the
    batch's arrays for their rows."""

    def __init__(self, lo: int, hi: int, model: mujoco.MjModel, data: mujoco.MjData) -> None:
        self.lo, self.hi = lo, hi
        self.model, self.data = model, data
        self.bind()

    def bind(self) -> None:
        n = self.hi - self.lo
        self.qpos = self.data.qpos.reshape(n, 7)
        self.qvel = self.data.qvel.reshape(n, 6)
        self.qfrc = self.data.qfrc_applied.reshape(n, 6)

    def __getstate__(self) -> dict:
        return {k: getattr(self, k) for k in ("lo", "hi", "model", "data")}

    def __setstate__(self, state: dict) -> None:
        self.__dict__.update(state)
        self.bind()


__all__ = [
    "INIT_ATTITUDE",
    "INIT_DRIVE_GAIN",
    "INIT_FLAP_HZ",
    "INIT_PITCH",
    "INIT_POSITION",
    "INIT_VELOCITY",
    "INIT_VOLT",
    "MAX_VEHICLES_PER_MODEL",
    "MAX_WIND_SPEED_MPS",
    "MIN_SAMPLES_PER_FLAP",
    "MIN_WIND_SPEED_MPS",
    "N_INIT",
    "N_RESET_NORMALS",
    "N_RESET_UNIFORMS",
    "PER_VEHICLE_FIELDS",
    "RANDOMISED_AERO",
    "PlantConfig",
    "TunnelSimulator",
    "VehicleInit",
]


@dataclass
class VehicleInit:
    """The initial condition of one vehicle at reset (tunnel frame, SI)."""

    position_m: np.ndarray
    velocity_mps: np.ndarray
    attitude_rad: np.ndarray  # roll, pitch, yaw
    trim: Trim


def link_parameters(config: PlantConfig) -> LinkParams:
    """The tracking link's parameters with the configuration's scales applied."""
    link = config.link
    return dataclasses.replace(
        link,
        delay_min_s=link.delay_min_s * config.link_latency_scale,
        delay_median_extra_s=link.delay_median_extra_s * config.link_latency_scale,
        loss_probability=config.link_loss_probability,
        outage_rate_hz=config.link_outage_rate_hz,
        send_jitter_std_s=link.send_jitter_std_s * min(config.link_latency_scale, 1.0),
    )


def aero_vector(config: PlantConfig) -> np.ndarray:
    """The nominal airframe's aerodynamic coefficients (the imperfections scaled)."""
    ap = config.aero.to_array()
    s = config.misalignment
    ap[ROLL_BIAS] = config.airframe.roll_moment_bias_nm * s
    ap[YAW_BIAS] = config.airframe.yaw_moment_bias_nm * s
    return ap


def plant_vector(config: PlantConfig) -> np.ndarray:
    """The nominal vehicle's parameter row (the kernel's ``P`` layout), derived terms filled."""
    c = config
    airframe = c.airframe
    n = c.sensor_noise
    pp = np.zeros(N_PLANT)
    values = {
        "wind_speed_mps": c.wind_speed_mps,
        "drift_std": c.wind_drift,
        "drift_time_s": c.wind_drift_time_s,
        "drive_offset_hz": c.drive.offset_hz,
        "drive_gain_hz_per_pct_v": c.drive.gain_hz_per_pct_v,
        "drive_max_hz": c.drive.max_flap_hz,
        "drive_max_hz_per_v": c.drive.max_flap_hz_per_v,
        "motor_lag_s": c.drive.motor_lag_s,
        "servo_lag_s": c.servo.lag_s,
        "servo_rate_limit_rad_s": c.servo.rate_limit_rad_s,
        "servo_limit_rad": c.servo.limit_rad,
        "elevator_trim_rad": airframe.elevator_trim_rad * c.misalignment,
        "rudder_trim_rad": airframe.rudder_trim_rad * c.misalignment,
        "battery_capacity_mah": c.battery_params.capacity_mah,
        "battery_r0_ohm": c.battery_params.r0_ohm,
        "battery_r1_ohm": c.battery_params.r1_ohm,
        "battery_c1_f": c.battery_params.c1_f,
        "avionics_power_w": c.battery_params.avionics_power_w,
        "drive_power_w_per_hz3": c.battery_params.drive_power_w_per_hz3,
        "battery_enabled": 1.0 if c.battery else 0.0,
        "fixed_voltage_v": c.fixed_voltage_v,
        "rocking": c.rocking,
        "ahrs_roll_std_rad": c.ahrs.roll_error_std_rad * n,
        "ahrs_roll_time_s": c.ahrs.roll_error_time_s,
        "ahrs_pitch_std_rad": c.ahrs.pitch_error_std_rad * n,
        "ahrs_pitch_time_s": c.ahrs.pitch_error_time_s,
        "ahrs_heading_std_rad": c.ahrs.heading_error_std_rad * n,
        "ahrs_heading_time_s": c.ahrs.heading_error_time_s,
        "gyro_bias_std_rad_s": c.ahrs.gyro_bias_std_rad_s * n,
        "gyro_bias_time_s": c.ahrs.gyro_bias_time_s,
        "gyro_noise_std_rad_s": c.ahrs.gyro_noise_std_rad_s * n,
        "capture_period_s": 1.0 / c.link.capture_rate_hz,
        "marker_noise_scale": n,
        "mount_rocking_roll_rad_per_n": c.ahrs.mount_rocking_roll_rad_per_n,
        "mount_rocking_pitch_rad_per_n": c.ahrs.mount_rocking_pitch_rad_per_n,
        "mount_rocking_yaw_rad_per_n": c.ahrs.mount_rocking_yaw_rad_per_n,
        "ahrs_heading_reset": 1.0 if c.ahrs.heading_reset_on_tracking else 0.0,
        "ahrs_startup_roll_rad": c.ahrs.startup_roll_error_rad,  # an initial condition: not scaled
        "ahrs_startup_pitch_rad": c.ahrs.startup_pitch_error_rad,
        "ahrs_startup_std_rad": c.ahrs.startup_error_std_rad * n,
        "ahrs_startup_filtered_s": c.ahrs.startup_filtered_s,
        "ahrs_startup_roll_bias_rad_s": c.ahrs.startup_roll_bias_rad_s,  # an initial condition: not scaled
        "ahrs_startup_pitch_bias_rad_s": c.ahrs.startup_pitch_bias_rad_s,
        "ahrs_startup_bias_time_s": c.ahrs.startup_bias_time_s,
        "ahrs_filter_omega_rad_s": c.ahrs.filter_omega_rad_s,
        "ahrs_filter_zeta": c.ahrs.filter_zeta,
        "ahrs_filter_weight": c.ahrs.filter_weight,
        "ahrs_rate_low_pass": c.ahrs.rate_low_pass,
        "ahrs_propagate_hz": c.ahrs.propagate_hz,
        "intermittency_calm_s": c.intermittency_calm_s,
        "intermittency_gusty_s": c.intermittency_gusty_s,
        "intermittency_calm_scale": c.intermittency_calm_scale,
        "intermittency_ramp_s": c.intermittency_ramp_s,
        "meander_std_mps": c.lateral_meander_std_mps,
        "meander_time_s": c.lateral_gust_floor_time_s,
    }
    for k, v in values.items():
        pp[P[k]] = v
    derive_plant(pp, c.physics_dt_s, c.control_dt_s)
    return pp


class _Variant:
    """What the vehicles of one configuration share: the nominal parameter row, the on-board
    loop's gains, the turbulence filter, the reset scalars and the trim caches."""

    def __init__(self, config: PlantConfig, base_aero: np.ndarray, link: LinkParams) -> None:
        self.config = config
        self.base_aero = base_aero
        self.base_plant = plant_vector(config)
        self.attitude_gains = config.gains()
        self.gains_row = self.attitude_gains.to_array()
        assert self.gains_row.shape[0] == N_GAINS
        v_w = config.wind_speed_mps
        self.dryden: DrydenDiscretisation = discretise_dryden(
            config.turbulence_intensity * v_w,
            config.turbulence_length_scale_m,
            v_w,
            config.physics_dt_s * turbulence_substeps(config.physics_substeps),
            config.lateral_gust_std_mps,
        )
        assert self.dryden.coefficients.shape[0] == N_TURB_COEF
        self._trim_by_voltage: dict[float, Trim] = {}
        self._voltage_cache: dict[float, float] = {}
        self._nominal_resets: dict[float, tuple[Trim, tuple[float, ...]]] = {}
        self.initial_charge = self._charge_at_reset()
        # the nominal airframe's trim at the start voltage of a 13 Hz flight: every reset's
        # battery voltage is the one that settles at this trim's flap frequency, whatever the
        # episodes before (a randomised airframe is then trimmed at that voltage)
        self.start_trim = self.nominal_trim()
        bp = config.battery_params
        r = np.zeros(N_RESET)
        r[R_CHARGE] = self.initial_charge
        r[R_AVIONICS] = bp.avionics_power_w
        r[R_DRIVE_POWER] = bp.drive_power_w_per_hz3
        r[R_LAST_SAMPLE_T] = -link.camera_latency_s - 1.0 / link.capture_rate_hz
        r[R_SIGMA] = config.turbulence_intensity * config.wind_speed_mps
        r[R_SEND_PERIOD] = 1.0 / link.uplink_rate_hz
        r[R_K_I_THETA] = self.attitude_gains.k_i_theta
        r[R_INT_LIMIT] = self.attitude_gains.integrator_limit
        r[R_PITCH_OFFSET] = self.attitude_gains.pitch_offset_rad
        self.reset_scalars = r

    def nominal_trim(self, voltage_v: float | None = None) -> Trim:
        c = self.config
        if voltage_v is None:
            voltage_v = self.initial_voltage(13.0)
        try:
            return solve_trim(c.wind_speed_mps, self.base_aero, c.airframe.mass_kg, voltage_v, c.drive)
        except RuntimeError as exc:  # the configuration, not the solver, is at fault: say so
            raise ValueError(
                f"the vehicle has no steady flight at {c.wind_speed_mps:g} m/s with these aero, airframe and "
                f"drive parameters (the trim solver: {exc}); check the values changed from the defaults"
            ) from exc

    def _charge_at_reset(self) -> float:
        """The state of charge at reset: ``initial_charge``, or the one that gives the nominal
        airframe in trim the loaded voltage ``initial_voltage_v``."""
        c = self.config
        if c.initial_voltage_v is None or not c.battery:
            return c.initial_charge
        bp = c.battery_params
        v = c.initial_voltage_v
        trim = solve_trim(c.wind_speed_mps, self.base_aero, c.airframe.mass_kg, v, c.drive)
        current = battery_current(trim.flap_hz, v, bp.avionics_power_w, bp.drive_power_w_per_hz3)
        ocv = v + (bp.r0_ohm + bp.r1_ohm) * current
        if ocv > float(open_circuit_voltage(1.0)):
            highest = float(open_circuit_voltage(1.0)) - (bp.r0_ohm + bp.r1_ohm) * current
            raise ValueError(
                f"initial_voltage_v must be reachable by a full cell in trim at {c.wind_speed_mps:g} m/s "
                f"(at most {highest:.3f} V), got {v!r}"
            )
        return charge_of_open_circuit_voltage(ocv)

    def initial_voltage(self, flap_hz: float) -> float:
        c = self.config
        if not c.battery:
            return c.fixed_voltage_v
        cached = self._voltage_cache.get(flap_hz)
        if cached is not None:
            return cached
        bp = c.battery_params
        ocv = float(open_circuit_voltage(self.initial_charge))
        v = ocv
        for _ in range(50):  # a contraction (the drop is a tenth of the voltage): converges fast
            v_new = ocv - (bp.r0_ohm + bp.r1_ohm) * battery_current(
                flap_hz, v, bp.avionics_power_w, bp.drive_power_w_per_hz3
            )
            if abs(v_new - v) < 1e-13:
                v = v_new
                break
            v = v_new
        self._voltage_cache[flap_hz] = v
        return v

    def nominal_reset(self, previous_flap_hz: float) -> tuple[Trim, tuple[float, ...]]:
        """The nominal airframe's trim at the voltage a reset after a trim at
        ``previous_flap_hz`` starts from, and its numbers for the reset kernel (cached)."""
        cached = self._nominal_resets.get(previous_flap_hz)
        if cached is None:
            volt = self.initial_voltage(previous_flap_hz)
            key = round(volt, 9)
            if key not in self._trim_by_voltage:
                self._trim_by_voltage[key] = self.nominal_trim(volt)
            trim = self._trim_by_voltage[key]
            cached = (trim, (trim.flap_hz, trim.elevator_rad, volt, trim.pitch_rad, trim.throttle_pct))
            self._nominal_resets[previous_flap_hz] = cached
        return cached


def _vehicle_configs(config: PlantConfig | Sequence[PlantConfig], num_vehicles: int | None) -> list[PlantConfig]:
    if isinstance(config, PlantConfig):
        n = 1 if num_vehicles is None else num_vehicles
        if not (isinstance(n, (int, np.integer)) and not isinstance(n, bool) and n >= 1):
            raise ValueError(f"num_vehicles must be an integer >= 1, got {num_vehicles!r}")
        return [config] * int(n)
    configs = list(config)
    if not configs or not all(isinstance(c, PlantConfig) for c in configs):
        raise ValueError("config must be a PlantConfig or a non-empty sequence of PlantConfig")
    if num_vehicles is not None and num_vehicles != len(configs):
        raise ValueError(f"num_vehicles must be len(config) = {len(configs)}, got {num_vehicles!r}")
    check_compatible(configs)
    return configs


class TunnelSimulator:
    """A batch of DelFlies in one MuJoCo model, each in its own tunnel.

    Args:
        config: one configuration for every vehicle, or one per vehicle (they may differ
            only in :data:`~delfly_gym.plant.config.PER_VEHICLE_FIELDS`: tunnel speed,
            randomisation, charge).
        num_vehicles: vehicles (default 1, or ``len(config)``).

    All randomness comes from the generators passed to :meth:`reset_vehicle` /
    :meth:`reset_vehicles`: each seeds its vehicle's stream (:mod:`~delfly_gym.plant.streams`),
    from which the kernel draws every random number of the episode.
    """

    def __init__(self, config: PlantConfig | Sequence[PlantConfig], num_vehicles: int | None = None) -> None:
        configs = _vehicle_configs(config, num_vehicles)
        self.config = configs[0]
        config = self.config
        self.num_vehicles = b = len(configs)
        self._shards = []
        self._shard_size = size = MAX_VEHICLES_PER_MODEL
        for lo in range(0, b, size):
            hi = min(lo + size, b)
            model = physics_model(hi - lo)
            model.opt.timestep = config.physics_dt_s
            self._shards.append(_Shard(lo, hi, model, mujoco.MjData(model)))
        # the first model and data (the only ones below MAX_VEHICLES_PER_MODEL vehicles)
        self.model, self.data = self._shards[0].model, self._shards[0].data

        lp = link_parameters(config)
        self.link_params = lp
        self.base_aero = aero_vector(config)
        # one _Variant per distinct configuration; variant[b] names vehicle b's
        self._variants: list[_Variant] = []
        index: list[int] = []
        for c in configs:
            k = next((i for i, v in enumerate(self._variants) if v.config is c or v.config == c), None)
            if k is None:
                self._variants.append(_Variant(c, self.base_aero, lp))
                k = len(self._variants) - 1
            index.append(k)
        self.variant = np.array(index, dtype=np.int64)
        variants = self._variants

        self.state = np.zeros((b, N_STATE))
        self.cmd = np.zeros((b, N_CMD))
        self.base_plant = np.array([v.base_plant for v in variants])[self.variant]
        self.plant = self.base_plant.copy()
        self.aero = np.tile(self.base_aero, (b, 1))
        # the on-board loop's gains per vehicle: the configured set at every reset, changeable
        # in flight (set_attitude_gains)
        self._configured_gains = np.array([v.gains_row for v in variants])[self.variant]
        self.gains = self._configured_gains.copy()
        self.turb = np.array([v.dryden.coefficients for v in variants])[self.variant]
        self._chols = np.array([v.dryden.stationary_chol_2nd for v in variants])
        self._reset_bases = np.array([v.reset_scalars for v in variants])
        self.link_p = np.tile(lp.to_array(), (b, 1))
        assert self.link_p.shape[1] == N_LINK_PARAMS
        self.ring = np.zeros((b, RING_SIZE, N_CAPTURE_FIELDS))
        self.link = np.zeros((b, N_LINK_STATE))
        self.pending = np.full((b, PENDING_SIZE, N_PACKET_FIELDS), np.inf)
        self.max_sends = int(math.ceil(lp.uplink_rate_hz / config.control_rate_hz * 1.3)) + 2
        # each vehicle's random numbers for one control period (see dynamics.control_period),
        # drawn in the kernel from the vehicle's own stream, seeded from its generator at reset
        self._normals = np.empty((b, period_normals(config.physics_substeps)))
        self.stream = np.zeros((b, N_STREAM_STATE), dtype=np.uint64)
        self.mass_kg = np.full(b, config.airframe.mass_kg)
        self._reset_args: tuple | None = None
        self._summary = np.zeros((b, N_SUMMARY))
        # 1.0 for a vehicle parked after a numerical blow-up (until its reset); see
        # dynamics.substep_forces. The true-state summary is cached until the state changes.
        self._blown = np.zeros(b)
        # 1.0 for a vehicle put back as it was after the next period (see step's hold)
        self._held = np.zeros(b)
        self._scratch = np.zeros((b, N_SCRATCH))
        self._summary_fresh = False
        self._bind_compiled()
        self.trims: list[Trim] = [variants[k].start_trim for k in index]
        self._apply_inertia()

    @property
    def configs(self) -> list[PlantConfig]:
        """Each vehicle's configuration."""
        return [self._variants[k].config for k in self.variant.tolist()]

    @property
    def wind_speed_mps(self) -> np.ndarray:
        """(B,) each vehicle's tunnel speed (m/s)."""
        return np.array([v.config.wind_speed_mps for v in self._variants])[self.variant]

    def turbulence_filter(self, vehicle: int = 0) -> DrydenDiscretisation:
        """The discretised Dryden filter of vehicle ``vehicle``'s configuration."""
        return self._variants[self.variant[vehicle]].dryden

    @property
    def initial_charge(self) -> float:
        """Vehicle 0's state of charge at reset."""
        return self._variants[self.variant[0]].initial_charge

    def _bind_compiled(self) -> None:
        """Each shard's rows of the arrays the period kernel takes (views: no copies)."""
        arrays = (
            self.state,
            self.cmd,
            self.plant,
            self.aero,
            self.gains,
            self.turb,
            self._normals,
            self.ring,
            self.link,
            self.pending,
            self.link_p,
            self._blown,
            self._summary,
            self._held,
            self._scratch,
            self.stream,
        )
        self._period_arrays = [(sh.qpos, sh.qvel, sh.qfrc, *(a[sh.lo : sh.hi] for a in arrays)) for sh in self._shards]
        c = self.config
        self._period_calls = (
            [
                CompiledPeriod(
                    sh.model, sh.data, arrays, c.physics_substeps, c.physics_dt_s, c.control_dt_s, self.max_sends
                )
                for sh, arrays in zip(self._shards, self._period_arrays, strict=True)
            ]
            if HAVE_COMPILED_STEP
            else None
        )

    def __getstate__(self) -> dict:
        state = self.__dict__.copy()
        del state["_period_arrays"], state["_period_calls"]
        return state

    def __setstate__(self, state: dict) -> None:
        self.__dict__.update(state)
        self._bind_compiled()

    def vehicle_qpos(self, b: int) -> np.ndarray:
        """Vehicle ``b``'s free-joint position and orientation in MuJoCo's world (7,): a view."""
        sh = self._shards[b // self._shard_size]
        return sh.qpos[b - sh.lo]

    # -- parameters -------------------------------------------------------------------------------
    def _apply_inertia(self) -> None:
        inertia = np.array(self.config.airframe.inertia_kgm2)
        for sh in self._shards:
            for b in range(sh.lo, sh.hi):
                body = b - sh.lo + 1  # body 0 is the world
                sh.model.body_mass[body] = self.mass_kg[b]
                sh.model.body_inertia[body] = inertia * (self.mass_kg[b] / self.config.airframe.mass_kg)

    def nominal_trim(self, voltage_v: float | None = None, vehicle: int = 0) -> Trim:
        """Trim of the nominal airframe at vehicle ``vehicle``'s tunnel speed and a battery
        voltage (default: the loaded voltage at the initial charge)."""
        return self._variants[self.variant[vehicle]].nominal_trim(voltage_v)

    def initial_voltage(self, flap_hz: float, vehicle: int = 0) -> float:
        """Loaded battery voltage at reset for a flap frequency (the RC pair settled at the
        flight's current) of vehicle ``vehicle``'s configuration."""
        return self._variants[self.variant[vehicle]].initial_voltage(flap_hz)

    # -- reset ------------------------------------------------------------------------------------
    def _randomise(self, b: int, rng: np.random.Generator) -> None:
        c = self._variants[self.variant[b]].config
        self.plant[b] = self.base_plant[b]
        self.aero[b] = self.base_aero
        self.mass_kg[b] = c.airframe.mass_kg
        if c.domain_randomization <= 0.0:
            return
        self.mass_kg[b] = randomise_airframe(
            c.domain_randomization,
            rng,
            self.plant[b],
            self.aero[b],
            c.airframe.mass_kg,
            c.physics_dt_s,
            c.control_dt_s,
        )

    def reset_vehicle(
        self,
        b: int,
        rng: np.random.Generator,
        position_offset_m: float = 0.05,
        velocity_std_mps: float = 0.02,
        pitch_std_rad: float = math.radians(1.0),
        yaw_std_rad: float = math.radians(2.0),
        exact_trim: bool = False,
    ) -> VehicleInit:
        """Put vehicle ``b`` near the set-point in trim, with seeded random offsets.

        With ``exact_trim`` the vehicle starts exactly at the trim (no offsets), for tests.
        """
        init = self.reset_vehicles(
            np.array([b], dtype=np.int64),
            [rng],
            position_offset_m=position_offset_m,
            velocity_std_mps=velocity_std_mps,
            pitch_std_rad=pitch_std_rad,
            yaw_std_rad=yaw_std_rad,
            exact_trim=exact_trim,
        )[0]
        return VehicleInit(position_m=init[0:3], velocity_mps=init[3:6], attitude_rad=init[6:9], trim=self.trims[b])

    def reset_vehicles(
        self,
        rows: np.ndarray,
        rngs: Sequence[np.random.Generator],
        position_offset_m: float = 0.05,
        velocity_std_mps: float = 0.02,
        pitch_std_rad: float = math.radians(1.0),
        yaw_std_rad: float = math.radians(2.0),
        exact_trim: bool = False,
    ) -> np.ndarray:
        """:meth:`reset_vehicle` for vehicles ``rows`` (int64), vehicle ``rows[j]`` with
        generator ``rngs[j]``, in one compiled call. Vehicle ``rows[j]`` draws exactly the
        numbers a lone :meth:`reset_vehicle` with ``rngs[j]`` draws. Returns (len(rows),
        N_INIT): tunnel-frame position, velocity and attitude (INIT_POSITION, INIT_VELOCITY,
        INIT_ATTITUDE, 3 each), the trim's flap frequency and pitch, the battery voltage and the
        drive gain (INIT_FLAP_HZ, INIT_PITCH, INIT_VOLT, INIT_DRIVE_GAIN)."""
        n = len(rows)
        bases = self._reset_bases
        args = (position_offset_m, velocity_std_mps, pitch_std_rad, yaw_std_rad, exact_trim)
        if args != self._reset_args:
            self._reset_args = args
            bases[:, R_OFFSET] = position_offset_m
            bases[:, R_VEL_STD] = velocity_std_mps
            bases[:, R_PITCH_STD] = pitch_std_rad
            bases[:, R_YAW_STD] = yaw_std_rad
            bases[:, R_EXACT] = 1.0 if exact_trim else 0.0
        seeds = np.empty((n, N_STREAM_STATE), dtype=np.uint64)
        trims: list[tuple[float, ...]] = []
        self._summary_fresh = False
        inertia_changed = False
        for j, b in enumerate(rows.tolist()):
            rng = rngs[j]
            var = self._variants[self.variant[b]]
            c = var.config
            if c.domain_randomization > 0.0:
                volt = var.initial_voltage(var.start_trim.flap_hz)
                self._randomise(b, rng)
                inertia_changed = True
                drive = dataclasses.replace(c.drive, gain_hz_per_pct_v=self.plant[b, _P_DRIVE_GAIN])
                trim = solve_trim(c.wind_speed_mps, self.aero[b], self.mass_kg[b], volt, drive)
                numbers = (trim.flap_hz, trim.elevator_rad, volt, trim.pitch_rad, trim.throttle_pct)
            else:  # the vehicle keeps the nominal airframe of construction
                trim, numbers = var.nominal_reset(var.start_trim.flap_hz)
            self.trims[b] = trim
            # the seed of the vehicle's stream for the episode, from which the kernel draws the
            # reset's numbers too (also with exact_trim, which ignores the offsets, so that the
            # streams do not depend on it)
            seeds[j] = stream_seed(rng)
            trims.append(numbers)
        if inertia_changed:
            self._apply_inertia()
        self.gains[rows] = self._configured_gains[rows]
        init = np.empty((n, N_INIT))
        numbers = np.array(trims)
        for sh in self._shards:
            if len(self._shards) == 1:
                js, local = slice(None), rows
            else:
                js = np.flatnonzero((rows >= sh.lo) & (rows < sh.hi))
                if not len(js):
                    continue
                local = rows[js] - sh.lo
            part = np.empty((len(local), N_INIT))
            r = slice(sh.lo, sh.hi)
            write_resets(
                local,
                sh.qpos,
                sh.qvel,
                sh.qfrc,
                self.state[r],
                self.cmd[r],
                self.link[r],
                self.ring[r],
                self.pending[r],
                self.plant[r],
                self._blown[r],
                self.stream[r],
                self._chols,
                seeds[js],
                numbers[js],
                bases,
                self.variant[r],
                self.config.servo.limit_rad,
                part,
            )
            init[js] = part
        return init

    # -- in-flight settings ------------------------------------------------------------------------
    def set_attitude_gains(self, gains: AttitudeGains, rows: Sequence[int] | np.ndarray | None = None) -> None:
        """Change the on-board attitude loop's gains of vehicles ``rows`` (default: all) from the
        next control period on, as an in-flight settings uplink does; the loop's state
        (references, integrators) carries over. A reset restores the configured gains.

        The integrator's clamp and the reference model are the new set's too.

        Raises:
            ValueError: ``gains`` not an :class:`AttitudeGains`, or a row out of range.
        """
        if not isinstance(gains, AttitudeGains):
            raise ValueError(f"gains must be an AttitudeGains, got {type(gains).__name__}")
        idx = self._rows(rows)
        if gains.pitch_offset_rad is not None:
            if idx.size:
                self.gains[idx] = gains.to_array()
            return
        for k in np.unique(self.variant[idx]).tolist():  # each configuration's own frame
            offset = self._variants[k].attitude_gains.pitch_offset_rad
            self.gains[idx[self.variant[idx] == k]] = dataclasses.replace(gains, pitch_offset_rad=offset).to_array()

    def start_tracking_outage(self, duration_s: float, rows: Sequence[int] | np.ndarray | None = None) -> None:
        """Silence the tracking link of vehicles ``rows`` (default: all) for ``duration_s`` from
        now: the ground station's packets sent in that time are lost, as in the link's own
        random outages (packets already in flight still arrive; an outage already running
        ends at the later of the two ends). For robustness checks, e.g. the evaluation's
        ``tracking_outage``.

        Raises:
            ValueError: ``duration_s`` not a finite number >= 0, or a row out of range.
        """
        if not (is_real_number(duration_s) and math.isfinite(duration_s) and duration_s >= 0.0):
            raise ValueError(f"duration_s must be a finite number >= 0, got {duration_s!r}")
        idx = self._rows(rows)
        end = self.state[idx, S_TIME] + float(duration_s)
        self.link[idx, K_OUTAGE_UNTIL] = np.maximum(self.link[idx, K_OUTAGE_UNTIL], end)

    def _rows(self, rows: Sequence[int] | np.ndarray | None) -> np.ndarray:
        """``rows`` as an index array (None: every vehicle), checked."""
        if rows is None:
            return np.arange(self.num_vehicles)
        idx = np.asarray(rows)
        if idx.size == 0:
            idx = idx.astype(np.int64)
        if idx.ndim != 1 or not np.issubdtype(idx.dtype, np.integer):
            raise ValueError(f"rows must be a sequence of integers, got {rows!r}")
        if idx.size and (idx.min() < 0 or idx.max() >= self.num_vehicles):
            raise ValueError(f"rows must be in [0, {self.num_vehicles - 1}], got {rows!r}")
        return idx

    # -- stepping ---------------------------------------------------------------------------------
    def step(self, compiled: bool = True, hold: np.ndarray | None = None) -> bool:
        """Advance every vehicle by one control period with the commands in :attr:`cmd`.

        Every random number comes from the vehicles' streams, seeded from the generators given
        to :meth:`reset_vehicle` / :meth:`reset_vehicles`, so vehicle ``b`` of a batch flies
        exactly like a single vehicle reset with the same generator. ``hold`` (bool per
        vehicle): vehicles that draw no random numbers and are put back exactly as they were (a
        vector env's sub-envs that were just reset). Returns whether MuJoCo flagged bad values
        for a whole model (then every vehicle of that model not held is marked blown; batches
        beyond ``MAX_VEHICLES_PER_MODEL`` vehicles have several models).
        """
        c = self.config
        held = np.flatnonzero(hold) if hold is not None else _NO_ROWS
        if len(held):
            self._held[held] = 1.0  # the kernel runs nothing for them and puts their joints back
        try:
            bad = False
            if compiled and self._period_calls is not None:
                for call in self._period_calls:
                    bad |= call()
            else:
                for sh, arrays in zip(self._shards, self._period_arrays, strict=True):
                    bad |= control_period(
                        sh.model,
                        sh.data,
                        arrays,
                        c.physics_substeps,
                        c.physics_dt_s,
                        c.control_dt_s,
                        self.max_sends,
                        compiled,
                    )
        finally:
            if len(held):
                self._held[held] = 0.0
        self._summary_fresh = True
        return bad

    # -- true state (tunnel frame) ---------------------------------------------------------------
    def summary(self) -> np.ndarray:
        """(B, 13) true state after the last step or reset: tunnel-frame position (m), velocity
        (m/s), roll/pitch/yaw (rad), body rates (rad/s), finiteness flag; see
        :data:`~delfly_gym.plant.dynamics.Q_X` and the following indices. Computed by the
        step kernel; call :meth:`invalidate_summary` after editing ``data`` by hand."""
        if not self._summary_fresh:
            for sh in self._shards:
                r = slice(sh.lo, sh.hi)
                summarize(sh.qpos, sh.qvel, self.state[r], self._summary[r])
            self._summary[self._blown != 0.0, Q_FINITE] = 0.0
            self._summary_fresh = True
        return self._summary

    def invalidate_summary(self) -> None:
        """Recompute the summary on the next :meth:`summary` (after direct edits of ``data``)."""
        self._summary_fresh = False

    def position_m(self) -> np.ndarray:
        """(B, 3) true positions in the tunnel frame (m)."""
        return self.summary()[:, 0:3].copy()

    def velocity_mps(self) -> np.ndarray:
        """(B, 3) true velocities in the tunnel frame (m/s)."""
        return self.summary()[:, 3:6].copy()

    def attitude_rad(self) -> np.ndarray:
        """(B, 3) true roll, pitch, yaw (rad)."""
        return self.summary()[:, 6:9].copy()

    def body_rates_rad_s(self) -> np.ndarray:
        """(B, 3) true body rates p, q, r (rad/s)."""
        return self.summary()[:, 9:12].copy()

    def finite(self) -> np.ndarray:
        """(B,) whether every simulated quantity of each vehicle is finite."""
        return self.summary()[:, 12] == 1.0

    def set_commands(
        self,
        b: int,
        pitch_rad: float,
        heading_rad: float,
        throttle_pct: float,
        elevator: float = 0.0,
        rudder: float = 0.0,
        actuator_mode: bool = False,
    ) -> None:
        """Commands of vehicle ``b`` for the next control period."""
        c = self.cmd[b]
        c[C_PITCH] = pitch_rad
        c[C_HEADING] = heading_rad
        c[C_THROTTLE] = throttle_pct
        c[C_ELEV] = elevator
        c[C_RUDDER] = rudder
        c[C_MODE] = 1.0 if actuator_mode else 0.0

    def throttle_for(self, b: int, flap_hz: float) -> float:
        """Throttle (%) that gives ``flap_hz`` at vehicle ``b``'s present battery voltage."""
        volt = self.state[b, S_VOLT] if self.config.battery else self.config.fixed_voltage_v
        return throttle_of_frequency(flap_hz, volt, self.config.drive.offset_hz, self.plant[b, _P_DRIVE_GAIN])

    def sim_time_s(self, b: int = 0) -> float:
        return float(self.state[b, S_TIME])

    def rudder_rad(self, b: int = 0) -> float:
        return float(self.state[b, S_RUDDER])

    def surface_commands(self, b: int = 0) -> tuple[float, float]:
        """Vehicle ``b``'s latest elevator and rudder commands of the on-board loop, as fractions
        of full deflection in [-1, 1] (the firmware's ``cmd_pitch`` / ``cmd_yaw`` over
        MAX_PPRZ, the telemetry's ROTORCRAFT_TUNE_HOVER), before the servos' trims and lags."""
        return float(self.state[b, S_ELEV_CMD]), float(self.state[b, S_RUDDER_CMD])

    def attitude_integrators(self, b: int = 0) -> tuple[float, float]:
        """Vehicle ``b``'s on-board pitch and yaw integrators, in the firmware's unit (its
        ``sum_err`` over 2^15, the telemetry's STAB_ATTITUDE_INT; clamped at
        :attr:`AttitudeGains.integrator_limit`, 3.05, the firmware's 100000 / 2^15 = 3.0518
        rounded: a saturated one reads 99.94 % of the firmware's clamp). The loop has no roll
        integrator: no roll actuator."""
        return float(self.state[b, S_ATT + A_INT_TH]), float(self.state[b, S_ATT + A_INT_PS])
