"""The task's compiled per-step maths for a batch of rows: actions to commands, observations,
the true position errors over the PIV window, reward terms, terminations and truncations, the
info. The single env and the vector env run the same kernels through
:class:`~delfly_gym.envs.core.PositionHoldCore`.

Kernels take a few named bundles (:class:`PlantView`, :class:`TaskArrays`, :class:`TaskParams`,
:class:`StepOutput`) whose fields are documented here once; the column layouts come from
:mod:`delfly_gym.envs.layout`. Each kernel binds the fields it uses to locals once, before its
loops: taking an array out of a bundle counts a reference (atomically, in numba), which per row
and entry cost more than the maths.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np
from numba import njit

from ..plant.drive import throttle_of_frequency
from ..plant.dynamics import (
    C_ELEV,
    C_HEADING,
    C_MODE,
    C_PITCH,
    C_RUDDER,
    C_THROTTLE,
    Q_FINITE,
    Q_PITCH,
    Q_ROLL,
    Q_VX,
    Q_X,
    S_EST,
    S_FLAP_HZ,
    S_GYRO,
    S_TIME,
    S_VOLT,
)
from ..plant.reset import INIT_DRIVE_GAIN, INIT_FLAP_HZ, INIT_PITCH, INIT_VOLT
from ..plant.sensors import K_T, K_VX, K_X
from .layout import (
    F_BATTERY_EMPTY,
    F_CRASHED,
    F_NUMERICAL,
    F_OUT_OF_BOUNDS,
    HEADING_HALF_RANGE_DEG,
    I_ATT_DEG,
    I_FLAP_HZ,
    I_POS_ERR,
    I_TERMS,
    I_THROTTLE,
    I_TIME,
    I_VEL,
    I_VOLT,
    IB_END,
    IB_PIV,
    N_INFO,
    N_INFO_FLAGS,
    N_OBS,
    O_AGE,
    O_ATTITUDE,
    O_ERROR,
    O_GYRO,
    O_PREV_ACTION,
    O_TUNNEL_SPEED,
    O_VELOCITY,
    O_VOLTAGE,
    OBS_HIGH,
    OBS_LOW,
    PITCH_CENTER_DEG,
    PITCH_HALF_RANGE_DEG,
    T_ALIVE,
    T_PIV,
    T_POSITION,
    T_THROTTLE,
    THROTTLE_CENTER_PCT,
    THROTTLE_HALF_RANGE_PCT,
)

POSITION_SCALE_M = 0.1
THROTTLE_STEP_SCALE = 0.1
MAX_SPEED_MPS = 20.0
# the attitude envelope (true attitude, see in_envelope): |roll| below 90 deg, pitch in (-30, 120) deg
MAX_ROLL_RAD = math.pi / 2
MIN_PITCH_RAD = -math.pi / 6
MAX_PITCH_RAD = 2 * math.pi / 3


class PlantView(NamedTuple):
    """The simulator's arrays the task reads (rows = vehicles)."""

    summary: np.ndarray  # (B, N_SUMMARY) true state, tunnel frame (plant.dynamics Q_*)
    state: np.ndarray  # (B, N_STATE) the plant's state (S_*)
    link: np.ndarray  # (B, N_LINK_STATE) the tracking link's state (K_*)


class TaskArrays(NamedTuple):
    """The task's per-row arrays (one row per episode)."""

    set_point: np.ndarray  # (B, 3) m, tunnel frame
    wind_speed_mps: np.ndarray  # (B,) each row's tunnel speed (observed)
    actions: np.ndarray  # (B, 3) the clipped actions of this step
    prev_action: np.ndarray  # (B, 3) float32, the previous step's (observed)
    throttle_pct: np.ndarray  # (B,) the throttle flown
    trim_action: np.ndarray  # (B, 3) float32, each row's trim action at its last reset
    errors: np.ndarray  # (B, W, 3) ring of the last W true position errors
    n_steps: np.ndarray  # (B,) int64 steps of each episode so far
    obs: np.ndarray  # (B, N_OBS) float32 the latest observation
    reward: np.ndarray  # (B,)
    terms: np.ndarray  # (B, 4) reward terms (layout.REWARD_TERMS)
    flags: np.ndarray  # (B, 4) bool termination flags (layout.END_FLAGS)
    piv: np.ndarray  # (B,) bool PIV-ready now
    terminated: np.ndarray  # (B,) bool
    truncated: np.ndarray  # (B,) bool


