"""The DelFly-in-the-tunnel plant: MuJoCo rigid bodies plus every component, for a batch of
vehicles. Free of Gymnasium: the env builds observations, rewards and terminations from it."""

from __future__ import annotations

import dataclasses
import math
import re
from collections.abc import Sequence
from dataclasses import dataclass, field
from importlib import resources

import mujoco
import numpy as np
from numba import njit

from .actuators import AirframeParams, ServoParams
from .aero import (
    AERO_FIELDS,
    ROLL_BIAS,
    YAW_BIAS,
    AeroParams,
)
from .attitude import N_ATT_STATE, N_GAINS, AttitudeGains, preload_attitude_state
from .battery import BatteryParams, battery_current, charge_of_open_circuit_voltage, open_circuit_voltage
from .drive import DriveParams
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
    S_AHRS_ERR,
    S_ATT,
    S_CURRENT,
    S_DRIFT,
    S_ELEV,
    S_FLAP_HZ,
    S_FLAP_PHASE,
    S_GYRO_BIAS,
    S_RUDDER,
    S_SOC,
    S_TIME,
    S_TURB,
    S_V1,
    S_VOLT,
    P,
    control_period,
    derive_plant,
    period_normals,
    summarize,
    turbulence_substeps,
    write_estimate,
)
from .rotations import euler_to_quat
from .sensors import (
    K_NEXT_CAPTURE,
    K_NEXT_SEND,
    K_OUTAGE_UNTIL,
    K_RECEIVED,
    K_T,
    K_X,
    N_LINK_PARAMS,
    N_LINK_STATE,
    PENDING_SIZE,
    RING_SIZE,
    AhrsParams,
    LinkParams,
)
from .streams import N_STREAM_STATE, next_normal, next_uniform, seed_row, stream_seed
from .trim import Trim, solve_trim
from .turbulence import (
    N_TURB_COEF,
    N_TURB_STATE,
    discretise_dryden,
    fill_stationary_state,
    tunnel_turbulence_intensity,
)

_P_DRIVE_GAIN = P["drive_gain_hz_per_pct_v"]
_P_R1 = P["battery_r1_ohm"]
_P_ELEV_TRIM = P["elevator_trim_rad"]
_NO_ROWS = np.zeros(0, dtype=np.int64)
_P_DRIFT_STD = P["drift_std"]
_P_AHRS_ROLL_STD = P["ahrs_roll_std_rad"]
_P_AHRS_PITCH_STD = P["ahrs_pitch_std_rad"]
_P_AHRS_HDG_STD = P["ahrs_heading_std_rad"]
_P_GYRO_BIAS_STD = P["gyro_bias_std_rad_s"]
MIN_WIND_SPEED_MPS = 0.4
MAX_WIND_SPEED_MPS = 5.0
MIN_SAMPLES_PER_FLAP = 16
# The aero coefficients perturbed by domain randomisation (relative std 10 % at scale 1).
_RANDOMISED_AERO = tuple(
    i
    for i, n in enumerate(AERO_FIELDS)
    if n.startswith(("thrust_f2", "normal_", "axial", "side", "pitch_", "yaw_rudder", "yaw_fin", "roll_dihedral"))
    and n not in ("normal_speed_exponent", "normal_aoa_saturation", "pitch_offset_nm")
)


