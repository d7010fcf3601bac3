"""The compiled control-period kernel: every plant component, stepped together over a batch.

One call advances ``B`` vehicles by one control period of ``n_sub`` physics substeps. On each
substep and for each vehicle it steps the tunnel turbulence, records tracking captures, forms
the AHRS estimate and gyro rates, runs the on-board attitude loop, the servos, the motor and the
battery, evaluates the aerodynamic wrench and writes it to MuJoCo's ``xfrc_applied``; then one
``mj_step`` integrates the rigid bodies (all vehicles live in one MuJoCo model, one free body
each, no contacts). After the substeps it runs the tracking uplink.

Everything an episode varies is in flat float64 arrays with a leading batch axis, laid out by
the index constants below, so the kernel needs no Python objects and a batch costs one call.
"""

from __future__ import annotations

import ctypes
import math
from pathlib import Path

import mujoco
import numpy as np
from numba import njit

from .actuators import servo_advance, servo_gain
from .aero import aero_wrench
from .attitude import N_ATT_STATE, attitude_step
from .battery import battery_advance, battery_current, battery_decay
from .drive import flap_frequency_command, motor_advance, motor_decay
from .rotations import euler_of_mujoco_matrix, quat_to_matrix
from .sensors import K_NEXT_CAPTURE, link_update, ou_step, record_capture
from .turbulence import N_TURB_STATE, turbulence_step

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
S_GYRO_BIAS = S["gyro_bias_p_rad_s"]
S_EST = S["est_roll_rad"]
S_GYRO = S["gyro_p_rad_s"]
S_ELEV_CMD = S["elevator_cmd"]
S_RUDDER_CMD = S["rudder_cmd"]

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
    "ahrs_attitude_std_rad",
    "ahrs_attitude_time_s",
    "ahrs_heading_std_rad",
    "ahrs_heading_time_s",
    "gyro_bias_std_rad_s",
    "gyro_bias_time_s",
    "gyro_noise_std_rad_s",
    "capture_period_s",
    "marker_noise_scale",
    # derived from the entries above and the physics step by derive_plant (per-substep constants)
    "servo_gain",
    "servo_max_step_rad",
    "motor_decay",
    "battery_decay",
)
N_PLANT = len(PLANT_FIELDS)
P = {name: i for i, name in enumerate(PLANT_FIELDS)}
P_WIND = P["wind_speed_mps"]
P_DRIFT_STD = P["drift_std"]
P_DRIFT_TIME = P["drift_time_s"]
P_DRIVE_OFFSET = P["drive_offset_hz"]
P_DRIVE_GAIN = P["drive_gain_hz_per_pct_v"]
P_DRIVE_MAX = P["drive_max_hz"]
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
P_C1 = P["battery_c1_f"]
P_AVIONICS = P["avionics_power_w"]
P_DRIVE_POWER = P["drive_power_w_per_hz3"]
P_BATT_ON = P["battery_enabled"]
P_FIXED_VOLT = P["fixed_voltage_v"]
P_ROCKING = P["rocking"]
P_AHRS_ATT_STD = P["ahrs_attitude_std_rad"]
P_AHRS_ATT_TIME = P["ahrs_attitude_time_s"]
P_AHRS_HDG_STD = P["ahrs_heading_std_rad"]
P_AHRS_HDG_TIME = P["ahrs_heading_time_s"]
P_GYRO_BIAS_STD = P["gyro_bias_std_rad_s"]
P_GYRO_BIAS_TIME = P["gyro_bias_time_s"]
P_GYRO_NOISE = P["gyro_noise_std_rad_s"]
P_CAPTURE_PERIOD = P["capture_period_s"]
P_MARKER_SCALE = P["marker_noise_scale"]

N_SUB_NOISE = N_TURB_STATE + 3  # turbulence filters, gyro noise
N_SLOW_NOISE = 7  # wind drift, AHRS errors (3), gyro biases (3)