class TaskParams(NamedTuple):
    """The task's settings (shared by every row)."""

    box_m: np.ndarray  # (3,) safety-box half-widths
    weights: np.ndarray  # (4,) reward weights (layout.REWARD_TERMS order)
    piv_threshold_m: float
    critical_voltage_v: float
    battery_on: bool
    fixed_voltage_v: float
    control_dt_s: float
    episode_duration_s: float
    attitude_mode: bool
    drive_offset_hz: float


class StepOutput(NamedTuple):
    """What a step returns (fresh arrays, one row per episode)."""

    obs: np.ndarray  # (B, N_OBS) float32
    reward: np.ndarray  # (B,)
    terminated: np.ndarray  # (B,) bool
    truncated: np.ndarray  # (B,) bool
    done: np.ndarray  # (B,) bool
    info: np.ndarray  # (B, layout.N_INFO) the info's floats (layout.INFO)
    info_flags: np.ndarray  # (B, layout.N_INFO_FLAGS) bool (layout.INFO_FLAGS)


def new_step_output(n: int) -> StepOutput:
    """Fresh output arrays for a step of ``n`` rows."""
    return StepOutput(
        np.empty((n, N_OBS), dtype=np.float32),
        np.empty(n),
        np.empty(n, dtype=np.bool_),
        np.empty(n, dtype=np.bool_),
        np.empty(n, dtype=np.bool_),
        np.empty((n, N_INFO)),
        np.empty((n, N_INFO_FLAGS), dtype=np.bool_),
    )


@njit(cache=True, error_model="numpy")
def apply_actions(actions: np.ndarray, cmd: np.ndarray, task: TaskArrays, attitude_mode: bool) -> int:
    """Map a batch of actions (B, 3) to the simulator's commands ``cmd`` (B, N_CMD): the clipped
    actions into ``task.actions``, the throttle (%) into ``task.throttle_pct``. Returns -1, or
    the first row with a non-finite entry (then nothing is written)."""
    n = actions.shape[0]
    for b in range(n):
        for i in range(3):
            if not math.isfinite(actions[b, i]):
                return b
    clipped, throttle_out = task.actions, task.throttle_pct  # fields bound once (see the module note)
    for b in range(n):
        a0 = min(max(np.float64(actions[b, 0]), -1.0), 1.0)
        a1 = min(max(np.float64(actions[b, 1]), -1.0), 1.0)
        a2 = min(max(np.float64(actions[b, 2]), -1.0), 1.0)
        clipped[b, 0], clipped[b, 1], clipped[b, 2] = a0, a1, a2
        throttle = THROTTLE_CENTER_PCT + THROTTLE_HALF_RANGE_PCT * a2
        throttle_out[b] = throttle
        if attitude_mode:
            cmd[b, C_PITCH] = math.radians(PITCH_CENTER_DEG + PITCH_HALF_RANGE_DEG * a0)
            cmd[b, C_HEADING] = math.radians(HEADING_HALF_RANGE_DEG * a1)
            cmd[b, C_ELEV] = cmd[b, C_RUDDER] = cmd[b, C_MODE] = 0.0
        else:
            cmd[b, C_PITCH] = cmd[b, C_HEADING] = 0.0
            cmd[b, C_ELEV], cmd[b, C_RUDDER], cmd[b, C_MODE] = a0, a1, 1.0
        cmd[b, C_THROTTLE] = throttle
    return -1


@njit(cache=True, error_model="numpy")
def trim_actions(
    pitch_rad: np.ndarray,
    flap_hz: np.ndarray,
    voltage_v: np.ndarray,
    drive_gain: np.ndarray,
    drive_offset_hz: float,
    attitude_mode: bool,
    out: np.ndarray,
) -> None:
    """The actions (float32, clipped) that command each row's trim pitch and the throttle of
    its trim flap frequency at its voltage (the inverse of the action map)."""
    for j in range(pitch_rad.shape[0]):
        throttle = throttle_of_frequency(flap_hz[j], voltage_v[j], drive_offset_hz, drive_gain[j])
        a0 = (math.degrees(pitch_rad[j]) - PITCH_CENTER_DEG) / PITCH_HALF_RANGE_DEG if attitude_mode else 0.0
        a2 = (throttle - THROTTLE_CENTER_PCT) / THROTTLE_HALF_RANGE_PCT
        out[j, 0] = min(max(a0, -1.0), 1.0)
        out[j, 1] = 0.0
        out[j, 2] = min(max(a2, -1.0), 1.0)


