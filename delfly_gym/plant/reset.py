"""The reset of a batch of vehicles in one compiled call: every state, filter and link entry of
each vehicle written from its trim and the random numbers drawn from its own stream."""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from .attitude import N_ATT_STATE, preload_attitude_state
from .battery import battery_current
from .dynamics import (
    C_PITCH,
    C_THROTTLE,
    S_AHRS_BIAS_ERR,
    S_AHRS_BIAS_SHIFT,
    S_AHRS_ERR,
    S_AHRS_STARTUP,
    S_ATT,
    S_CURRENT,
    S_DRIFT,
    S_ELEV,
    S_FLAP_HZ,
    S_FLAP_PHASE,
    S_GYRO_BIAS,
    S_MEANDER,
    S_RATE_LP,
    S_SOC,
    S_TURB,
    S_V1,
    S_VOLT,
    P,
    write_estimate,
)
from .rotations import euler_to_quat
from .sensors import (
    K_ARRIVAL,
    K_HEADING,
    K_NEXT_CAPTURE,
    K_NEXT_SEND,
    K_OUTAGE_UNTIL,
    K_RECEIVED,
    K_T,
    K_X,
    complementary_filter_transition,
)
from .streams import next_normal, next_uniform, seed_row
from .turbulence import N_TURB_STATE, fill_stationary_state

_P_DRIVE_GAIN = P["drive_gain_hz_per_pct_v"]
_P_R1 = P["battery_r1_ohm"]
_P_ELEV_TRIM = P["elevator_trim_rad"]
_P_DRIFT_STD = P["drift_std"]
_P_AHRS_ROLL_STD = P["ahrs_roll_std_rad"]
_P_AHRS_PITCH_STD = P["ahrs_pitch_std_rad"]
_P_AHRS_HDG_STD = P["ahrs_heading_std_rad"]
_P_AHRS_HDG_RESET = P["ahrs_heading_reset"]
_P_GYRO_BIAS_STD = P["gyro_bias_std_rad_s"]
_P_STARTUP_ROLL = P["ahrs_startup_roll_rad"]
_P_STARTUP_PITCH = P["ahrs_startup_pitch_rad"]
_P_STARTUP_STD = P["ahrs_startup_std_rad"]
_P_STARTUP_FILTERED = P["ahrs_startup_filtered_s"]
_P_STARTUP_ROLL_BIAS = P["ahrs_startup_roll_bias_rad_s"]
_P_STARTUP_PITCH_BIAS = P["ahrs_startup_pitch_bias_rad_s"]
_P_FILTER_OMEGA, _P_FILTER_ZETA = P["ahrs_filter_omega_rad_s"], P["ahrs_filter_zeta"]
_P_FILTER_WEIGHT = P["ahrs_filter_weight"]
_P_MEANDER_STD, _P_MEANDER_TIME = P["meander_std_mps"], P["meander_time_s"]