def _load_mj_step():
    """``mj_step`` from MuJoCo's shared library, callable from compiled code, or None."""
    pkg = Path(mujoco.__file__).parent
    for lib_path in sorted(pkg.glob("libmujoco.so*")) + sorted(pkg.glob("libmujoco*.dylib")):
        try:
            lib = ctypes.CDLL(str(lib_path))
        except OSError:
            continue
        fn = lib.mj_step
        fn.argtypes = [ctypes.c_size_t, ctypes.c_size_t]
        fn.restype = None
        return fn
    return None


_MJ_STEP = _load_mj_step()
W_BADQPOS = int(mujoco.mjtWarning.mjWARN_BADQPOS)
W_BADQVEL = int(mujoco.mjtWarning.mjWARN_BADQVEL)
W_BADQACC = int(mujoco.mjtWarning.mjWARN_BADQACC)
HAVE_COMPILED_STEP = _MJ_STEP is not None and hasattr(mujoco.MjModel, "_address")


def derive_plant(pp: np.ndarray, dt: float) -> None:
    """Fill a plant vector's per-substep constants from its lags, rates and battery RC pair for
    the physics step ``dt`` (the same expressions the step functions evaluate, so the numbers
    are the same bit for bit). Call it whenever those entries change."""
    pp[P_SERVO_GAIN] = servo_gain(dt, pp[P_SERVO_LAG])
    pp[P_SERVO_MAX_STEP] = pp[P_SERVO_RATE] * dt
    pp[P_MOTOR_DECAY] = motor_decay(dt, pp[P_MOTOR_LAG])
    pp[P_BATT_DECAY] = battery_decay(dt, pp[P_R1], pp[P_C1])


@njit(cache=True)
def slow_processes(state: np.ndarray, pp: np.ndarray, noise: np.ndarray, dt: float) -> None:
    """Once per control period: tunnel mean-speed drift, AHRS errors and gyro biases (OU)."""
    for b in range(state.shape[0]):
        s, p, n = state[b], pp[b], noise[b]
        s[S_DRIFT] = ou_step(s[S_DRIFT], p[P_DRIFT_STD], p[P_DRIFT_TIME], dt, n[0])
        s[S_AHRS_ERR] = ou_step(s[S_AHRS_ERR], p[P_AHRS_ATT_STD], p[P_AHRS_ATT_TIME], dt, n[1])
        s[S_AHRS_ERR + 1] = ou_step(s[S_AHRS_ERR + 1], p[P_AHRS_ATT_STD], p[P_AHRS_ATT_TIME], dt, n[2])
        s[S_AHRS_ERR + 2] = ou_step(s[S_AHRS_ERR + 2], p[P_AHRS_HDG_STD], p[P_AHRS_HDG_TIME], dt, n[3])
        for i in range(3):
            s[S_GYRO_BIAS + i] = ou_step(s[S_GYRO_BIAS + i], p[P_GYRO_BIAS_STD], p[P_GYRO_BIAS_TIME], dt, n[4 + i])


