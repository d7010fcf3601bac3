"""The compiled control-period kernel: every plant component, stepped together over a batch.

One call advances ``B`` vehicles by one control period of ``n_sub`` physics substeps. On each
substep and for each vehicle it steps the tunnel turbulence, records tracking captures, steps the
motor and the flap phase, forms the AHRS estimate and gyro rates of the autopilot board (in the
Paparazzi body frame, with the board's rocking on its foam mount), runs the on-board attitude
loop and the servos, evaluates the aerodynamic wrench and writes it as the free joint's
generalised force; then one ``mj_step`` integrates the rigid bodies (all vehicles live in one
MuJoCo model, one free body each, no contacts). After the substeps it steps the battery and runs
the tracking uplink.

Everything an episode varies is in flat float64 arrays with a leading batch axis, laid out by
the index constants below, so the kernel needs no Python objects and a batch costs one call.
"""

from __future__ import annotations

import ctypes
import math
from pathlib import Path

import mujoco
import numba
import numpy as np
from llvmlite import ir
from numba import carray, njit, types
from numba.extending import intrinsic, overload, register_jitable

from .actuators import servo_advance, servo_gain
from .aero import aero_wrench_row, flapping_thrust_row
from .attitude import G_PITCH_OFFSET, N_ATT_STATE, attitude_step_row
from .battery import battery_advance, battery_current_of_power, battery_decay
from .config import gusty_spell_intensity
from .drive import flap_frequency_command, motor_advance, motor_decay
from .rotations import (
    add_half_angles,
    add_small_half_angle,
    body_rotation_to_euler,
    euler_of_mujoco_entries,
    half_angles_of_mujoco_entries,
    quat_of_half_angles,
    quat_to_matrix_entries,
)
from .sensors import (
    K_NEXT_CAPTURE,
    K_RECEIVED,
    complementary_filter_transition,
    heading_reset_error,
    link_update,
    ou_advance,
    ou_coefficients,
    record_capture_row,
    startup_transition,
)
from .streams import fill_row, next_normal, next_uniform
from .turbulence import N_TURB_STATE, T_SIGMA_V, T_SIGMA_W, turbulence_step_row

# ---- per-vehicle state -------------------------------------------------------------------------
STATE_FIELDS: tuple[str, ...] = (
    "time_s",
    "flap_hz",
    "flap_phase_rad",
    "elevator_rad",
    "rudder_rad",
    "soc",
    "battery_v1_v",
    "battery_voltage_v",
    "battery_current_a",
    *(f"turbulence_state_{i}" for i in range(N_TURB_STATE)),
    "gust_u_mps",
    "gust_v_mps",
    "gust_w_mps",
    "wind_drift",
    *(f"attitude_loop_{i}" for i in range(N_ATT_STATE)),
    "ahrs_roll_error_rad",
    "ahrs_pitch_error_rad",
    "ahrs_yaw_error_rad",
    # the complementary filter removing the error of control start (AhrsParams.startup_*), roll
    # and pitch: the error left, and the error its gyro-bias estimate takes on meanwhile
    "ahrs_roll_startup_error_rad",
    "ahrs_pitch_startup_error_rad",
    "ahrs_roll_bias_error_rad_s",
    "ahrs_pitch_bias_error_rad_s",
    # the gyro-bias shift the flapping brings (AhrsParams.startup_*_bias_rad_s), decaying
    "ahrs_roll_bias_shift_rad_s",
    "ahrs_pitch_bias_shift_rad_s",
    "gyro_bias_p_rad_s",
    "gyro_bias_q_rad_s",
    "gyro_bias_r_rad_s",
    "est_roll_rad",
    "est_pitch_rad",
    "est_yaw_rad",
    "gyro_p_rad_s",
    "gyro_q_rad_s",
    "gyro_r_rad_s",
    "elevator_cmd",
    "rudder_cmd",
    # the tunnel's intermittent unsteadiness (PlantConfig.intermittency_*; zero while it is off):
    # the regime (0 at reset, until the first period draws it; 1 calm, 2 gusty), the intensity
    # that scales the mean-speed drift and the lateral gust floor, and the factor it makes of
    # the lateral gusts' std
    "tunnel_regime",
    "tunnel_intensity",
    "tunnel_lateral_factor",
    # the jet's lateral meander (PlantConfig.lateral_gust_floor_time_s > 0; zero while it is off):
    # tunnel-frame lateral air velocity (y_w) added to the Dryden lateral gust
    "lateral_meander_mps",
    # the AHRS's low-passed body rates (q, r of frame p: AhrsParams.rate_low_pass), which the
    # attitude loop's D terms read
    "rate_low_pass_q_rad_s",
    "rate_low_pass_r_rad_s",
)
N_STATE = len(STATE_FIELDS)
S = {name: i for i, name in enumerate(STATE_FIELDS)}
S_TIME = S["time_s"]
S_FLAP_HZ = S["flap_hz"]
S_FLAP_PHASE = S["flap_phase_rad"]
S_ELEV = S["elevator_rad"]
S_RUDDER = S["rudder_rad"]
S_SOC = S["soc"]
S_V1 = S["battery_v1_v"]
S_VOLT = S["battery_voltage_v"]
S_CURRENT = S["battery_current_a"]
S_TURB = S["turbulence_state_0"]
S_GUST_U = S["gust_u_mps"]
S_DRIFT = S["wind_drift"]
S_ATT = S["attitude_loop_0"]
S_AHRS_ERR = S["ahrs_roll_error_rad"]
S_AHRS_STARTUP = S["ahrs_roll_startup_error_rad"]
S_AHRS_BIAS_ERR = S["ahrs_roll_bias_error_rad_s"]
S_AHRS_BIAS_SHIFT = S["ahrs_roll_bias_shift_rad_s"]
S_GYRO_BIAS = S["gyro_bias_p_rad_s"]
S_EST = S["est_roll_rad"]
S_GYRO = S["gyro_p_rad_s"]
S_ELEV_CMD = S["elevator_cmd"]
S_RUDDER_CMD = S["rudder_cmd"]
S_REGIME = S["tunnel_regime"]
S_INTENSITY = S["tunnel_intensity"]
S_LAT_FACTOR = S["tunnel_lateral_factor"]
S_MEANDER = S["lateral_meander_mps"]
S_RATE_LP = S["rate_low_pass_q_rad_s"]

# ---- commands ----------------------------------------------------------------------------------
# mode 0: attitude (pitch and heading set-points to the attitude loop); 1: actuator (direct
# elevator and rudder commands in [-1, 1]). Throttle in % in both.
C_PITCH, C_HEADING, C_THROTTLE, C_ELEV, C_RUDDER, C_MODE = range(6)
N_CMD = 6