@njit(cache=True, error_model="numpy")
def begin_episodes(rows: np.ndarray, prev: np.ndarray, task: TaskArrays) -> None:
    """Clear the episode bookkeeping of ``rows`` at their reset; row ``rows[j]`` starts from
    the action ``prev[j]`` (float32) and its throttle."""
    errors, n_steps, prev_action, throttle_pct = task.errors, task.n_steps, task.prev_action, task.throttle_pct
    terms, flags, piv, reward = task.terms, task.flags, task.piv, task.reward
    terminated, truncated = task.terminated, task.truncated
    for j in range(rows.shape[0]):
        b = rows[j]
        errors[b] = 0.0
        n_steps[b] = 0
        for i in range(3):
            prev_action[b, i] = prev[j, i]
        throttle_pct[b] = THROTTLE_CENTER_PCT + THROTTLE_HALF_RANGE_PCT * np.float64(prev[j, 2])
        terms[b] = 0.0
        flags[b] = False
        piv[b] = False
        terminated[b] = False
        truncated[b] = False
        reward[b] = 0.0


@njit(cache=True, error_model="numpy", inline="always")
def build_observation(
    link: np.ndarray,
    state: np.ndarray,
    set_point: np.ndarray,
    prev_action: np.ndarray,
    wind_speed_mps: np.ndarray,
    params: TaskParams,
    obs: np.ndarray,
    b: int,
) -> None:
    """Row ``b``'s observation into ``obs[b]``, the autopilot's view (see
    :data:`layout.OBSERVATION`), clipped to the space's bounds; non-finite entries become 0.
    Takes the batch arrays (not the bundles) and the row: no view or field per row."""
    for i in range(3):
        obs[b, O_ERROR + i] = link[b, K_X + i] - set_point[b, i]
        obs[b, O_VELOCITY + i] = link[b, K_VX + i]
        a = state[b, S_EST + i]
        obs[b, O_ATTITUDE + i] = (a + math.pi) % (2.0 * math.pi) - math.pi
        obs[b, O_GYRO + i] = state[b, S_GYRO + i]
        obs[b, O_PREV_ACTION + i] = prev_action[b, i]
    obs[b, O_AGE] = state[b, S_TIME] - link[b, K_T]
    obs[b, O_VOLTAGE] = state[b, S_VOLT] if params.battery_on else params.fixed_voltage_v
    obs[b, O_TUNNEL_SPEED] = wind_speed_mps[b]
    for i in range(N_OBS):
        v = obs[b, i]
        if not math.isfinite(v):
            v = 0.0
        obs[b, i] = min(max(v, OBS_LOW[i]), OBS_HIGH[i])


@njit(cache=True, error_model="numpy")
def observe(rows: np.ndarray, plant: PlantView, task: TaskArrays, params: TaskParams) -> None:
    """Observations of ``rows`` into ``task.obs``."""
    link, state, set_point, prev_action, wind, obs = (
        plant.link,
        plant.state,
        task.set_point,
        task.prev_action,
        task.wind_speed_mps,
        task.obs,
    )
    for r in rows:
        build_observation(link, state, set_point, prev_action, wind, params, obs, r)


@njit(cache=True, error_model="numpy", inline="always")
def in_envelope(roll_rad: float, pitch_rad: float) -> bool:
    """Whether an attitude (3-2-1 roll and pitch, pitch in [-90, 90] deg) lies in the flight
    envelope: |roll| <= 90 deg and the nose's pitch in (-30, 120) deg, judged on the rotation.

    Every rotation has two 3-2-1 triples: (roll, pitch, yaw) and (roll -+ 180, +-180 - pitch,
    yaw + 180). The envelope takes the one with |roll| <= 90 deg, in which a nose tipped back
    past vertical with the wings level reads as a pitch above 90 deg (not as a roll of 180 deg),
    and a vehicle on its back as a pitch beyond the limits."""
    if abs(roll_rad) > MAX_ROLL_RAD:  # the other triple: the pitch beyond +-90 deg
        pitch_rad = math.copysign(math.pi, pitch_rad) - pitch_rad
    return MIN_PITCH_RAD < pitch_rad < MAX_PITCH_RAD