def _check_range(name: str, value: float, lo: float, hi: float) -> None:
    if not (isinstance(value, (int, float)) and math.isfinite(value) and lo <= value <= hi):
        raise ValueError(f"{name} must be in [{lo}, {hi}], got {value!r}")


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
        wind_drift: std of the slow mean-speed drift as a fraction of V_W, [0, 0.2]
            (calibrated: 0.02).
        wind_drift_time_s: its correlation time, [0.1, 600] s.
        link_latency_scale: multiplies the network delay of every packet, [0, 10] (0: none).
        link_loss_probability: i.i.d. packet loss, [0, 0.9].
        link_outage_rate_hz: rate of multi-second link outages, [0, 1] per s.
        sensor_noise: scales marker noise, gyro noise and bias, AHRS errors, [0, 10].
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
    wind_drift: float = 0.02
    wind_drift_time_s: float = 10.0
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
        _check_range("wind_speed_mps", self.wind_speed_mps, MIN_WIND_SPEED_MPS, MAX_WIND_SPEED_MPS)
        _check_range("control_rate_hz", self.control_rate_hz, 1.0, 120.0)
        if not (isinstance(self.physics_substeps, (int, np.integer)) and 1 <= self.physics_substeps <= 1000):
            raise ValueError(f"physics_substeps must be an integer in [1, 1000], got {self.physics_substeps!r}")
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
        _check_range("wind_drift", self.wind_drift, 0.0, 0.2)
        _check_range("wind_drift_time_s", self.wind_drift_time_s, 0.1, 600.0)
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

    @property
    def physics_dt_s(self) -> float:
        return 1.0 / (self.control_rate_hz * self.physics_substeps)

    @property
    def lateral_gust_std_mps(self) -> float:
        """The lateral gusts' std (m/s): the turbulence's and the lateral floor's."""
        return math.hypot(self.turbulence_intensity * self.wind_speed_mps, self.lateral_gust_floor_mps)

    @property
    def control_dt_s(self) -> float:
        return 1.0 / self.control_rate_hz

    def gains(self) -> AttitudeGains:
        """The on-board loop's configuration: ``attitude_gains`` or the paper's set for the
        tunnel speed, with the tunnel speed's pitch offset where it has none."""
        g = self.attitude_gains or AttitudeGains.for_wind_speed(self.wind_speed_mps)
        return g.resolved(self.wind_speed_mps)


def build_mjcf(num_vehicles: int) -> str:
    """The tunnel MJCF with ``num_vehicles`` copies of the vehicle (names suffixed ``_i`` beyond
    the first)."""
    text = resources.files("delfly_gym").joinpath("assets/delfly_tunnel.xml").read_text()
    m = re.search(r"<!-- vehicle:begin -->(.*)<!-- vehicle:end -->", text, re.S)
    if m is None:  # pragma: no cover - the shipped asset has the markers
        raise RuntimeError("vehicle markers missing from the MJCF asset")
    block = m.group(1)
    copies = [block] + [re.sub(r'name="([^"]+)"', rf'name="\1_{i}"', block) for i in range(1, num_vehicles)]
    return text[: m.start(1)] + "".join(copies) + text[m.end(1) :]


# the scalars of a reset (see _write_reset)
(
    R_FLAP_HZ,
    R_ELEV,
    R_CHARGE,
    R_VOLT,
    R_AVIONICS,
    R_DRIVE_POWER,
    R_PITCH,
    R_THROTTLE,
    R_LAST_SAMPLE_T,
    R_OFFSET,
    R_VEL_STD,
    R_PITCH_STD,
    R_YAW_STD,
    R_EXACT,
    R_SIGMA,
    R_SEND_PERIOD,
    R_ELEV_TRIM_CMD,
    R_K_I_THETA,
    R_INT_LIMIT,
    R_PITCH_OFFSET,
) = range(20)
N_RESET = 20
N_RESET_UNIFORMS = 5  # position offsets (3), flap phase, first uplink send
N_RESET_NORMALS = 5 + N_TURB_STATE + 7  # velocity (3), pitch, yaw; turbulence; drift, AHRS, gyro biases


# columns of the array reset_vehicles returns
INIT_POSITION, INIT_VELOCITY, INIT_ATTITUDE, INIT_FLAP_HZ, INIT_PITCH, INIT_VOLT, INIT_DRIVE_GAIN = (
    0,
    3,
    6,
    9,
    10,
    11,
    12,
)
N_INIT = 13
# the per-row trim numbers reset_vehicles gathers: flap frequency, elevator, voltage, pitch, throttle
N_TRIM_NUMBERS = 5