# ---- per-vehicle plant parameters --------------------------------------------------------------
PLANT_FIELDS: tuple[str, ...] = (
    "wind_speed_mps",
    "drift_std",
    "drift_time_s",
    "drive_offset_hz",
    "drive_gain_hz_per_pct_v",
    "drive_max_hz",
    "drive_max_hz_per_v",
    "motor_lag_s",
    "servo_lag_s",
    "servo_rate_limit_rad_s",
    "servo_limit_rad",
    "elevator_trim_rad",
    "rudder_trim_rad",
    "battery_capacity_mah",
    "battery_r0_ohm",
    "battery_r1_ohm",
    "battery_c1_f",
    "avionics_power_w",
    "drive_power_w_per_hz3",
    "battery_enabled",
    "fixed_voltage_v",
    "rocking",
    "ahrs_roll_std_rad",
    "ahrs_roll_time_s",
    "ahrs_pitch_std_rad",
    "ahrs_pitch_time_s",
    "ahrs_heading_std_rad",
    "ahrs_heading_time_s",
    "gyro_bias_std_rad_s",
    "gyro_bias_time_s",
    "gyro_noise_std_rad_s",
    "capture_period_s",
    "marker_noise_scale",
    "mount_rocking_roll_rad_per_n",
    "mount_rocking_pitch_rad_per_n",
    "mount_rocking_yaw_rad_per_n",
    "ahrs_heading_reset",  # 1.0: AhrsParams.heading_reset_on_tracking (the AHRS heading reset at every packet)
    "ahrs_startup_roll_rad",  # AhrsParams.startup_*, filter_* (the start-up error and its filter)
    "ahrs_startup_pitch_rad",
    "ahrs_startup_std_rad",
    "ahrs_startup_filtered_s",
    "ahrs_startup_roll_bias_rad_s",
    "ahrs_startup_pitch_bias_rad_s",
    "ahrs_startup_bias_time_s",
    "ahrs_filter_omega_rad_s",
    "ahrs_filter_zeta",
    "ahrs_filter_weight",
    "ahrs_rate_low_pass",  # AhrsParams.rate_low_pass, propagate_hz
    "ahrs_propagate_hz",
    # derived from the entries above and the physics step by derive_plant (per-substep constants)
    "servo_gain",
    "servo_max_step_rad",
    "motor_decay",
    "battery_decay",
    # per control period: decay and noise gain of the slow Ornstein-Uhlenbeck processes
    "drift_decay",
    "drift_gain",
    "ahrs_roll_decay",
    "ahrs_roll_gain",
    "ahrs_pitch_decay",
    "ahrs_pitch_gain",
    "ahrs_heading_decay",
    "ahrs_heading_gain",
    "gyro_bias_decay",
    "gyro_bias_gain",
    # per control period: the complementary filter's transition (complementary_filter_transition)
    "ahrs_filter_f11",
    "ahrs_filter_f12",
    "ahrs_filter_f21",
    "ahrs_filter_f22",
    "ahrs_filter_g1",  # the gyro-bias shift's column and decay (startup_transition)
    "ahrs_filter_g2",
    "ahrs_filter_shift_decay",
    # the tunnel's intermittent unsteadiness (PlantConfig.intermittency_*): mean dwell times of
    # the calm and the gusty spells (s; 0: off), the calm spells' intensity, the intensity's
    # ramp time (s); derived: the gusty spells' intensity, the ramp's decay per period and the
    # probabilities per period of leaving a calm and a gusty spell
    "intermittency_calm_s",
    "intermittency_gusty_s",
    "intermittency_calm_scale",
    "intermittency_ramp_s",
    "intermittency_gusty_scale",
    "intermittency_ramp_decay",
    "intermittency_leave_calm",
    "intermittency_leave_gusty",
    # the jet's lateral meander (PlantConfig.lateral_gust_floor_time_s): its std (m/s; 0: off)
    # and correlation time (s); derived: its decay and noise gain per control period
    "meander_std_mps",
    "meander_time_s",
    "meander_decay",
    "meander_gain",
    # per physics step: the decay of the AHRS's rate low-pass (0: off)
    "rate_low_pass_decay",
)
N_PLANT = len(PLANT_FIELDS)
P = {name: i for i, name in enumerate(PLANT_FIELDS)}
P_WIND = P["wind_speed_mps"]
P_DRIFT_STD = P["drift_std"]
P_DRIFT_TIME = P["drift_time_s"]
P_DRIVE_OFFSET = P["drive_offset_hz"]
P_DRIVE_GAIN = P["drive_gain_hz_per_pct_v"]
P_DRIVE_MAX = P["drive_max_hz"]
P_DRIVE_MAX_PER_V = P["drive_max_hz_per_v"]
P_MOTOR_LAG = P["motor_lag_s"]
P_SERVO_LAG = P["servo_lag_s"]
P_SERVO_RATE = P["servo_rate_limit_rad_s"]
P_SERVO_LIMIT = P["servo_limit_rad"]
P_ELEV_TRIM = P["elevator_trim_rad"]
P_RUDDER_TRIM = P["rudder_trim_rad"]
P_BATT_CAP = P["battery_capacity_mah"]
P_R0 = P["battery_r0_ohm"]
P_R1 = P["battery_r1_ohm"]
P_SERVO_GAIN = P["servo_gain"]
P_SERVO_MAX_STEP = P["servo_max_step_rad"]
P_MOTOR_DECAY = P["motor_decay"]
P_BATT_DECAY = P["battery_decay"]
P_DRIFT_DECAY, P_DRIFT_GAIN = P["drift_decay"], P["drift_gain"]
P_AHRS_ROLL_DECAY, P_AHRS_ROLL_GAIN = P["ahrs_roll_decay"], P["ahrs_roll_gain"]
P_AHRS_PITCH_DECAY, P_AHRS_PITCH_GAIN = P["ahrs_pitch_decay"], P["ahrs_pitch_gain"]
P_AHRS_HDG_DECAY, P_AHRS_HDG_GAIN = P["ahrs_heading_decay"], P["ahrs_heading_gain"]
P_GYRO_BIAS_DECAY, P_GYRO_BIAS_GAIN = P["gyro_bias_decay"], P["gyro_bias_gain"]
P_C1 = P["battery_c1_f"]
P_AVIONICS = P["avionics_power_w"]
P_DRIVE_POWER = P["drive_power_w_per_hz3"]
P_BATT_ON = P["battery_enabled"]
P_FIXED_VOLT = P["fixed_voltage_v"]
P_ROCKING = P["rocking"]
P_AHRS_ROLL_STD, P_AHRS_ROLL_TIME = P["ahrs_roll_std_rad"], P["ahrs_roll_time_s"]
P_AHRS_PITCH_STD, P_AHRS_PITCH_TIME = P["ahrs_pitch_std_rad"], P["ahrs_pitch_time_s"]
P_AHRS_HDG_STD = P["ahrs_heading_std_rad"]
P_AHRS_HDG_TIME = P["ahrs_heading_time_s"]
P_GYRO_BIAS_STD = P["gyro_bias_std_rad_s"]
P_GYRO_BIAS_TIME = P["gyro_bias_time_s"]
P_GYRO_NOISE = P["gyro_noise_std_rad_s"]
P_CAPTURE_PERIOD = P["capture_period_s"]
P_MARKER_SCALE = P["marker_noise_scale"]
P_MOUNT_ROCK = P["mount_rocking_roll_rad_per_n"]  # roll, pitch, yaw: three consecutive entries
P_AHRS_HDG_RESET = P["ahrs_heading_reset"]
P_AHRS_FILTER_OMEGA, P_AHRS_FILTER_ZETA = P["ahrs_filter_omega_rad_s"], P["ahrs_filter_zeta"]
P_AHRS_FILTER_WEIGHT, P_AHRS_FILTER_F11 = P["ahrs_filter_weight"], P["ahrs_filter_f11"]
P_AHRS_BIAS_TIME = P["ahrs_startup_bias_time_s"]
P_INT_CALM_S, P_INT_GUSTY_S = P["intermittency_calm_s"], P["intermittency_gusty_s"]
P_INT_CALM_SCALE, P_INT_RAMP_S = P["intermittency_calm_scale"], P["intermittency_ramp_s"]
P_INT_GUSTY_SCALE, P_INT_RAMP_DECAY = P["intermittency_gusty_scale"], P["intermittency_ramp_decay"]
P_INT_LEAVE_CALM, P_INT_LEAVE_GUSTY = P["intermittency_leave_calm"], P["intermittency_leave_gusty"]
P_MEANDER_STD, P_MEANDER_TIME = P["meander_std_mps"], P["meander_time_s"]
P_MEANDER_DECAY, P_MEANDER_GAIN = P["meander_decay"], P["meander_gain"]
P_RATE_LP_N, P_PROPAGATE_HZ, P_RATE_LP_DECAY = P["ahrs_rate_low_pass"], P["ahrs_propagate_hz"], P["rate_low_pass_decay"]

N_GYRO_NOISE = 2  # per substep: gyro q and r (the attitude loop's rates)
N_SLOW_NOISE = 7  # per period: wind drift, AHRS errors (3), gyro biases (3)
TURBULENCE_SUBSTEPS_MAX = 4
"""The tunnel turbulence is sampled every ``turbulence_substeps(n_sub)`` physics substeps (120 Hz
at the default 30 Hz x 16) and held in between: its spectrum ends below ~5 Hz, far under that
rate, and its random numbers were most of a period's."""