@njit(cache=True)
def substep_forces(
    qpos: np.ndarray,
    qvel: np.ndarray,
    xfrc: np.ndarray,
    state: np.ndarray,
    cmd: np.ndarray,
    pp: np.ndarray,
    ap: np.ndarray,
    gains: np.ndarray,
    turb: np.ndarray,
    noise: np.ndarray,
    ring: np.ndarray,
    link: np.ndarray,
    dt: float,
) -> None:
    """Everything but the rigid-body integration, for one substep of every vehicle.

    ``qpos`` (B, 7) and ``qvel`` (B, 6) are the free joints (MuJoCo world, body-frame rates);
    ``xfrc`` (B, 6) receives the world-frame force and torque at each CG; ``noise`` is (B, 8).
    """
    for b in range(state.shape[0]):
        s, p, c = state[b], pp[b], cmd[b]
        rm = quat_to_matrix(qpos[b, 3], qpos[b, 4], qpos[b, 5], qpos[b, 6])  # f -> MuJoCo world
        # tunnel frame = D * MuJoCo world, D = diag(1, -1, -1)
        roll, pitch, yaw = euler_of_mujoco_matrix(rm)
        t = s[S_TIME]
        if t >= link[b, K_NEXT_CAPTURE] - 1e-9:
            record_capture(ring[b], link[b], t, qpos[b, 0], -qpos[b, 1], -qpos[b, 2])
            link[b, K_NEXT_CAPTURE] += p[P_CAPTURE_PERIOD]

        gu, gv, gw = turbulence_step(s[S_TURB : S_TURB + N_TURB_STATE], turb[b], noise[b, 0:5], 1.0)
        s[S_GUST_U], s[S_GUST_U + 1], s[S_GUST_U + 2] = gu, gv, gw
        # air velocity in the tunnel frame (the wind blows towards -x_w), then relative velocity
        wx = -(p[P_WIND] * (1.0 + s[S_DRIFT]) + gu)
        rel_m0 = qvel[b, 0] - wx
        rel_m1 = qvel[b, 1] + gv  # MuJoCo y = -y_w
        rel_m2 = qvel[b, 2] + gw  # MuJoCo z = -z_w
        u = rm[0, 0] * rel_m0 + rm[1, 0] * rel_m1 + rm[2, 0] * rel_m2
        v = rm[0, 1] * rel_m0 + rm[1, 1] * rel_m1 + rm[2, 1] * rel_m2
        w = rm[0, 2] * rel_m0 + rm[1, 2] * rel_m1 + rm[2, 2] * rel_m2
        pr, qr, rr = qvel[b, 3], qvel[b, 4], qvel[b, 5]

        est_roll = roll + s[S_AHRS_ERR]
        est_pitch = pitch + s[S_AHRS_ERR + 1]
        est_yaw = yaw + s[S_AHRS_ERR + 2]
        gn = p[P_GYRO_NOISE]
        gyro_p = pr + s[S_GYRO_BIAS] + gn * noise[b, 5]
        gyro_q = qr + s[S_GYRO_BIAS + 1] + gn * noise[b, 6]
        gyro_r = rr + s[S_GYRO_BIAS + 2] + gn * noise[b, 7]
        s[S_EST], s[S_EST + 1], s[S_EST + 2] = est_roll, est_pitch, est_yaw
        s[S_GYRO], s[S_GYRO + 1], s[S_GYRO + 2] = gyro_p, gyro_q, gyro_r

        if c[C_MODE] == 0.0:
            elev_cmd, rud_cmd = attitude_step(
                s[S_ATT : S_ATT + N_ATT_STATE],
                c[C_PITCH],
                c[C_HEADING],
                est_roll,
                est_pitch,
                est_yaw,
                gyro_q,
                gyro_r,
                dt,
                gains[b],
            )
        else:
            elev_cmd = min(max(c[C_ELEV], -1.0), 1.0)
            rud_cmd = min(max(c[C_RUDDER], -1.0), 1.0)
        s[S_ELEV_CMD], s[S_RUDDER_CMD] = elev_cmd, rud_cmd
        lim = p[P_SERVO_LIMIT]
        gain, max_step = p[P_SERVO_GAIN], p[P_SERVO_MAX_STEP]
        s[S_ELEV] = servo_advance(s[S_ELEV], elev_cmd * lim + p[P_ELEV_TRIM], gain, max_step, lim)
        s[S_RUDDER] = servo_advance(s[S_RUDDER], rud_cmd * lim + p[P_RUDDER_TRIM], gain, max_step, lim)

        volt = s[S_VOLT] if p[P_BATT_ON] != 0.0 else p[P_FIXED_VOLT]
        f_cmd = flap_frequency_command(c[C_THROTTLE], volt, p[P_DRIVE_OFFSET], p[P_DRIVE_GAIN], p[P_DRIVE_MAX])
        f = motor_advance(s[S_FLAP_HZ], f_cmd, p[P_MOTOR_DECAY])
        s[S_FLAP_HZ] = f
        s[S_FLAP_PHASE] = (s[S_FLAP_PHASE] + 2.0 * math.pi * f * dt) % (2.0 * math.pi)

        fx, fy, fz, mx, my, mz = aero_wrench(
            u, v, w, pr, qr, rr, f, s[S_FLAP_PHASE], s[S_ELEV], s[S_RUDDER], p[P_ROCKING], ap[b]
        )
        for i in range(3):
            xfrc[b, i] = rm[i, 0] * fx + rm[i, 1] * fy + rm[i, 2] * fz
            xfrc[b, 3 + i] = rm[i, 0] * mx + rm[i, 1] * my + rm[i, 2] * mz

        if p[P_BATT_ON] != 0.0:
            current = battery_current(f, volt, p[P_AVIONICS], p[P_DRIVE_POWER])
            soc, v1, vt = battery_advance(
                s[S_SOC], s[S_V1], current, dt, p[P_BATT_CAP], p[P_R0], p[P_R1], p[P_BATT_DECAY]
            )
            s[S_SOC], s[S_V1], s[S_VOLT], s[S_CURRENT] = soc, v1, vt, current
        s[S_TIME] = t + dt