@njit(cache=True, error_model="numpy")
def _write_resets(
    rows,
    qpos_all,
    qvel_all,
    xfrc_all,
    state,
    cmd_all,
    link_all,
    ring_all,
    pending_all,
    plant,
    blown,
    stream,
    chol,
    seeds,
    trims,
    base,
    servo_limit,
    init,
):
    """:func:`_write_reset` for each vehicle ``rows[j]``: its stream seeded with ``seeds[j]``
    (4 words), the reset's uniforms and normals drawn from it, its trim numbers ``trims[j]``
    (N_TRIM_NUMBERS) over the shared reset scalars ``base`` (N_RESET); ``init[j]`` receives
    the N_INIT columns. Clears the blow-up flag."""
    v = base.copy()
    u = np.empty(N_RESET_UNIFORMS)
    z = np.empty(N_RESET_NORMALS)
    for j in range(rows.shape[0]):
        b = rows[j]
        blown[b] = 0.0
        seed_row(stream, b, seeds[j])
        for i in range(N_RESET_UNIFORMS):
            u[i] = next_uniform(stream, b)
        for i in range(N_RESET_NORMALS):
            z[i] = next_normal(stream, b)
        v[R_FLAP_HZ], v[R_ELEV], v[R_VOLT], v[R_PITCH], v[R_THROTTLE] = (
            trims[j, 0],
            trims[j, 1],
            trims[j, 2],
            trims[j, 3],
            trims[j, 4],
        )
        v[R_ELEV_TRIM_CMD] = (trims[j, 1] - plant[b, _P_ELEV_TRIM]) / servo_limit
        _write_reset(
            b,
            qpos_all,
            qvel_all,
            xfrc_all,
            state,
            cmd_all,
            link_all,
            ring_all,
            pending_all,
            plant,
            chol,
            u,
            z,
            v,
            init[j],
        )
        init[j, INIT_FLAP_HZ] = v[R_FLAP_HZ]
        init[j, INIT_PITCH] = v[R_PITCH]
        init[j, INIT_VOLT] = v[R_VOLT]
        init[j, INIT_DRIVE_GAIN] = plant[b, _P_DRIVE_GAIN]


@njit(cache=True, error_model="numpy")
def _write_reset(
    b, qpos_all, qvel_all, xfrc_all, state, cmd_all, link_all, ring_all, pending_all, plant, chol, u, z, v, init
):
    """Write vehicle ``b``'s reset state (rows ``b`` of the batch arrays) from its uniforms
    ``u`` (N_RESET_UNIFORMS), normals ``z`` (N_RESET_NORMALS) and scalars ``v`` (the R_*
    entries); ``chol`` is the Dryden filter's stationary Cholesky factor. ``init`` receives the
    tunnel-frame position, velocity and attitude (9)."""
    qpos, qvel, xfrc, s, cmd = qpos_all[b], qvel_all[b], xfrc_all[b], state[b], cmd_all[b]
    link, ring, pending, pp = link_all[b], ring_all[b], pending_all[b], plant[b]
    exact = v[R_EXACT] != 0.0
    off = v[R_OFFSET]
    for i in range(3):  # as Generator.uniform(-off, off)
        init[i] = 0.0 if exact else -off + (off - -off) * u[i]
        init[3 + i] = 0.0 if exact else v[R_VEL_STD] * z[i]
    init[6] = 0.0
    init[7] = v[R_PITCH] + (0.0 if exact else v[R_PITCH_STD] * z[3])
    init[8] = 0.0 if exact else v[R_YAW_STD] * z[4]
    qpos[0], qpos[1], qpos[2] = init[0], -init[1], -init[2]
    qw, qx, qy, qz = euler_to_quat(init[6], init[7], init[8])
    # MuJoCo orientation = half turn about x times the tunnel-frame orientation
    qpos[3], qpos[4], qpos[5], qpos[6] = -qx, qw, -qz, qy
    qvel[0], qvel[1], qvel[2] = init[3], -init[4], -init[5]
    for i in range(3):
        qvel[3 + i] = 0.0
    for i in range(6):
        xfrc[i] = 0.0
    s[:] = 0.0
    s[S_FLAP_HZ] = v[R_FLAP_HZ]
    s[S_FLAP_PHASE] = 2.0 * math.pi * u[3]
    s[S_ELEV] = v[R_ELEV]
    s[S_SOC] = v[R_CHARGE]
    s[S_VOLT] = v[R_VOLT]
    s[S_CURRENT] = battery_current(v[R_FLAP_HZ], v[R_VOLT], v[R_AVIONICS], v[R_DRIVE_POWER])
    s[S_V1] = pp[_P_R1] * s[S_CURRENT]  # the polarisation settled: the vehicle flies already
    # the turbulence filters drawn from their stationary distribution (no start-up transient)
    fill_stationary_state(s[S_TURB : S_TURB + N_TURB_STATE], v[R_SIGMA], chol, z[5 : 5 + N_TURB_STATE])
    n = z[5 + N_TURB_STATE :]
    s[S_DRIFT] = pp[_P_DRIFT_STD] * n[0]
    s[S_AHRS_ERR] = pp[_P_AHRS_ROLL_STD] * n[1]
    s[S_AHRS_ERR + 1] = pp[_P_AHRS_PITCH_STD] * n[2]
    s[S_AHRS_ERR + 2] = pp[_P_AHRS_HDG_STD] * n[3]
    for i in range(3):
        s[S_GYRO_BIAS + i] = pp[_P_GYRO_BIAS_STD] * n[4 + i]
    # the first observation: the AHRS's estimate of the Paparazzi body frame (roll 0, the pitch
    # less the offset, the heading) with its errors, as the kernel writes it every period
    offset = v[R_PITCH_OFFSET]
    p_roll, p_pitch, p_yaw = s[S_AHRS_ERR], init[7] - offset + s[S_AHRS_ERR + 1], init[8] + s[S_AHRS_ERR + 2]
    write_estimate(
        s.reshape(1, -1),
        0,
        math.cos(0.5 * p_roll),
        math.sin(0.5 * p_roll),
        math.cos(0.5 * p_pitch),
        math.sin(0.5 * p_pitch),
        math.cos(0.5 * p_yaw),
        math.sin(0.5 * p_yaw),
        s[S_GYRO_BIAS],
        s[S_GYRO_BIAS + 1],
        s[S_GYRO_BIAS + 2],
        math.cos(offset),
        math.sin(offset),
    )
    # the attitude firmware at rest, its pitch integrator preloaded with the trim elevator
    preload_attitude_state(  # the firmware's references are of the Paparazzi body frame
        s[S_ATT : S_ATT + N_ATT_STATE],
        init[7] - v[R_PITCH_OFFSET],
        init[8],
        v[R_ELEV_TRIM_CMD],
        v[R_K_I_THETA],
        v[R_INT_LIMIT],
    )
    cmd[:] = 0.0
    cmd[C_PITCH] = v[R_PITCH]
    cmd[C_THROTTLE] = v[R_THROTTLE]
    link[:] = 0.0
    link[K_NEXT_SEND] = u[4] * v[R_SEND_PERIOD]
    link[K_OUTAGE_UNTIL] = -1.0
    link[K_NEXT_CAPTURE] = 0.0
    link[K_T] = v[R_LAST_SAMPLE_T]
    link[K_X], link[K_X + 1], link[K_X + 2] = init[0], init[1], init[2]
    link[K_RECEIVED] = 1.0
    ring[:] = 0.0
    pending[:] = np.inf