@njit(cache=True, error_model="numpy")
def rms_below(errors: np.ndarray, threshold: float) -> bool:
    """Whether the rms over the window's rows is below ``threshold`` in every column (the
    causal form of the PIV-ready criterion, as :func:`delfly_gym.metrics.causal_piv_ready`)."""
    n = errors.shape[0]
    for axis in range(3):
        acc = 0.0
        for i in range(n):
            acc += errors[i, axis] * errors[i, axis]
        if not math.sqrt(acc / n) < threshold:
            return False
    return True


@njit(cache=True, error_model="numpy")
def task_step(plant: PlantView, task: TaskArrays, params: TaskParams) -> None:
    """Everything the task derives from one control period of every row: the true error into
    the PIV window, the reward and its terms, the termination flags, terminated and truncated,
    the observation (the previous one kept where the state is not finite); ``prev_action``
    becomes ``actions``."""
    summary, state, link = plant.summary, plant.state, plant.link
    set_point, actions, prev_action, wind, obs = (
        task.set_point,
        task.actions,
        task.prev_action,
        task.wind_speed_mps,
        task.obs,
    )
    errors, n_steps, terms, flags, reward = task.errors, task.n_steps, task.terms, task.flags, task.reward
    piv, terminated, truncated = task.piv, task.terminated, task.truncated
    box, weights = params.box_m, params.weights
    threshold, critical_v, battery_on = params.piv_threshold_m, params.critical_voltage_v, params.battery_on
    dt, duration = params.control_dt_s, params.episode_duration_s
    window = errors.shape[1]
    for b in range(summary.shape[0]):
        q = summary[b]
        n_steps[b] += 1
        n = n_steps[b]
        finite = q[Q_FINITE] == 1.0
        out_of_bounds = crashed = empty = False
        ex = ey = ez = 0.0
        if finite:
            ex = q[Q_X] - set_point[b, 0]
            ey = q[Q_X + 1] - set_point[b, 1]
            ez = q[Q_X + 2] - set_point[b, 2]
            out_of_bounds = abs(ex) > box[0] or abs(ey) > box[1] or abs(ez) > box[2]
            crashed = not in_envelope(q[Q_ROLL], q[Q_PITCH]) or (
                max(abs(q[Q_VX]), max(abs(q[Q_VX + 1]), abs(q[Q_VX + 2]))) > MAX_SPEED_MPS
            )
            empty = battery_on and state[b, S_VOLT] < critical_v
        row = (n - 1) % window
        errors[b, row, 0], errors[b, row, 1], errors[b, row, 2] = ex, ey, ez
        term = out_of_bounds or crashed or empty or not finite
        ready = finite and n >= window and rms_below(errors[b], threshold)
        d_thr = actions[b, 2] - np.float64(prev_action[b, 2])
        e2 = ex * ex + ey * ey + ez * ez
        t_piv = weights[T_PIV] * (1.0 if ready else 0.0)
        t_alive = weights[T_ALIVE]
        t_pos = -weights[T_POSITION] * min(e2 / POSITION_SCALE_M**2, 1.0)
        t_thr = -weights[T_THROTTLE] * min((d_thr / THROTTLE_STEP_SCALE) ** 2, 1.0)
        terms[b, T_PIV], terms[b, T_ALIVE], terms[b, T_POSITION], terms[b, T_THROTTLE] = t_piv, t_alive, t_pos, t_thr
        reward[b] = t_piv + t_alive + t_pos + t_thr
        for i in range(3):
            prev_action[b, i] = actions[b, i]
        if finite:
            build_observation(link, state, set_point, prev_action, wind, params, obs, b)
        flags[b, F_OUT_OF_BOUNDS], flags[b, F_CRASHED] = out_of_bounds, crashed
        flags[b, F_BATTERY_EMPTY], flags[b, F_NUMERICAL] = empty, not finite
        piv[b] = ready
        terminated[b] = term
        truncated[b] = (not term) and n * dt >= duration - 1e-9