# the scalars of a reset (see write_reset)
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
N_STARTUP_NORMALS = 2
"""Normals the reset draws after the others for the AHRS's start-up error (roll, pitch) only where
its spread is on (``AhrsParams.startup_error_std_rad`` > 0): nothing drawn while it is off."""
N_MEANDER_NORMALS = 1
"""The normal the reset draws last for the stationary start of the jet's lateral meander, only
where it is on (``PlantConfig.lateral_gust_floor_time_s`` > 0)."""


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
def write_resets(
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
    chols,
    seeds,
    trims,
    bases,
    variant,
    servo_limit,
    init,
):
    """:func:`write_reset` for each vehicle ``rows[j]``: its stream seeded with ``seeds[j]``
    (4 words), the reset's uniforms and normals drawn from it, its trim numbers ``trims[j]``
    (N_TRIM_NUMBERS) over the reset scalars of its configuration, ``bases[variant[b]]``
    (N_RESET), and that configuration's stationary turbulence factor ``chols[variant[b]]``;
    ``init[j]`` receives the N_INIT columns. Clears the blow-up flag."""
    v = np.empty(bases.shape[1])
    u = np.empty(N_RESET_UNIFORMS)
    z = np.empty(N_RESET_NORMALS + N_STARTUP_NORMALS + N_MEANDER_NORMALS)
    for j in range(rows.shape[0]):
        b = rows[j]
        v[:] = bases[variant[b]]
        blown[b] = 0.0
        seed_row(stream, b, seeds[j])
        for i in range(N_RESET_UNIFORMS):
            u[i] = next_uniform(stream, b)
        for i in range(N_RESET_NORMALS):
            z[i] = next_normal(stream, b)
        for i in range(N_RESET_NORMALS, N_RESET_NORMALS + N_STARTUP_NORMALS):
            z[i] = next_normal(stream, b) if plant[b, _P_STARTUP_STD] != 0.0 else 0.0
        i_meander = N_RESET_NORMALS + N_STARTUP_NORMALS
        z[i_meander] = next_normal(stream, b) if plant[b, _P_MEANDER_TIME] > 0.0 else 0.0
        v[R_FLAP_HZ], v[R_ELEV], v[R_VOLT], v[R_PITCH], v[R_THROTTLE] = (
            trims[j, 0],
            trims[j, 1],
            trims[j, 2],
            trims[j, 3],
            trims[j, 4],
        )
        v[R_ELEV_TRIM_CMD] = (trims[j, 1] - plant[b, _P_ELEV_TRIM]) / servo_limit
        write_reset(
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
            chols[variant[b]],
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
def write_reset(
    b, qpos_all, qvel_all, xfrc_all, state, cmd_all, link_all, ring_all, pending_all, plant, chol, u, z, v, init
):
    """Write vehicle ``b``'s reset state (rows ``b`` of the batch arrays) from its uniforms
    ``u`` (N_RESET_UNIFORMS), normals ``z`` (N_RESET_NORMALS, N_STARTUP_NORMALS, N_MEANDER_NORMALS)
    and scalars ``v`` (the R_* entries); ``chol`` is the Dryden filter's stationary Cholesky
    factor. ``init`` receives the tunnel-frame position, velocity and attitude (9)."""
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
    # with the heading reset at every packet the last packet just reset it (the vehicle holds
    # its attitude): no heading error; else the OU process's stationary draw
    s[S_AHRS_ERR + 2] = 0.0 if pp[_P_AHRS_HDG_RESET] != 0.0 else pp[_P_AHRS_HDG_STD] * n[3]
    for i in range(3):
        s[S_GYRO_BIAS + i] = pp[_P_GYRO_BIAS_STD] * n[4 + i]
    # the complementary filter at control start: roll and pitch off by the flight's start-up
    # error (zero: a settled start), its gyro-bias estimate not yet disturbed (as s[:] left it)
    s[S_AHRS_STARTUP] = pp[_P_STARTUP_ROLL] + pp[_P_STARTUP_STD] * n[7]
    s[S_AHRS_STARTUP + 1] = pp[_P_STARTUP_PITCH] + pp[_P_STARTUP_STD] * n[8]
    # the jet's lateral meander from its stationary distribution (0 while it is off)
    s[S_MEANDER] = pp[_P_MEANDER_STD] * n[9]
    # the AHRS's low-passed rates settled on the gyros at rest (their biases, frame p)
    s[S_RATE_LP], s[S_RATE_LP + 1] = s[S_GYRO_BIAS + 1], s[S_GYRO_BIAS + 2]
    if pp[_P_STARTUP_FILTERED] > 0.0:  # the filter already at work for that long
        f11, _, f21, _ = complementary_filter_transition(
            pp[_P_FILTER_OMEGA], pp[_P_FILTER_ZETA], pp[_P_FILTER_WEIGHT], pp[_P_STARTUP_FILTERED]
        )
        for i in range(2):
            e = s[S_AHRS_STARTUP + i]
            s[S_AHRS_STARTUP + i], s[S_AHRS_BIAS_ERR + i] = f11 * e, f21 * e
    # the gyro-bias shift the run's throttle-up brings, which the bias estimate has not learnt
    # yet (a shift of an earlier launch is taken as gone in the idle before this one)
    s[S_AHRS_BIAS_SHIFT] = pp[_P_STARTUP_ROLL_BIAS]
    s[S_AHRS_BIAS_SHIFT + 1] = pp[_P_STARTUP_PITCH_BIAS]
    s[S_AHRS_BIAS_ERR] += pp[_P_STARTUP_ROLL_BIAS]
    s[S_AHRS_BIAS_ERR + 1] += pp[_P_STARTUP_PITCH_BIAS]
    # the first observation: the AHRS's estimate of the Paparazzi body frame (roll 0, the pitch
    # less the offset, the heading) with its errors, as the kernel writes it every period
    offset = v[R_PITCH_OFFSET]
    p_roll = s[S_AHRS_ERR] + s[S_AHRS_STARTUP]
    p_pitch = init[7] - offset + s[S_AHRS_ERR + 1] + s[S_AHRS_STARTUP + 1]
    p_yaw = init[8] + s[S_AHRS_ERR + 2]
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
    link[K_HEADING], link[K_ARRIVAL] = init[8], v[R_LAST_SAMPLE_T]  # frame p's yaw at roll 0
    link[K_RECEIVED] = 1.0
    ring[:] = 0.0
    pending[:] = np.inf