@dataclass
class VehicleInit:
    """The initial condition of one vehicle at reset (tunnel frame, SI)."""

    position_m: np.ndarray
    velocity_mps: np.ndarray
    attitude_rad: np.ndarray  # roll, pitch, yaw
    trim: Trim


class TunnelSimulator:
    """A batch of ``num_vehicles`` DelFlies in one MuJoCo model, each in its own tunnel.

    All randomness comes from the generators passed to :meth:`reset_vehicle` /
    :meth:`reset_vehicles`: each seeds its vehicle's stream (:mod:`~delfly_gym.plant.streams`),
    from which the kernel draws every random number of the episode.
    """

    def __init__(self, config: PlantConfig, num_vehicles: int = 1) -> None:
        if not (isinstance(num_vehicles, (int, np.integer)) and num_vehicles >= 1):
            raise ValueError(f"num_vehicles must be an integer >= 1, got {num_vehicles!r}")
        self.config = config
        self.num_vehicles = int(num_vehicles)
        self.model = mujoco.MjModel.from_xml_string(build_mjcf(self.num_vehicles))
        self.model.opt.timestep = config.physics_dt_s
        self.data = mujoco.MjData(self.model)
        self.body_ids = np.arange(1, self.num_vehicles + 1)
        b = self.num_vehicles
        qpos = self.data.qpos.reshape(b, 7)
        qvel = self.data.qvel.reshape(b, 6)
        xfrc = self.data.qfrc_applied.reshape(b, 6)
        self._views = (qpos, qvel, xfrc)

        self.state = np.zeros((b, N_STATE))
        self.cmd = np.zeros((b, N_CMD))
        self.base_plant = self._plant_vector(config.airframe)
        self.base_aero = self._aero_vector(config.airframe)
        self.plant = np.tile(self.base_plant, (b, 1))
        self.aero = np.tile(self.base_aero, (b, 1))
        self._attitude_gains = config.gains()
        self._gains_row = self._attitude_gains.to_array()
        # the on-board loop's gains per vehicle: the configured set at every reset, changeable
        # in flight (set_attitude_gains)
        self.gains = np.tile(self._gains_row, (b, 1))
        assert self.gains.shape[1] == N_GAINS
        v_w = config.wind_speed_mps
        self._dryden = discretise_dryden(
            config.turbulence_intensity * v_w,
            config.turbulence_length_scale_m,
            v_w,
            config.physics_dt_s * turbulence_substeps(config.physics_substeps),
            config.lateral_gust_std_mps,
        )
        self.turb = np.tile(self._dryden.coefficients, (b, 1))
        assert self.turb.shape[1] == N_TURB_COEF
        lp = dataclasses.replace(
            config.link,
            delay_min_s=config.link.delay_min_s * config.link_latency_scale,
            delay_median_extra_s=config.link.delay_median_extra_s * config.link_latency_scale,
            loss_probability=config.link_loss_probability,
            outage_rate_hz=config.link_outage_rate_hz,
            send_jitter_std_s=config.link.send_jitter_std_s * min(config.link_latency_scale, 1.0),
        )
        self.link_params = lp
        self.link_p = np.tile(lp.to_array(), (b, 1))
        assert self.link_p.shape[1] == N_LINK_PARAMS
        self.ring = np.zeros((b, RING_SIZE, 4))
        self.link = np.zeros((b, N_LINK_STATE))
        self.pending = np.full((b, PENDING_SIZE, 5), np.inf)
        self.max_sends = int(math.ceil(lp.uplink_rate_hz / config.control_rate_hz * 1.3)) + 2
        # each vehicle's random numbers for one control period (see dynamics.control_period),
        # drawn in the kernel from the vehicle's own stream, seeded from its generator at reset
        n_normals = period_normals(config.physics_substeps)
        self._normals = np.empty((b, n_normals))
        self.stream = np.zeros((b, N_STREAM_STATE), dtype=np.uint64)
        self.mass_kg = np.full(b, config.airframe.mass_kg)
        self._trim_by_voltage: dict[float, Trim] = {}
        self._voltage_cache: dict[float, float] = {}
        self._nominal_resets: dict[float, tuple[Trim, tuple[float, ...]]] = {}
        self._reset_args: tuple | None = None
        self._summary = np.zeros((b, N_SUMMARY))
        # 1.0 for a vehicle parked after a numerical blow-up (until its reset); see
        # dynamics.substep_forces. The true-state summary is cached until the state changes.
        self._blown = np.zeros(b)
        # 1.0 for a vehicle put back as it was after the next period (see step's hold)
        self._held = np.zeros(b)
        self._scratch = np.zeros((b, N_SCRATCH))
        self._summary_fresh = False
        self._reset_scalars = np.zeros(N_RESET)
        bp = config.battery_params
        self.initial_charge = self._charge_at_reset()
        self._reset_scalars[R_CHARGE] = self.initial_charge
        self._reset_scalars[R_AVIONICS] = bp.avionics_power_w
        self._reset_scalars[R_DRIVE_POWER] = bp.drive_power_w_per_hz3
        self._reset_scalars[R_LAST_SAMPLE_T] = -lp.camera_latency_s - 1.0 / lp.capture_rate_hz
        self._reset_scalars[R_SIGMA] = config.turbulence_intensity * config.wind_speed_mps
        self._reset_scalars[R_SEND_PERIOD] = 1.0 / lp.uplink_rate_hz
        self._reset_scalars[R_K_I_THETA] = self._attitude_gains.k_i_theta
        self._reset_scalars[R_INT_LIMIT] = self._attitude_gains.integrator_limit
        self._reset_scalars[R_PITCH_OFFSET] = self._attitude_gains.pitch_offset_rad
        self._bind_compiled()
        self.trims: list[Trim] = [self.nominal_trim()] * b
        self._apply_inertia()

    def _bind_compiled(self) -> None:
        """Addresses of the MuJoCo structures and the live warning counters, for the kernel."""
        self._compiled_args = (
            (self.model._address, self.data._address, self.data.warning.number) if HAVE_COMPILED_STEP else None
        )
        self._period_arrays = (
            *self._views,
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

    def __getstate__(self) -> dict:
        state = self.__dict__.copy()
        del state["_views"]
        del state["_compiled_args"]
        del state["_period_arrays"]
        return state

    def __setstate__(self, state: dict) -> None:
        self.__dict__.update(state)
        b = self.num_vehicles
        self._views = (
            self.data.qpos.reshape(b, 7),
            self.data.qvel.reshape(b, 6),
            self.data.qfrc_applied.reshape(b, 6),
        )
        self._bind_compiled()

    # -- parameters -------------------------------------------------------------------------------
    def _aero_vector(self, airframe: AirframeParams) -> np.ndarray:
        ap = self.config.aero.to_array()
        s = self.config.misalignment
        ap[ROLL_BIAS] = airframe.roll_moment_bias_nm * s
        ap[YAW_BIAS] = airframe.yaw_moment_bias_nm * s
        return ap

    def _plant_vector(self, airframe: AirframeParams) -> np.ndarray:
        c = self.config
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
        }
        for k, v in values.items():
            pp[P[k]] = v
        derive_plant(pp, c.physics_dt_s, c.control_dt_s)
        return pp

    def _apply_inertia(self) -> None:
        inertia = np.array(self.config.airframe.inertia_kgm2)
        for b, body in enumerate(self.body_ids):
            self.model.body_mass[body] = self.mass_kg[b]
            self.model.body_inertia[body] = inertia * (self.mass_kg[b] / self.config.airframe.mass_kg)

    def nominal_trim(self, voltage_v: float | None = None) -> Trim:
        """Trim of the nominal airframe at the configured tunnel speed and a battery voltage
        (default: the loaded voltage at the initial charge)."""
        c = self.config
        if voltage_v is None:
            voltage_v = self.initial_voltage(13.0)
        return solve_trim(c.wind_speed_mps, self.base_aero, c.airframe.mass_kg, voltage_v, c.drive)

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
        """Loaded battery voltage at reset for a flap frequency (the RC pair settled at the
        flight's current)."""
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

    # -- reset ------------------------------------------------------------------------------------
    def _randomise(self, b: int, rng: np.random.Generator) -> None:
        s = self.config.domain_randomization
        self.plant[b] = self.base_plant
        self.aero[b] = self.base_aero
        self.mass_kg[b] = self.config.airframe.mass_kg
        if s <= 0.0:
            return
        n_aero = len(_RANDOMISED_AERO)
        z = rng.standard_normal(n_aero + 8)
        idx = list(_RANDOMISED_AERO)
        self.aero[b, idx] *= np.clip(1.0 + 0.1 * s * z[:n_aero], 0.5, 1.5)
        self.aero[b, ROLL_BIAS] += 1e-4 * s * z[n_aero]
        self.aero[b, YAW_BIAS] += 5e-5 * s * z[n_aero + 1]
        self.mass_kg[b] *= float(np.clip(1.0 + 0.05 * s * z[n_aero + 2], 0.8, 1.2))
        self.plant[b, P["drive_gain_hz_per_pct_v"]] *= float(np.clip(1.0 + 0.03 * s * z[n_aero + 3], 0.85, 1.15))
        self.plant[b, P["elevator_trim_rad"]] += math.radians(1.5) * s * z[n_aero + 4]
        self.plant[b, P["rudder_trim_rad"]] += math.radians(1.5) * s * z[n_aero + 5]
        self.plant[b, P["servo_lag_s"]] *= float(np.clip(1.0 + 0.2 * s * z[n_aero + 6], 0.5, 1.5))
        self.plant[b, P["motor_lag_s"]] *= float(np.clip(1.0 + 0.2 * s * z[n_aero + 7], 0.5, 1.5))
        derive_plant(self.plant[b], self.config.physics_dt_s, self.config.control_dt_s)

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
        c = self.config
        n = len(rows)
        base = self._reset_scalars
        args = (position_offset_m, velocity_std_mps, pitch_std_rad, yaw_std_rad, exact_trim)
        if args != self._reset_args:
            self._reset_args = args
            base[R_OFFSET] = position_offset_m
            base[R_VEL_STD] = velocity_std_mps
            base[R_PITCH_STD] = pitch_std_rad
            base[R_YAW_STD] = yaw_std_rad
            base[R_EXACT] = 1.0 if exact_trim else 0.0
        seeds = np.empty((n, N_STREAM_STATE), dtype=np.uint64)
        trims: list[tuple[float, ...]] = []
        randomised = c.domain_randomization > 0.0
        self._summary_fresh = False
        for j, b in enumerate(rows.tolist()):
            rng = rngs[j]
            if randomised:
                volt = self.initial_voltage(self.trims[b].flap_hz)
                self._randomise(b, rng)
                self._apply_inertia()
                drive = dataclasses.replace(c.drive, gain_hz_per_pct_v=self.plant[b, P["drive_gain_hz_per_pct_v"]])
                trim = solve_trim(c.wind_speed_mps, self.aero[b], self.mass_kg[b], volt, drive)
                numbers = (trim.flap_hz, trim.elevator_rad, volt, trim.pitch_rad, trim.throttle_pct)
            else:  # the vehicle keeps the nominal airframe of construction
                trim, numbers = self._nominal_reset(self.trims[b].flap_hz)
            self.trims[b] = trim
            # the seed of the vehicle's stream for the episode, from which the kernel draws the
            # reset's numbers too (also with exact_trim, which ignores the offsets, so that the
            # streams do not depend on it)
            seeds[j] = stream_seed(rng)
            trims.append(numbers)
        self.gains[rows] = self._gains_row
        qpos, qvel, xfrc = self._views
        init = np.empty((n, N_INIT))
        _write_resets(
            rows,
            qpos,
            qvel,
            xfrc,
            self.state,
            self.cmd,
            self.link,
            self.ring,
            self.pending,
            self.plant,
            self._blown,
            self.stream,
            self._dryden.stationary_chol_2nd,
            seeds,
            np.array(trims),
            base,
            c.servo.limit_rad,
            init,
        )
        return init

    def _nominal_reset(self, previous_flap_hz: float) -> tuple[Trim, tuple[float, ...]]:
        """The nominal airframe's trim at the voltage a reset after a trim at
        ``previous_flap_hz`` starts from, and its numbers for the reset kernel (cached)."""
        cached = self._nominal_resets.get(previous_flap_hz)
        if cached is None:
            volt = self.initial_voltage(previous_flap_hz)
            trim = self._trim_cache(volt)
            cached = (trim, (trim.flap_hz, trim.elevator_rad, volt, trim.pitch_rad, trim.throttle_pct))
            self._nominal_resets[previous_flap_hz] = cached
        return cached

    def _trim_cache(self, voltage_v: float) -> Trim:
        key = round(voltage_v, 9)
        if key not in self._trim_by_voltage:
            self._trim_by_voltage[key] = self.nominal_trim(voltage_v)
        return self._trim_by_voltage[key]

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
        if rows is None:
            idx = np.arange(self.num_vehicles)
        else:
            idx = np.asarray(rows)
            if idx.size == 0:
                idx = idx.astype(np.int64)
            if idx.ndim != 1 or not np.issubdtype(idx.dtype, np.integer):
                raise ValueError(f"rows must be a sequence of integers, got {rows!r}")
            if idx.size and (idx.min() < 0 or idx.max() >= self.num_vehicles):
                raise ValueError(f"rows must be in [0, {self.num_vehicles - 1}], got {rows!r}")
        if gains.pitch_offset_rad is None:  # the configured frame
            gains = dataclasses.replace(gains, pitch_offset_rad=self._attitude_gains.pitch_offset_rad)
        if idx.size:
            self.gains[idx] = gains.to_array()

    # -- stepping ---------------------------------------------------------------------------------
    def step(self, compiled: bool = True, hold: np.ndarray | None = None) -> bool:
        """Advance every vehicle by one control period with the commands in :attr:`cmd`.

        Every random number comes from the vehicles' streams, seeded from the generators given
        to :meth:`reset_vehicle` / :meth:`reset_vehicles`, so vehicle ``b`` of a batch flies
        exactly like a single vehicle reset with the same generator. ``hold`` (bool per
        vehicle): vehicles that draw no random numbers and are put back exactly as they were (a
        vector env's sub-envs that were just reset). Returns whether MuJoCo flagged bad values
        for the whole batch.
        """
        c = self.config
        held = np.flatnonzero(hold) if hold is not None else _NO_ROWS
        if len(held):
            self._held[held] = 1.0  # the kernel runs nothing for them and puts their joints back
        try:
            bad = control_period(
                self.model,
                self.data,
                self._period_arrays,
                c.physics_substeps,
                c.physics_dt_s,
                c.control_dt_s,
                self.max_sends,
                compiled,
                self._compiled_args,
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
            summarize(self._views[0], self._views[1], self.state, self._summary)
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
        return (flap_hz - self.config.drive.offset_hz) / (self.plant[b, _P_DRIVE_GAIN] * volt)

    def sim_time_s(self, b: int = 0) -> float:
        return float(self.state[b, S_TIME])

    def rudder_rad(self, b: int = 0) -> float:
        return float(self.state[b, S_RUDDER])