@njit(cache=True, error_model="numpy")
def fill_info(
    rows: np.ndarray, plant: PlantView, task: TaskArrays, params: TaskParams, out: np.ndarray, out_flags: np.ndarray
) -> None:
    """The info of ``rows`` into row j of ``out`` (:data:`layout.INFO` columns) and
    ``out_flags`` (:data:`layout.INFO_FLAGS`)."""
    summary, state = plant.summary, plant.state
    set_point, throttle_pct, terms, piv, flags = task.set_point, task.throttle_pct, task.terms, task.piv, task.flags
    battery_on, fixed_v = params.battery_on, params.fixed_voltage_v
    for j in range(rows.shape[0]):
        b = rows[j]
        for i in range(3):
            out[j, I_POS_ERR + i] = summary[b, Q_X + i] - set_point[b, i]
            out[j, I_VEL + i] = summary[b, Q_VX + i]
            out[j, I_ATT_DEG + i] = summary[b, Q_ROLL + i] * (180.0 / math.pi)
        out[j, I_THROTTLE] = throttle_pct[b]
        out[j, I_FLAP_HZ] = state[b, S_FLAP_HZ]
        out[j, I_VOLT] = state[b, S_VOLT] if battery_on else fixed_v
        out[j, I_TIME] = state[b, S_TIME]
        for i in range(4):
            out[j, I_TERMS + i] = terms[b, i]
        out_flags[j, IB_PIV] = piv[b]
        for i in range(4):
            out_flags[j, IB_END + i] = flags[b, i]


@njit(cache=True, error_model="numpy")
def start_episodes(rows: np.ndarray, init: np.ndarray, plant: PlantView, task: TaskArrays, params: TaskParams) -> None:
    """The task's side of resetting ``rows`` in one call, from the array the simulator's
    ``reset_vehicles`` returned (``init``): each row's trim action (:func:`trim_actions`) into
    ``task.trim_action``, its episode bookkeeping (:func:`begin_episodes`), its first
    observation (:func:`observe`)."""
    prev = np.empty((rows.shape[0], 3), dtype=np.float32)
    trim_actions(
        init[:, INIT_PITCH],
        init[:, INIT_FLAP_HZ],
        init[:, INIT_VOLT],
        init[:, INIT_DRIVE_GAIN],
        params.drive_offset_hz,
        params.attitude_mode,
        prev,
    )
    trim_action = task.trim_action
    for j in range(rows.shape[0]):
        for i in range(3):
            trim_action[rows[j], i] = prev[j, i]
    begin_episodes(rows, prev, task)
    observe(rows, plant, task, params)


@njit(cache=True, error_model="numpy")
def finish_step(plant: PlantView, held: np.ndarray, task: TaskArrays, params: TaskParams, out: StepOutput) -> int:
    """The task's side of a step in one call: :func:`task_step`, the fresh start of the
    ``held`` rows (reset at the start of this step: they restart from their trim actions), then
    copies of the observations, rewards, terminations and truncations into ``out``, its
    ``done``, and the info of every row (:func:`fill_info`). Returns the number of rows done."""
    task_step(plant, task, params)
    if held.shape[0]:
        trim_action = task.trim_action
        held_actions = np.empty((held.shape[0], 3), dtype=np.float32)
        for j in range(held.shape[0]):
            for i in range(3):
                held_actions[j, i] = trim_action[held[j], i]
        begin_episodes(held, held_actions, task)
        observe(held, plant, task, params)
    obs, reward, terminated, truncated = task.obs, task.reward, task.terminated, task.truncated
    obs_out, reward_out, terminated_out, truncated_out, done_out = (
        out.obs,
        out.reward,
        out.terminated,
        out.truncated,
        out.done,
    )
    n_done = 0
    for b in range(obs.shape[0]):
        for i in range(obs.shape[1]):
            obs_out[b, i] = obs[b, i]
        reward_out[b] = reward[b]
        terminated_out[b] = terminated[b]
        truncated_out[b] = truncated[b]
        done_out[b] = terminated[b] or truncated[b]
        if done_out[b]:
            n_done += 1
    fill_info(np.arange(obs.shape[0]), plant, task, params, out.info, out.info_flags)
    return n_done