@njit(cache=True)
def uplink(
    state: np.ndarray,
    ring: np.ndarray,
    link: np.ndarray,
    pending: np.ndarray,
    lp: np.ndarray,
    noise: np.ndarray,
    pp: np.ndarray,
) -> None:
    """The tracking uplink of every vehicle up to its current time."""
    for b in range(state.shape[0]):
        link_update(link[b], ring[b], pending[b], state[b, S_TIME], lp[b], noise[b], pp[b, P_MARKER_SCALE])


@njit(cache=True)
def park_blown(qpos: np.ndarray, qvel: np.ndarray, xfrc: np.ndarray, blown: np.ndarray) -> None:
    """Per-vehicle blow-up guard before each ``mj_step``: a vehicle whose free joint or applied
    wrench is not finite (or absurdly large) is flagged in ``blown`` and parked at rest, so that
    MuJoCo, which resets the *whole* MjData on a bad value, never sees it; the other vehicles of
    the batch fly on."""
    for b in range(qpos.shape[0]):
        if blown[b] == 0.0:
            ok = True
            for i in range(7):
                if not (abs(qpos[b, i]) < 1e6):
                    ok = False
            for i in range(6):
                if not (abs(qvel[b, i]) < 1e6 and abs(xfrc[b, i]) < 1e6):
                    ok = False
            if ok:
                continue
            blown[b] = 1.0
        qpos[b, 0] = qpos[b, 1] = qpos[b, 2] = 0.0
        qpos[b, 3], qpos[b, 4], qpos[b, 5], qpos[b, 6] = 1.0, 0.0, 0.0, 0.0
        for i in range(6):
            qvel[b, i] = 0.0
            xfrc[b, i] = 0.0


@njit(cache=True)
def fill_link_noise(normals: np.ndarray, uniforms: np.ndarray, offset: int, out: np.ndarray) -> None:
    """Per-send link noise (B, sends, 8): five normals from ``normals[:, offset:]``, three
    uniforms from ``uniforms``."""
    for b in range(out.shape[0]):
        for j in range(out.shape[1]):
            for i in range(5):
                out[b, j, i] = normals[b, offset + 5 * j + i]
            for i in range(3):
                out[b, j, 5 + i] = uniforms[b, 3 * j + i]


def _control_period_body(mj_step_fn):
    """The fused control period, with ``mj_step_fn(model_addr, data_addr)`` as the integrator."""

    def body(
        model_addr,
        data_addr,
        qpos,
        qvel,
        xfrc,
        state,
        cmd,
        pp,
        ap,
        gains,
        turb,
        normals,
        uniforms,
        ring,
        link,
        pending,
        lp,
        link_noise,
        blown,
        summary,
        warnings,
        n_sub,
        dt,
        control_dt,
    ):
        n_sub_noise = n_sub * N_SUB_NOISE
        slow_processes(state, pp, normals[:, n_sub_noise : n_sub_noise + N_SLOW_NOISE], control_dt)
        bad_before = warnings[W_BADQPOS] + warnings[W_BADQVEL] + warnings[W_BADQACC]
        for k in range(n_sub):
            substep_forces(
                qpos, qvel, xfrc, state, cmd, pp, ap, gains, turb, normals[:, k * N_SUB_NOISE :], ring, link, dt
            )
            park_blown(qpos, qvel, xfrc, blown)
            mj_step_fn(model_addr, data_addr)
        fill_link_noise(normals, uniforms, n_sub_noise + N_SLOW_NOISE, link_noise)
        uplink(state, ring, link, pending, lp, link_noise, pp)
        summarize(qpos, qvel, state, summary)
        whole_batch_bad = warnings[W_BADQPOS] + warnings[W_BADQVEL] + warnings[W_BADQACC] != bad_before
        for b in range(state.shape[0]):
            if blown[b] != 0.0 or whole_batch_bad:
                blown[b] = 1.0
                summary[b, Q_FINITE] = 0.0
        return whole_batch_bad

    return body