# per-vehicle scratch of one control period (see control_period): the AHRS errors' half-angle
# cosines and sines, the sum of the substeps' cubed flap frequencies, saved free joints, the
# cosine and sine of the Paparazzi body frame's pitch offset, and the board rocking's Euler
# increments per unit of rocking (per newton of thrust and unit sine of the flap phase) at the
# attitude of the period's first substep
(X_ERR_HALF, X_F3_SUM, X_QPOS, X_QVEL, X_OFFSET, X_ROCK_EULER) = (0, 6, 7, 14, 20, 22)
N_SCRATCH = 25


# The three integer helpers are plain Python functions that compiled code inlines
# (register_jitable): the simulator sizes its arrays with them without loading compiled code.
@register_jitable
def turbulence_substeps(n_sub: int) -> int:
    """Physics substeps per turbulence sample: the largest divisor of ``n_sub`` up to 4."""
    return math.gcd(n_sub, TURBULENCE_SUBSTEPS_MAX)


@register_jitable
def fast_normals(n_sub: int) -> int:
    """The normals of a period that the substeps use (turbulence samples, five each; gyro q
    and r per substep; gyro p once, only the observation reads it): the first of the period's
    normals, the slow processes' follow."""
    return (n_sub // turbulence_substeps(n_sub)) * N_TURB_STATE + n_sub * N_GYRO_NOISE + 1


@register_jitable
def period_normals(n_sub: int) -> int:
    """Standard normals a vehicle draws at the start of a control period: those of the
    substeps (:func:`fast_normals`), then the slow processes'; see :func:`control_period` for
    the layout. (The uplink draws its own, as it sends.)"""
    return fast_normals(n_sub) + N_SLOW_NOISE


def _load_mujoco_addresses() -> tuple[int, int]:
    """The addresses of ``mj_step`` and of the ``mjcb_time`` callback pointer in MuJoCo's shared
    library (the one the ``mujoco`` module links), or zeros where it cannot be loaded. The
    kernel receives them as arguments and calls ``mj_step`` through :func:`_call_mj_step`, so
    no address is baked into compiled code and every kernel loads from numba's cache."""
    pkg = Path(mujoco.__file__).parent
    for lib_path in sorted(pkg.glob("libmujoco.so*")) + sorted(pkg.glob("libmujoco*.dylib")):
        try:
            lib = ctypes.CDLL(str(lib_path))
        except OSError:
            continue
        step = ctypes.cast(lib.mj_step, ctypes.c_void_p).value or 0
        try:
            timer = ctypes.addressof(ctypes.c_void_p.in_dll(lib, "mjcb_time"))
        except ValueError:  # not exported: the profiler stays as it is
            timer = 0
        return step, timer
    return 0, 0


_MJ_STEP_ADDR, _MJCB_TIME_ADDR = _load_mujoco_addresses()
W_BADQPOS = int(mujoco.mjtWarning.mjWARN_BADQPOS)
W_BADQVEL = int(mujoco.mjtWarning.mjWARN_BADQVEL)
W_BADQACC = int(mujoco.mjtWarning.mjWARN_BADQACC)
HAVE_COMPILED_STEP = _MJ_STEP_ADDR != 0 and hasattr(mujoco.MjModel, "_address")


@njit(cache=True, error_model="numpy")
def derive_plant(pp: np.ndarray, dt: float, control_dt: float) -> None:
    """Fill a plant vector's precomputed constants from its lags, rates, battery RC pair and
    slow processes: per physics step ``dt`` for the servos and the motor, per control period
    ``control_dt`` for the battery (stepped once a period) and the Ornstein-Uhlenbeck
    processes; the same expressions the step functions evaluate, so the numbers are the same
    bit for bit. Call it whenever those entries change. (Compiled: one call, where a Python
    body would call, and at a cold start load, four compiled functions.)"""
    pp[P_SERVO_GAIN] = servo_gain(dt, pp[P_SERVO_LAG])
    pp[P_SERVO_MAX_STEP] = pp[P_SERVO_RATE] * dt
    pp[P_RATE_LP_DECAY] = rate_low_pass_decay(pp[P_RATE_LP_N], pp[P_PROPAGATE_HZ], dt)
    pp[P_MOTOR_DECAY] = motor_decay(dt, pp[P_MOTOR_LAG])
    pp[P_BATT_DECAY] = battery_decay(control_dt, pp[P_R1], pp[P_C1])
    pp[P_DRIFT_DECAY], pp[P_DRIFT_GAIN] = ou_coefficients(pp[P_DRIFT_STD], pp[P_DRIFT_TIME], control_dt)
    pp[P_AHRS_ROLL_DECAY], pp[P_AHRS_ROLL_GAIN] = ou_coefficients(pp[P_AHRS_ROLL_STD], pp[P_AHRS_ROLL_TIME], control_dt)
    pp[P_AHRS_PITCH_DECAY], pp[P_AHRS_PITCH_GAIN] = ou_coefficients(
        pp[P_AHRS_PITCH_STD], pp[P_AHRS_PITCH_TIME], control_dt
    )
    pp[P_AHRS_HDG_DECAY], pp[P_AHRS_HDG_GAIN] = ou_coefficients(pp[P_AHRS_HDG_STD], pp[P_AHRS_HDG_TIME], control_dt)
    pp[P_GYRO_BIAS_DECAY], pp[P_GYRO_BIAS_GAIN] = ou_coefficients(pp[P_GYRO_BIAS_STD], pp[P_GYRO_BIAS_TIME], control_dt)
    if pp[P_MEANDER_TIME] > 0.0:
        pp[P_MEANDER_DECAY], pp[P_MEANDER_GAIN] = ou_coefficients(pp[P_MEANDER_STD], pp[P_MEANDER_TIME], control_dt)
    else:
        pp[P_MEANDER_DECAY], pp[P_MEANDER_GAIN] = 0.0, 0.0
    f = P_AHRS_FILTER_F11
    pp[f], pp[f + 1], pp[f + 2], pp[f + 3] = complementary_filter_transition(
        pp[P_AHRS_FILTER_OMEGA], pp[P_AHRS_FILTER_ZETA], pp[P_AHRS_FILTER_WEIGHT], control_dt
    )
    _, _, pp[f + 4], _, _, pp[f + 5], pp[f + 6] = startup_transition(
        pp[P_AHRS_FILTER_OMEGA], pp[P_AHRS_FILTER_ZETA], pp[P_AHRS_FILTER_WEIGHT], pp[P_AHRS_BIAS_TIME], control_dt
    )
    (
        pp[P_INT_GUSTY_SCALE],
        pp[P_INT_RAMP_DECAY],
        pp[P_INT_LEAVE_CALM],
        pp[P_INT_LEAVE_GUSTY],
    ) = intermittency_coefficients(
        pp[P_INT_CALM_S], pp[P_INT_GUSTY_S], pp[P_INT_CALM_SCALE], pp[P_INT_RAMP_S], control_dt
    )


@register_jitable
def rate_low_pass_decay(n: float, propagate_hz: float, dt: float) -> float:
    """The per-step decay of the AHRS's rate low-pass over a physics step ``dt``: the firmware
    (``AHRS_PROPAGATE_LOW_PASS_RATES`` = ``n``) updates ``rate += (gyro - rate) / n`` at each
    propagation (``propagate_hz``, one per gyro sample), a decay of ``1 - 1/n`` per propagation, the same per second
    here; 0 (off: the raw rates) for ``n`` <= 1."""
    if not n > 1.0:
        return 0.0
    return math.exp(propagate_hz * dt * math.log(1.0 - 1.0 / n))


@register_jitable
def intermittency_coefficients(
    calm_s: float, gusty_s: float, calm_scale: float, ramp_s: float, control_dt: float
) -> tuple[float, float, float, float]:
    """The intermittent unsteadiness's derived constants: the gusty spells' intensity
    (:func:`~delfly_gym.plant.config.gusty_spell_intensity`: the drift's and the lateral
    floor's stds over a long flight the configured ones), the intensity ramp's decay per control
    period and the probabilities per period of leaving a calm and a gusty spell (mean dwell
    times ``calm_s`` and ``gusty_s``); all zero while the option is off (``calm_s`` 0)."""
    if not (calm_s > 0.0 and gusty_s > 0.0):
        return 0.0, 0.0, 0.0, 0.0
    gusty_scale = gusty_spell_intensity(calm_s, gusty_s, calm_scale)
    decay = math.exp(-control_dt / ramp_s) if ramp_s > 0.0 else 0.0
    return gusty_scale, decay, -math.expm1(-control_dt / calm_s), -math.expm1(-control_dt / gusty_s)


@njit(cache=True, error_model="numpy")
def tunnel_intermittency(
    state: np.ndarray, pp: np.ndarray, turb: np.ndarray, stream: np.ndarray, held: np.ndarray
) -> None:
    """Once per control period, for the vehicles whose plant has the intermittent unsteadiness
    on (``P_INT_CALM_S`` > 0; the others draw nothing): a two-state Markov chain of calm and
    gusty spells (one uniform from the vehicle's stream per period; the first period of an
    episode draws the regime from the chain's stationary distribution and starts at its
    intensity), the intensity ramping to the regime's with ``P_INT_RAMP_DECAY``, and the factor
    it makes of the lateral gusts' std: ``sqrt((I V_W)^2 + (k floor)^2) / sqrt((I V_W)^2 +
    floor^2)`` for intensity ``k``, turbulence intensity ``I`` (the floor's share only)."""
    for b in range(state.shape[0]):
        if held[b] != 0.0 or not pp[b, P_INT_CALM_S] > 0.0:
            continue
        regime = state[b, S_REGIME]
        u = next_uniform(stream, b)
        if regime == 0.0:  # the episode's first period: the stationary regime, no ramp
            p_calm = pp[b, P_INT_CALM_S] / (pp[b, P_INT_CALM_S] + pp[b, P_INT_GUSTY_S])
            regime = 1.0 if u < p_calm else 2.0
            state[b, S_INTENSITY] = pp[b, P_INT_CALM_SCALE] if regime == 1.0 else pp[b, P_INT_GUSTY_SCALE]
        else:
            if regime == 1.0 and u < pp[b, P_INT_LEAVE_CALM]:
                regime = 2.0
            elif regime == 2.0 and u < pp[b, P_INT_LEAVE_GUSTY]:
                regime = 1.0
            target = pp[b, P_INT_CALM_SCALE] if regime == 1.0 else pp[b, P_INT_GUSTY_SCALE]
            state[b, S_INTENSITY] = target + (state[b, S_INTENSITY] - target) * pp[b, P_INT_RAMP_DECAY]
        state[b, S_REGIME] = regime
        k = state[b, S_INTENSITY]
        sv, sw = turb[b, T_SIGMA_V], turb[b, T_SIGMA_W]
        floor2 = max(sv * sv - sw * sw, 0.0)
        state[b, S_LAT_FACTOR] = math.sqrt(sw * sw + k * k * floor2) / sv if sv > 0.0 else 1.0


@njit(cache=True, error_model="numpy")
def tunnel_meander(state: np.ndarray, pp: np.ndarray, stream: np.ndarray, held: np.ndarray) -> None:
    """Once per control period, for the vehicles whose plant has the jet's lateral meander on
    (``P_MEANDER_TIME`` > 0; the others draw nothing): its Ornstein-Uhlenbeck step, the normal
    drawn from the vehicle's stream (after the intermittency's uniform)."""
    for b in range(state.shape[0]):
        if held[b] != 0.0 or not pp[b, P_MEANDER_TIME] > 0.0:
            continue
        n = next_normal(stream, b)
        state[b, S_MEANDER] = ou_advance(state[b, S_MEANDER], pp[b, P_MEANDER_DECAY], pp[b, P_MEANDER_GAIN], n)


@njit(cache=True, error_model="numpy")
def slow_processes(
    state: np.ndarray,
    pp: np.ndarray,
    gains: np.ndarray,
    noise: np.ndarray,
    dt: float,
    held: np.ndarray,
    scratch: np.ndarray,
) -> None:
    """Once per control period: tunnel mean-speed drift, AHRS errors and gyro biases (OU), the
    complementary filter removing the start-up error (roll and pitch); the cosines and sines of
    half the AHRS errors (the slow ones plus what is left of the start-up error) and of the
    Paparazzi frame's pitch offset into ``scratch`` for the substeps. With the heading reset
    (``P_AHRS_HDG_RESET``) the heading error is not an OU process: the gyro's yaw bias drifts it
    over the period (the uplink resets it at each packet, :func:`uplink`); its normal is drawn
    and left unused."""
    for b in range(state.shape[0]):
        if held[b] != 0.0:
            continue
        s, p, n = state[b], pp[b], noise[b]
        offset = gains[b, G_PITCH_OFFSET]
        scratch[b, X_OFFSET] = math.cos(offset)
        scratch[b, X_OFFSET + 1] = math.sin(offset)
        s[S_DRIFT] = ou_advance(s[S_DRIFT], p[P_DRIFT_DECAY], p[P_DRIFT_GAIN], n[0])
        s[S_AHRS_ERR] = ou_advance(s[S_AHRS_ERR], p[P_AHRS_ROLL_DECAY], p[P_AHRS_ROLL_GAIN], n[1])
        s[S_AHRS_ERR + 1] = ou_advance(s[S_AHRS_ERR + 1], p[P_AHRS_PITCH_DECAY], p[P_AHRS_PITCH_GAIN], n[2])
        for i in range(3):
            s[S_GYRO_BIAS + i] = ou_advance(s[S_GYRO_BIAS + i], p[P_GYRO_BIAS_DECAY], p[P_GYRO_BIAS_GAIN], n[4 + i])
        if p[P_AHRS_HDG_RESET] != 0.0:  # the period's yaw-gyro bias drifts the reset heading
            s[S_AHRS_ERR + 2] += s[S_GYRO_BIAS + 2] * dt
        else:
            s[S_AHRS_ERR + 2] = ou_advance(s[S_AHRS_ERR + 2], p[P_AHRS_HDG_DECAY], p[P_AHRS_HDG_GAIN], n[3])
        f = P_AHRS_FILTER_F11
        for i in range(2):  # the complementary filter removing the start-up error
            y, beta, shift = s[S_AHRS_STARTUP + i], s[S_AHRS_BIAS_ERR + i], s[S_AHRS_BIAS_SHIFT + i]
            s[S_AHRS_STARTUP + i] = p[f] * y + p[f + 1] * beta + p[f + 4] * shift
            s[S_AHRS_BIAS_ERR + i] = p[f + 2] * y + p[f + 3] * beta + p[f + 5] * shift
            s[S_AHRS_BIAS_SHIFT + i] = p[f + 6] * shift
        for i in range(3):
            e = 0.5 * (s[S_AHRS_ERR + i] + s[S_AHRS_STARTUP + i]) if i < 2 else 0.5 * s[S_AHRS_ERR + i]
            scratch[b, X_ERR_HALF + 2 * i] = math.cos(e)
            scratch[b, X_ERR_HALF + 2 * i + 1] = math.sin(e)
        scratch[b, X_F3_SUM] = 0.0


@intrinsic
def _address_as_pointer(typingctx, addr, like):
    """An integer address as a pointer to the dtype of the array ``like`` (for
    :func:`borrowed`)."""
    ptr = types.CPointer(like.dtype)
    sig = ptr(types.uintp, like)

    def codegen(context, builder, signature, args):
        return builder.inttoptr(args[0], context.get_value_type(ptr))

    return sig, codegen


@njit(cache=True, error_model="numpy", inline="always")
def borrowed(a: np.ndarray) -> np.ndarray:
    """A view of the C-contiguous array ``a`` without a reference count: passing it to a
    function, or taking a row of it, costs no atomic increment and decrement, as doing so with
    ``a`` does (numba counts references atomically). Valid only while ``a`` is alive: within
    the call that made it."""
    return carray(_address_as_pointer(a.ctypes.data, a), a.shape)


@njit(cache=True, error_model="numpy")
def substep_forces(
    qpos: np.ndarray,
    qvel: np.ndarray,
    qfrc: np.ndarray,
    state: np.ndarray,
    cmd: np.ndarray,
    pp: np.ndarray,
    ap: np.ndarray,
    gains: np.ndarray,
    turb: np.ndarray,
    normals: np.ndarray,
    ring: np.ndarray,
    link: np.ndarray,
    held: np.ndarray,
    scratch: np.ndarray,
    blown: np.ndarray,
    k: int,
    n_sub: int,
    dt: float,
) -> None:
    """Everything but the rigid-body integration, for substep ``k`` of ``n_sub`` of every
    vehicle not ``held``.

    ``qpos`` (B, 7) and ``qvel`` (B, 6) are the free joints (MuJoCo world, body-frame rates);
    ``qfrc`` (B, 6) receives the applied generalised force of each free joint: the world-frame
    force at the CG (the body origin) and the body-frame moment. ``normals``: each vehicle's
    normals of the period (layout in :func:`control_period`); ``scratch``: see
    :data:`N_SCRATCH`.

    The control period hands it borrowed arrays (:func:`borrowed`), so that its calls of the
    firmware and aerodynamics functions count no references.

    The blow-up guard: a vehicle whose free joint or applied force is not finite (or absurdly
    large) before ``mj_step`` is flagged in ``blown`` and parked at rest until its reset, so
    that MuJoCo, which resets the *whole* MjData on a bad value, never sees it; the other
    vehicles of the batch fly on.
    """
    every = turbulence_substeps(n_sub)
    turb_sample = k % every == 0
    i_turb = (k // every) * N_TURB_STATE
    i_gyro = (n_sub // every) * N_TURB_STATE + N_GYRO_NOISE * k
    last = k == n_sub - 1
    two_pi = 2.0 * math.pi
    for b in range(state.shape[0]):
        if held[b] != 0.0:
            for i in range(6):
                qfrc[b, i] = 0.0
            continue
        if blown[b] != 0.0:  # parked until its reset (the blow-up guard below)
            _park(qpos, qvel, qfrc, b)
            continue
        # rows are indexed in place, never sliced into per-vehicle views: in this loop (B x n_sub
        # times a period) each view would cost two atomic reference-count updates
        # rotation f -> MuJoCo world, entry by entry (no array)
        r00, r01, r02, r10, r11, r12, r20, r21, r22 = quat_to_matrix_entries(
            qpos[b, 3], qpos[b, 4], qpos[b, 5], qpos[b, 6]
        )
        t = state[b, S_TIME]
        captured = t >= link[b, K_NEXT_CAPTURE] - 1e-9  # a tracking capture (recorded below)

        if turb_sample:
            gu, gv, gw = turbulence_step_row(state, b, S_TURB, turb, normals, i_turb, 1.0)
            if pp[b, P_INT_CALM_S] > 0.0:  # the intermittent lateral floor
                gv *= state[b, S_LAT_FACTOR]
            state[b, S_GUST_U], state[b, S_GUST_U + 1], state[b, S_GUST_U + 2] = gu, gv, gw
        else:
            gu, gv, gw = state[b, S_GUST_U], state[b, S_GUST_U + 1], state[b, S_GUST_U + 2]
        # air velocity in the tunnel frame (the wind blows towards -x_w), then relative velocity
        # (tunnel frame = D * MuJoCo world, D = diag(1, -1, -1))
        drift = state[b, S_DRIFT]
        meander = state[b, S_MEANDER]  # the jet's lateral meander (0 while off)
        if pp[b, P_INT_CALM_S] > 0.0:  # the intermittent drift, and the meander as the floor it is
            drift *= state[b, S_INTENSITY]
            meander *= state[b, S_INTENSITY]
        wx = -(pp[b, P_WIND] * (1.0 + drift) + gu)
        rel_m0 = qvel[b, 0] - wx
        rel_m1 = qvel[b, 1] + (gv + meander)  # MuJoCo y = -y_w
        rel_m2 = qvel[b, 2] + gw  # MuJoCo z = -z_w
        u = r00 * rel_m0 + r10 * rel_m1 + r20 * rel_m2
        v = r01 * rel_m0 + r11 * rel_m1 + r21 * rel_m2
        w = r02 * rel_m0 + r12 * rel_m1 + r22 * rel_m2
        pr, qr, rr = qvel[b, 3], qvel[b, 4], qvel[b, 5]

        # the flapping drive first (it needs nothing of this substep's firmware): the flap
        # frequency and phase, whose trigonometry the board's rocking and the aerodynamics share.
        # The battery voltage is held over the control period (the battery steps at its end).
        volt = state[b, S_VOLT] if pp[b, P_BATT_ON] != 0.0 else pp[b, P_FIXED_VOLT]
        f_cmd = flap_frequency_command(
            cmd[b, C_THROTTLE],
            volt,
            pp[b, P_DRIVE_OFFSET],
            pp[b, P_DRIVE_GAIN],
            pp[b, P_DRIVE_MAX],
            pp[b, P_DRIVE_MAX_PER_V],
        )
        f = motor_advance(state[b, S_FLAP_HZ], f_cmd, pp[b, P_MOTOR_DECAY])
        state[b, S_FLAP_HZ] = f
        phase = state[b, S_FLAP_PHASE] + two_pi * f * dt  # < 1/16 cycle per substep (PlantConfig)
        phase = phase - two_pi if phase >= two_pi else phase
        state[b, S_FLAP_PHASE] = phase
        scratch[b, X_F3_SUM] += f * f * f
        sin_ph, cos_ph = math.sin(phase), math.cos(phase)

        # the Paparazzi body frame p, in which the firmware estimates and controls the attitude:
        # the fuselage frame pitched down by the pitch offset, x_p = c x_f + s z_f,
        # z_p = -s x_f + c z_f. The five entries of its orientation the AHRS reads, its rates.
        co, so = scratch[b, X_OFFSET], scratch[b, X_OFFSET + 1]
        p00 = co * r00 + so * r02
        p10 = co * r10 + so * r12
        p20 = co * r20 + so * r22
        p22 = co * r22 - so * r20
        rate_p = co * pr + so * rr
        rate_r = co * rr - so * pr

        # AHRS: the true attitude of frame p, plus the board's rocking on its foam mount (a
        # small rotation about the p axes, in phase with the stroke, in proportion to the
        # flapping thrust), plus the slow errors; as half-angle cosines and sines (what the
        # firmware's quaternions need)
        cr, sr, cp, sp, cy, sy = half_angles_of_mujoco_entries(p00, p10, p20, r21, p22)
        cy_fus, sy_fus = cy, sy  # the fuselage's heading (frame p's yaw), as the tracking sees it
        rock = pp[b, P_ROCKING] * flapping_thrust_row(u, f, ap, b)
        if k == 0:  # the rotation's Euler increments per unit, at this period's attitude
            m_roll, m_pitch, m_yaw = body_rotation_to_euler(
                pp[b, P_MOUNT_ROCK],
                pp[b, P_MOUNT_ROCK + 1],
                pp[b, P_MOUNT_ROCK + 2],
                2.0 * sr * cr,
                cr * cr - sr * sr,
                2.0 * sp * cp,
                cp * cp - sp * sp,
            )
            scratch[b, X_ROCK_EULER], scratch[b, X_ROCK_EULER + 1], scratch[b, X_ROCK_EULER + 2] = (
                m_roll,
                m_pitch,
                m_yaw,
            )
        if rock != 0.0:
            a = rock * sin_ph
            cr, sr = add_small_half_angle(cr, sr, a * scratch[b, X_ROCK_EULER])
            cp, sp = add_small_half_angle(cp, sp, a * scratch[b, X_ROCK_EULER + 1])
            cy, sy = add_small_half_angle(cy, sy, a * scratch[b, X_ROCK_EULER + 2])
        if captured:  # the tracking capture: position, the fuselage's and the board's headings
            heading_fus = heading_board = 0.0  # only the heading reset reads them
            if pp[b, P_AHRS_HDG_RESET] != 0.0:
                heading_fus, heading_board = 2.0 * math.atan2(sy_fus, cy_fus), 2.0 * math.atan2(sy, cy)
            record_capture_row(ring, link, b, t, qpos[b, 0], -qpos[b, 1], -qpos[b, 2], heading_fus, heading_board)
            link[b, K_NEXT_CAPTURE] += pp[b, P_CAPTURE_PERIOD]
        cr, sr = add_half_angles(cr, sr, scratch[b, X_ERR_HALF], scratch[b, X_ERR_HALF + 1])
        cp, sp = add_half_angles(cp, sp, scratch[b, X_ERR_HALF + 2], scratch[b, X_ERR_HALF + 3])
        cy, sy = add_half_angles(cy, sy, scratch[b, X_ERR_HALF + 4], scratch[b, X_ERR_HALF + 5])
        # gyro rates of the board (frame p): the body's, the board's rocking rate, bias, noise
        ax, ay, az = rock * pp[b, P_MOUNT_ROCK], rock * pp[b, P_MOUNT_ROCK + 1], rock * pp[b, P_MOUNT_ROCK + 2]
        w_rock = two_pi * f * cos_ph
        gn = pp[b, P_GYRO_NOISE]
        gyro_q = qr + ay * w_rock + state[b, S_GYRO_BIAS + 1] + gn * normals[b, i_gyro]
        gyro_r = rate_r + az * w_rock + state[b, S_GYRO_BIAS + 2] + gn * normals[b, i_gyro + 1]
        if last:  # the observation: the estimate as fuselage Euler angles, rates in frame f
            gyro_p = rate_p + ax * w_rock + state[b, S_GYRO_BIAS] + gn * normals[b, i_gyro + 2]
            write_estimate(state, b, cr, sr, cp, sp, cy, sy, gyro_p, gyro_q, gyro_r, co, so)

        lp = pp[b, P_RATE_LP_DECAY]
        if lp > 0.0:  # the AHRS's low-passed rates, which the loop's D terms read
            gyro_q = lp * state[b, S_RATE_LP] + (1.0 - lp) * gyro_q
            gyro_r = lp * state[b, S_RATE_LP + 1] + (1.0 - lp) * gyro_r
            state[b, S_RATE_LP], state[b, S_RATE_LP + 1] = gyro_q, gyro_r
        if cmd[b, C_MODE] == 0.0:
            elev_cmd, rud_cmd = attitude_step_row(
                state,
                b,
                S_ATT,
                cmd[b, C_PITCH] - gains[b, G_PITCH_OFFSET],  # the fuselage pitch command in frame p
                cmd[b, C_HEADING],
                cr,
                sr,
                cp,
                sp,
                cy,
                sy,
                gyro_q,
                gyro_r,
                dt,
                gains,
                k == 0,
            )
        else:
            elev_cmd = min(max(cmd[b, C_ELEV], -1.0), 1.0)
            rud_cmd = min(max(cmd[b, C_RUDDER], -1.0), 1.0)
        state[b, S_ELEV_CMD], state[b, S_RUDDER_CMD] = elev_cmd, rud_cmd
        lim = pp[b, P_SERVO_LIMIT]
        gain, max_step = pp[b, P_SERVO_GAIN], pp[b, P_SERVO_MAX_STEP]
        elev = servo_advance(state[b, S_ELEV], elev_cmd * lim + pp[b, P_ELEV_TRIM], gain, max_step, lim)
        rudder = servo_advance(state[b, S_RUDDER], rud_cmd * lim + pp[b, P_RUDDER_TRIM], gain, max_step, lim)
        state[b, S_ELEV], state[b, S_RUDDER] = elev, rudder

        fx, fy, fz, mx, my, mz = aero_wrench_row(
            u, v, w, pr, qr, rr, f, sin_ph, cos_ph, elev, rudder, pp[b, P_ROCKING], ap, b
        )
        qfrc[b, 0] = r00 * fx + r01 * fy + r02 * fz
        qfrc[b, 1] = r10 * fx + r11 * fy + r12 * fz
        qfrc[b, 2] = r20 * fx + r21 * fy + r22 * fz
        qfrc[b, 3], qfrc[b, 4], qfrc[b, 5] = mx, my, mz
        state[b, S_TIME] = t + dt
        if not _sane_row(qpos, qvel, qfrc, b):  # the blow-up guard
            blown[b] = 1.0
            _park(qpos, qvel, qfrc, b)


@njit(cache=True, error_model="numpy", inline="always")
def write_estimate(
    state: np.ndarray,
    b: int,
    cr: float,
    sr: float,
    cp: float,
    sp: float,
    cy: float,
    sy: float,
    gyro_p: float,
    gyro_q: float,
    gyro_r: float,
    co: float,
    so: float,
) -> None:
    """Vehicle ``b``'s AHRS estimate for the observation: the estimated attitude of frame p
    (half angles) as fuselage 3-2-1 Euler angles, and the gyro rates (frame p) in frame f."""
    qw, qx, qy, qz = quat_of_half_angles(cr, sr, cp, sp, cy, sy)
    e00, _, e02, e10, _, e12, e20, e21, e22 = quat_to_matrix_entries(qw, qx, qy, qz)
    # R_wf = R_wp M^T: x_f = c x_p - s z_p, z_f = s x_p + c z_p (y_f = y_p)
    f00 = co * e00 - so * e02
    f10 = co * e10 - so * e12
    f20 = co * e20 - so * e22
    f22 = so * e20 + co * e22
    s_pitch = min(max(-f20, -1.0), 1.0)
    state[b, S_EST] = math.atan2(e21, f22)
    state[b, S_EST + 1] = math.asin(s_pitch)
    state[b, S_EST + 2] = math.atan2(f10, f00)
    state[b, S_GYRO] = co * gyro_p - so * gyro_r
    state[b, S_GYRO + 1] = gyro_q
    state[b, S_GYRO + 2] = so * gyro_p + co * gyro_r


@njit(cache=True, error_model="numpy")
def battery_period(
    state: np.ndarray, pp: np.ndarray, held: np.ndarray, scratch: np.ndarray, n_sub: int, dt: float
) -> None:
    """The battery of every vehicle over the control period ``dt`` just flown, at the mean
    current of its substeps (the voltage was held over them, so the mean current is that of
    the mean cubed flap frequency)."""
    for b in range(state.shape[0]):
        s, p = state[b], pp[b]
        if held[b] != 0.0 or p[P_BATT_ON] == 0.0:
            continue
        current = battery_current_of_power(scratch[b, X_F3_SUM] / n_sub, s[S_VOLT], p[P_AVIONICS], p[P_DRIVE_POWER])
        soc, v1, vt = battery_advance(s[S_SOC], s[S_V1], current, dt, p[P_BATT_CAP], p[P_R0], p[P_R1], p[P_BATT_DECAY])
        s[S_SOC], s[S_V1], s[S_VOLT], s[S_CURRENT] = soc, v1, vt, current


@njit(cache=True, error_model="numpy")
def uplink(
    state: np.ndarray,
    ring: np.ndarray,
    link: np.ndarray,
    pending: np.ndarray,
    lp: np.ndarray,
    stream: np.ndarray,
    pp: np.ndarray,
    held: np.ndarray,
    max_sends: int,
) -> None:
    """The tracking uplink of every vehicle not ``held`` up to its current time (its random
    numbers from its stream, as each packet is sent). With the AHRS heading reset
    (``P_AHRS_HDG_RESET``), a vehicle that received a packet has its heading error set to the
    newest packet's reset (:func:`~delfly_gym.plant.sensors.heading_reset_error`) plus the gyro's
    yaw bias integrated since then; it applies from the next period."""
    for b in range(state.shape[0]):
        if held[b] == 0.0:
            received = link[b, K_RECEIVED]
            link_update(
                link[b], ring[b], pending[b], state[b, S_TIME], lp[b], stream, b, pp[b, P_MARKER_SCALE], max_sends
            )
            if pp[b, P_AHRS_HDG_RESET] != 0.0 and link[b, K_RECEIVED] != received:
                e, t_reset = heading_reset_error(ring[b], link[b])
                if not math.isnan(e):
                    state[b, S_AHRS_ERR + 2] = e + state[b, S_GYRO_BIAS + 2] * (state[b, S_TIME] - t_reset)


@njit(cache=True, error_model="numpy", inline="always")
def _sane_row(qpos: np.ndarray, qvel: np.ndarray, qfrc: np.ndarray, b: int) -> bool:
    """Whether vehicle ``b``'s free joint and applied force are finite and not absurdly large."""
    ok = True
    for i in range(7):
        if not (abs(qpos[b, i]) < 1e6):
            ok = False
    for i in range(6):
        if not (abs(qvel[b, i]) < 1e6 and abs(qfrc[b, i]) < 1e6):
            ok = False
    return ok


@njit(cache=True, error_model="numpy", inline="always")
def _park(qpos: np.ndarray, qvel: np.ndarray, qfrc: np.ndarray, b: int) -> None:
    """Vehicle ``b`` at rest at the origin, no force applied."""
    qpos[b, 0] = qpos[b, 1] = qpos[b, 2] = 0.0
    qpos[b, 3], qpos[b, 4], qpos[b, 5], qpos[b, 6] = 1.0, 0.0, 0.0, 0.0
    for i in range(6):
        qvel[b, i] = 0.0
        qfrc[b, i] = 0.0


@njit(cache=True, error_model="numpy")
def hold_joints(qpos: np.ndarray, qvel: np.ndarray, held: np.ndarray, scratch: np.ndarray, restore: bool) -> None:
    """Save (``restore`` False) or put back the free joints of the ``held`` vehicles."""
    for b in range(qpos.shape[0]):
        if held[b] != 0.0:
            for i in range(7):
                if restore:
                    qpos[b, i] = scratch[b, X_QPOS + i]
                else:
                    scratch[b, X_QPOS + i] = qpos[b, i]
            for i in range(6):
                if restore:
                    qvel[b, i] = scratch[b, X_QVEL + i]
                else:
                    scratch[b, X_QVEL + i] = qvel[b, i]


@njit(cache=True, error_model="numpy")
def draw_noise(stream: np.ndarray, held: np.ndarray, normals: np.ndarray) -> None:
    """Each vehicle's normals of this period from its own stream (``stream`` (B, 4), see
    :mod:`~delfly_gym.plant.streams`) into ``normals``. Held vehicles draw none."""
    for b in range(normals.shape[0]):
        if held[b] == 0.0:
            fill_row(stream, b, normals)


def _call_mj_step(step_addr: int, model: mujoco.MjModel, data: mujoco.MjData) -> None:
    """``mj_step(model, data)``. In Python (the uncompiled control period) ``model`` and
    ``data`` are MuJoCo's objects and ``step_addr`` is unused; in compiled code (the overload
    below) all three are integer addresses."""
    mujoco.mj_step(model, data)


@intrinsic
def _call_void_fn2(typingctx, fn_addr, arg0, arg1):
    """Call the C function ``void f(void *, void *)`` at the integer address ``fn_addr`` with
    the integer addresses ``arg0`` and ``arg1``. The address is a runtime value (an argument),
    not a constant of the compiled code, so a function that calls it can be cached."""
    if not all(isinstance(t, types.Integer) for t in (fn_addr, arg0, arg1)):
        return None
    sig = types.void(fn_addr, arg0, arg1)

    def codegen(context, builder, signature, args):
        voidptr = ir.IntType(8).as_pointer()
        fnty = ir.FunctionType(ir.VoidType(), [voidptr, voidptr])
        fn = builder.inttoptr(args[0], fnty.as_pointer())
        builder.call(fn, [builder.inttoptr(args[1], voidptr), builder.inttoptr(args[2], voidptr)])
        return context.get_dummy_value()

    return sig, codegen


@overload(_call_mj_step)
def _call_mj_step_compiled(step_addr, model, data):
    if all(isinstance(t, types.Integer) for t in (step_addr, model, data)):

        def impl(step_addr, model, data):
            _call_void_fn2(step_addr, model, data)

        return impl
    return None


def _pause_profiler(timer_addr: int) -> int:
    """Switch MuJoCo's built-in profiler off for the substeps: store 0 in its ``mjcb_time``
    callback pointer at ``timer_addr`` and return the callback, for :func:`_resume_profiler`.
    In Python (the uncompiled control period) it does nothing."""
    return 0


def _resume_profiler(timer_addr: int, callback: int) -> None:
    """Put back the ``mjcb_time`` callback that :func:`_pause_profiler` took (Python: nothing)."""


@intrinsic
def _word_at(typingctx, addr):
    """The integer address ``addr`` as a pointer to one machine word."""
    if not isinstance(addr, types.Integer):
        return None
    ptr = types.CPointer(types.uintp)
    sig = ptr(addr)

    def codegen(context, builder, signature, args):
        return builder.inttoptr(args[0], context.get_value_type(ptr))

    return sig, codegen


@overload(_pause_profiler)
def _pause_profiler_compiled(timer_addr):
    if isinstance(timer_addr, types.Integer):

        def impl(timer_addr):
            if timer_addr == 0:
                return np.uintp(0)  # the callback's type either way (no float unification)
            slot = carray(_word_at(timer_addr), (1,))
            callback = slot[0]
            slot[0] = 0
            return callback

        return impl
    return None


@overload(_resume_profiler)
def _resume_profiler_compiled(timer_addr, callback):
    if isinstance(timer_addr, types.Integer):

        def impl(timer_addr, callback):
            if timer_addr != 0:
                carray(_word_at(timer_addr), (1,))[0] = callback

        return impl
    return None


def _control_period_body(
    step_addr,
    timer_addr,
    model_addr,
    data_addr,
    qpos,
    qvel,
    qfrc,
    state,
    cmd,
    pp,
    ap,
    gains,
    turb,
    normals,
    ring,
    link,
    pending,
    lp,
    blown,
    summary,
    held,
    scratch,
    stream,
    warnings,
    n_sub,
    dt,
    control_dt,
    max_sends,
):
    """The fused control period (see :func:`control_period`), ``mj_step`` through
    :func:`_call_mj_step`: compiled (``_control_period_compiled``) with ``step_addr``,
    ``timer_addr``, ``model_addr`` and ``data_addr`` the addresses of ``mj_step``, of the
    ``mjcb_time`` callback pointer (0: leave the profiler alone), the MjModel and the MjData;
    in Python with MuJoCo's objects (and the profiler left on)."""
    # every array borrowed once: the calls and row views below count no references
    qpos, qvel, qfrc, state, cmd = borrowed(qpos), borrowed(qvel), borrowed(qfrc), borrowed(state), borrowed(cmd)
    pp, ap, gains, turb, normals = borrowed(pp), borrowed(ap), borrowed(gains), borrowed(turb), borrowed(normals)
    ring, link, pending, lp = borrowed(ring), borrowed(link), borrowed(pending), borrowed(lp)
    blown, summary, held, scratch, stream = (
        borrowed(blown),
        borrowed(summary),
        borrowed(held),
        borrowed(scratch),
        borrowed(stream),
    )
    draw_noise(stream, held, normals)
    n_fast = fast_normals(n_sub)
    slow_processes(state, pp, gains, normals[:, n_fast : n_fast + N_SLOW_NOISE], control_dt, held, scratch)
    tunnel_intermittency(state, pp, turb, stream, held)
    tunnel_meander(state, pp, stream, held)
    hold_joints(qpos, qvel, held, scratch, False)
    bad_before = warnings[W_BADQPOS] + warnings[W_BADQVEL] + warnings[W_BADQACC]
    # MuJoCo's profiler (the mjcb_time callback that importing mujoco installs) reads the clock
    # about 14 times per mj_step: two thirds of a one-vehicle substep, and nothing reads this
    # model's timers. Off for the substeps, back before the period returns (a thread that steps
    # another model meanwhile, mj_step releasing the GIL, may record one garbled timer sample).
    profiler = _pause_profiler(timer_addr)
    for k in range(n_sub):
        substep_forces(
            qpos,
            qvel,
            qfrc,
            state,
            cmd,
            pp,
            ap,
            gains,
            turb,
            normals,
            ring,
            link,
            held,
            scratch,
            blown,
            k,
            n_sub,
            dt,
        )
        _call_mj_step(step_addr, model_addr, data_addr)
    _resume_profiler(timer_addr, profiler)
    hold_joints(qpos, qvel, held, scratch, True)
    battery_period(state, pp, held, scratch, n_sub, control_dt)
    uplink(state, ring, link, pending, lp, stream, pp, held, max_sends)
    summarize(qpos, qvel, state, summary)
    whole_batch_bad = warnings[W_BADQPOS] + warnings[W_BADQVEL] + warnings[W_BADQACC] != bad_before
    for b in range(state.shape[0]):
        if held[b] != 0.0:
            continue  # put back as it was
        if blown[b] != 0.0 or whole_batch_bad:
            blown[b] = 1.0
            summary[b, Q_FINITE] = 0.0
    return whole_batch_bad


# the whole control period as one compiled call; mj_step's address is an argument, so it is cached
_control_period_compiled = njit(cache=True, error_model="numpy")(_control_period_body)


def control_period(
    model: mujoco.MjModel,
    data: mujoco.MjData,
    arrays: tuple[np.ndarray, ...],
    n_sub: int,
    dt: float,
    control_dt: float,
    max_sends: int,
    compiled: bool = True,
    addresses: tuple | None = None,
) -> bool:
    """Advance every vehicle by one control period: slow processes, ``n_sub`` substeps of every
    component plus ``mj_step``, the battery, the tracking uplink, then the true-state summary
    (B, 13).

    ``arrays`` = (qpos, qvel, qfrc views; state, cmd, plant, aero, gains, turbulence
    coefficients; normals; ring, link, pending, link parameters; blown flags; summary; held
    flags; scratch; random streams). ``normals`` (B, n) receives each vehicle's standard
    normals of the period, drawn from its own stream (``stream`` (B, 4) uint64, see
    :mod:`~delfly_gym.plant.streams`): five per turbulence sample (one every
    :func:`turbulence_substeps`), gyro q and r per substep, gyro p, then ``N_SLOW_NOISE``
    (:func:`period_normals`); the uplink draws its own from the stream as it sends (at most
    ``max_sends`` a period). ``blown`` (B,) flags vehicles parked after a blow-up. ``held``
    (B,) flags vehicles that are put back exactly as they were (no component runs for them and
    they draw no random numbers; their joints are restored after the substeps). ``scratch``
    (B, N_SCRATCH) is working memory.

    With ``compiled`` (and MuJoCo's library loadable) the whole period, ``mj_step`` included,
    is one compiled call (``addresses``: the model and data addresses and the live warning
    counters, if already at hand); otherwise Python calls ``mujoco.mj_step`` between the same
    compiled pieces. Both give the same numbers. The compiled period switches MuJoCo's
    built-in profiler (``mjcb_time``, which ``import mujoco`` installs) off for its substeps
    and puts it back before it returns, so this model's ``data.timer`` counts the substeps'
    calls but no time; a thread stepping another model in those microseconds (``mj_step``
    releases the GIL) may record one garbled timer duration.
    Returns whether MuJoCo itself flagged bad values (then every vehicle not held is marked
    blown).
    """
    if compiled and HAVE_COMPILED_STEP:
        m_addr, d_addr, warnings = addresses or (model._address, data._address, data.warning.number)
        return bool(
            _control_period_compiled(
                _MJ_STEP_ADDR, _MJCB_TIME_ADDR, m_addr, d_addr, *arrays, warnings, n_sub, dt, control_dt, max_sends
            )
        )
    return bool(_control_period_body(0, 0, model, data, *arrays, data.warning.number, n_sub, dt, control_dt, max_sends))


class CompiledPeriod:
    """:func:`control_period` of one model's batch, compiled, with its arguments bound once and
    the machine code for their types looked up once: numba's dispatcher otherwise re-derives the
    types of the 28 arguments on every call (several microseconds, a tenth of a single env's
    step). The arrays must stay the same objects (views of the simulator's own arrays and of
    this model's ``MjData``) for the life of the instance.

    Args:
        model, data: the MuJoCo model and its data.
        arrays: as :func:`control_period`'s.
        n_sub, dt, control_dt, max_sends: as :func:`control_period`'s.
    """

    def __init__(
        self,
        model: mujoco.MjModel,
        data: mujoco.MjData,
        arrays: tuple[np.ndarray, ...],
        n_sub: int,
        dt: float,
        control_dt: float,
        max_sends: int,
    ) -> None:
        if not HAVE_COMPILED_STEP:
            raise RuntimeError("MuJoCo's mj_step could not be loaded for compiled code")
        self._keep = (model, data)  # the addresses below stay valid while these live (the arrays are in args)
        self.args = (
            _MJ_STEP_ADDR,
            _MJCB_TIME_ADDR,
            model._address,
            data._address,
            *arrays,
            data.warning.number,
            int(n_sub),
            float(dt),
            float(control_dt),
            int(max_sends),
        )
        self._entry = None

    def __call__(self) -> bool:
        """One control period of the batch; whether MuJoCo flagged bad values (see
        :func:`control_period`)."""
        if self._entry is None:  # the first call compiles or loads the kernel, checking the types
            bad = _control_period_compiled(*self.args)
            overload = _control_period_compiled.overloads.get(tuple(numba.typeof(a) for a in self.args))
            # the machine code for exactly these types; where numba chose a compatible one
            # instead (no exact match), keep going through its dispatcher
            self._entry = overload.entry_point if overload is not None else _control_period_compiled
            return bool(bad)
        return bool(self._entry(*self.args))


# ---- true state of every vehicle, in one call ----------------------------------------------------
(Q_X, Q_Y, Q_Z, Q_VX, Q_VY, Q_VZ, Q_ROLL, Q_PITCH, Q_YAW, Q_P, Q_Q, Q_R, Q_FINITE) = range(13)
N_SUMMARY = 13


@njit(cache=True, error_model="numpy")
def summarize(qpos: np.ndarray, qvel: np.ndarray, state: np.ndarray, out: np.ndarray) -> None:
    """Fill ``out`` (B, 13) with each vehicle's tunnel-frame position, velocity, 3-2-1 attitude,
    body rates and a finiteness flag (1.0 when every simulated quantity is finite)."""
    for b in range(qpos.shape[0]):
        ok = True
        for i in range(7):
            if not math.isfinite(qpos[b, i]):
                ok = False
        for i in range(6):
            if not math.isfinite(qvel[b, i]):
                ok = False
        for i in range(state.shape[1]):
            if not math.isfinite(state[b, i]):
                ok = False
        out[b, Q_FINITE] = 1.0 if ok else 0.0
        out[b, Q_X] = qpos[b, 0]
        out[b, Q_Y] = -qpos[b, 1]
        out[b, Q_Z] = -qpos[b, 2]
        out[b, Q_VX] = qvel[b, 0]
        out[b, Q_VY] = -qvel[b, 1]
        out[b, Q_VZ] = -qvel[b, 2]
        out[b, Q_P] = qvel[b, 3]
        out[b, Q_Q] = qvel[b, 4]
        out[b, Q_R] = qvel[b, 5]
        if ok:
            r00, _, _, r10, _, _, r20, r21, r22 = quat_to_matrix_entries(qpos[b, 3], qpos[b, 4], qpos[b, 5], qpos[b, 6])
            out[b, Q_ROLL], out[b, Q_PITCH], out[b, Q_YAW] = euler_of_mujoco_entries(r00, r10, r20, r21, r22)
        else:
            out[b, Q_ROLL] = out[b, Q_PITCH] = out[b, Q_YAW] = math.nan