if HAVE_COMPILED_STEP:
    _mj_step_c = _MJ_STEP

    # a ctypes function pointer cannot be cached: both are compiled once per process (~1 s)
    @njit(cache=False)
    def _mj_step_compiled(model_addr, data_addr):
        _mj_step_c(model_addr, data_addr)

    _control_period_compiled = njit(cache=False)(_control_period_body(_mj_step_compiled))
else:  # pragma: no cover - exercised only where MuJoCo's library cannot be loaded
    _control_period_compiled = None


def control_period(
    model: mujoco.MjModel,
    data: mujoco.MjData,
    arrays: tuple[np.ndarray, ...],
    n_sub: int,
    dt: float,
    control_dt: float,
    compiled: bool = True,
    addresses: tuple | None = None,
) -> bool:
    """Advance every vehicle by one control period: slow processes, ``n_sub`` substeps of every
    component plus ``mj_step``, the tracking uplink, then the true-state summary (B, 13).

    ``arrays`` = (qpos, qvel, xfrc views; state, cmd, plant, aero, gains, turbulence
    coefficients; normals, uniforms; ring, link, pending, link parameters, link-noise scratch;
    blown flags; summary). ``normals`` (B, n) holds each vehicle's standard normals (its
    substeps' ``N_SUB_NOISE`` each, then ``N_SLOW_NOISE``, then five per possible uplink send)
    and ``uniforms`` (B, 3 x sends) its uniforms, so that every vehicle's randomness can come
    from its own generator. ``blown`` (B,) flags vehicles parked after a blow-up.

    With ``compiled`` (and MuJoCo's library loadable) the whole period, ``mj_step`` included,
    is one compiled call (``addresses``: the model and data addresses and the live warning
    counters, if already at hand); otherwise Python calls ``mujoco.mj_step`` between the same
    compiled pieces. Both give the same numbers. Returns whether MuJoCo itself flagged bad
    values (then the whole batch is marked blown).
    """
    if compiled and HAVE_COMPILED_STEP:
        m_addr, d_addr, warnings = addresses or (model._address, data._address, data.warning.number)
        return bool(_control_period_compiled(m_addr, d_addr, *arrays, warnings, n_sub, dt, control_dt))

    def step_fn(_model_addr: object, _data_addr: object) -> None:
        mujoco.mj_step(model, data)

    body = _control_period_body(step_fn)
    return bool(body(None, None, *arrays, data.warning.number, n_sub, dt, control_dt))


# ---- true state of every vehicle, in one call ----------------------------------------------------
(Q_X, Q_Y, Q_Z, Q_VX, Q_VY, Q_VZ, Q_ROLL, Q_PITCH, Q_YAW, Q_P, Q_Q, Q_R, Q_FINITE) = range(13)
N_SUMMARY = 13


@njit(cache=True)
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
            rm = quat_to_matrix(qpos[b, 3], qpos[b, 4], qpos[b, 5], qpos[b, 6])
            out[b, Q_ROLL], out[b, Q_PITCH], out[b, Q_YAW] = euler_of_mujoco_matrix(rm)
        else:
            out[b, Q_ROLL] = out[b, Q_PITCH] = out[b, Q_YAW] = math.nan
