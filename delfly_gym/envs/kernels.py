"""The task's compiled per-step maths, shared by the single env and the native vector env so
that both produce the same numbers: observations, the true position errors over the PIV
window, reward terms, terminations and truncations, for a batch of vehicles in one call."""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from ..plant.dynamics import Q_FINITE, Q_PITCH, Q_ROLL, Q_VX, Q_X, S_EST, S_FLAP_HZ, S_GYRO, S_TIME, S_VOLT
from ..plant.sensors import K_T, K_VX, K_X
from ..plant.simulator import INIT_DRIVE_GAIN, INIT_FLAP_HZ, INIT_PITCH, INIT_VOLT

N_OBS = 18
OBS_LOW = np.array(
    [-5, -5, -5, 0, -20, -20, -20, -math.pi, -math.pi, -math.pi, -50, -50, -50, 0, -1, -1, -1, 0], dtype=np.float32
)
OBS_HIGH = np.array([5, 5, 5, 30, 20, 20, 20, math.pi, math.pi, math.pi, 50, 50, 50, 5, 1, 1, 1, 6], dtype=np.float32)
POSITION_SCALE_M = 0.1
THROTTLE_STEP_SCALE = 0.1
# reward-term and flag columns
T_PIV, T_ALIVE, T_POSITION, T_THROTTLE = range(4)
F_OUT_OF_BOUNDS, F_CRASHED, F_BATTERY_EMPTY, F_NUMERICAL = range(4)
MAX_SPEED_MPS = 20.0
# the action map (see the env's action table)
PITCH_CENTER_DEG = 45.0
PITCH_HALF_RANGE_DEG = 45.0
HEADING_HALF_RANGE_DEG = 45.0
THROTTLE_CENTER_PCT = 50.0
THROTTLE_HALF_RANGE_PCT = 50.0
# info columns (fill_info): floats, then flags
(
    I_POS_ERR,
    I_VEL,
    I_ATT_DEG,
    I_THROTTLE,
    I_FLAP_HZ,
    I_VOLT,
    I_TIME,
    I_T_PIV,
    I_T_ALIVE,
    I_T_POSITION,
    I_T_THROTTLE,
) = (0, 3, 6, 9, 10, 11, 12, 13, 14, 15, 16)
N_INFO = 17
(IB_PIV, IB_OUT_OF_BOUNDS, IB_CRASHED, IB_BATTERY_EMPTY, IB_NUMERICAL) = range(5)
N_INFO_FLAGS = 5


@njit(cache=True, error_model="numpy")
def apply_actions(
    actions: np.ndarray, clipped: np.ndarray, throttle_pct: np.ndarray, cmd: np.ndarray, attitude_mode: bool
) -> int:
    """Map a batch of actions (B, 3) to the simulator's commands ``cmd`` (B, 6): the clipped
    actions into ``clipped``, the throttle (%) into ``throttle_pct``. Returns -1, or the first
    row with a non-finite entry (then nothing is written)."""
    n = actions.shape[0]
    for b in range(n):
        for i in range(3):
            if not math.isfinite(actions[b, i]):
                return b
    for b in range(n):
        a0 = min(max(np.float64(actions[b, 0]), -1.0), 1.0)
        a1 = min(max(np.float64(actions[b, 1]), -1.0), 1.0)
        a2 = min(max(np.float64(actions[b, 2]), -1.0), 1.0)
        clipped[b, 0], clipped[b, 1], clipped[b, 2] = a0, a1, a2
        throttle = THROTTLE_CENTER_PCT + THROTTLE_HALF_RANGE_PCT * a2
        throttle_pct[b] = throttle
        if attitude_mode:
            cmd[b, 0] = math.radians(PITCH_CENTER_DEG + PITCH_HALF_RANGE_DEG * a0)
            cmd[b, 1] = math.radians(HEADING_HALF_RANGE_DEG * a1)
            cmd[b, 3] = cmd[b, 4] = cmd[b, 5] = 0.0
        else:
            cmd[b, 0] = cmd[b, 1] = 0.0
            cmd[b, 3], cmd[b, 4], cmd[b, 5] = a0, a1, 1.0
        cmd[b, 2] = throttle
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
        throttle = (flap_hz[j] - drive_offset_hz) / (drive_gain[j] * voltage_v[j])
        a0 = (math.degrees(pitch_rad[j]) - PITCH_CENTER_DEG) / PITCH_HALF_RANGE_DEG if attitude_mode else 0.0
        a2 = (throttle - THROTTLE_CENTER_PCT) / THROTTLE_HALF_RANGE_PCT
        out[j, 0] = min(max(a0, -1.0), 1.0)
        out[j, 1] = 0.0
        out[j, 2] = min(max(a2, -1.0), 1.0)


@njit(cache=True, error_model="numpy")
def begin_episodes(
    rows: np.ndarray,
    prev: np.ndarray,
    errors: np.ndarray,
    n_steps: np.ndarray,
    prev_action: np.ndarray,
    throttle_pct: np.ndarray,
    terms: np.ndarray,
    flags: np.ndarray,
    piv: np.ndarray,
    terminated: np.ndarray,
    truncated: np.ndarray,
    reward: np.ndarray,
) -> None:
    """Clear the episode bookkeeping of ``rows`` at their reset; row ``rows[j]`` starts from
    the action ``prev[j]`` (float32) and its throttle."""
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


@njit(cache=True, error_model="numpy")
def fill_info(
    summary: np.ndarray,
    state: np.ndarray,
    set_point: np.ndarray,
    throttle_pct: np.ndarray,
    terms: np.ndarray,
    flags: np.ndarray,
    piv: np.ndarray,
    battery_on: bool,
    fixed_voltage_v: float,
    rows: np.ndarray,
    out: np.ndarray,
    out_flags: np.ndarray,
) -> None:
    """The info of ``rows`` into row j of ``out`` (N_INFO floats, I_* columns) and ``out_flags``
    (N_INFO_FLAGS, IB_* columns)."""
    for j in range(rows.shape[0]):
        b = rows[j]
        for i in range(3):
            out[j, I_POS_ERR + i] = summary[b, Q_X + i] - set_point[b, i]
            out[j, I_VEL + i] = summary[b, Q_VX + i]
            out[j, I_ATT_DEG + i] = summary[b, Q_ROLL + i] * (180.0 / math.pi)
        out[j, I_THROTTLE] = throttle_pct[b]
        out[j, I_FLAP_HZ] = state[b, S_FLAP_HZ]
        out[j, I_VOLT] = state[b, S_VOLT] if battery_on else fixed_voltage_v
        out[j, I_TIME] = state[b, S_TIME]
        for i in range(4):
            out[j, I_T_PIV + i] = terms[b, i]
        out_flags[j, IB_PIV] = piv[b]
        for i in range(4):
            out_flags[j, IB_OUT_OF_BOUNDS + i] = flags[b, i]


@njit(cache=True, error_model="numpy")
def build_observation(
    link: np.ndarray,
    state: np.ndarray,
    set_point: np.ndarray,
    prev_action: np.ndarray,
    voltage_v: float,
    wind_speed_mps: float,
    out: np.ndarray,
) -> None:
    """The autopilot's view of one vehicle (see the env's observation table), clipped to the
    space's bounds; non-finite entries become 0."""
    for i in range(3):
        out[i] = link[K_X + i] - set_point[i]
        out[4 + i] = link[K_VX + i]
        a = state[S_EST + i]
        out[7 + i] = (a + math.pi) % (2.0 * math.pi) - math.pi
        out[10 + i] = state[S_GYRO + i]
        out[14 + i] = prev_action[i]
    out[3] = state[S_TIME] - link[K_T]
    out[13] = voltage_v
    out[17] = wind_speed_mps
    for i in range(N_OBS):
        v = out[i]
        if not math.isfinite(v):
            v = 0.0
        out[i] = min(max(v, OBS_LOW[i]), OBS_HIGH[i])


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
def observe(
    link: np.ndarray,
    state: np.ndarray,
    set_point: np.ndarray,
    prev_action: np.ndarray,
    battery_on: bool,
    fixed_voltage_v: float,
    wind_speed_mps: float,
    rows: np.ndarray,
    obs: np.ndarray,
) -> None:
    """Observations of the given rows of the batch into ``obs``."""
    for r in rows:
        volt = state[r, S_VOLT] if battery_on else fixed_voltage_v
        build_observation(link[r], state[r], set_point[r], prev_action[r], volt, wind_speed_mps, obs[r])


@njit(cache=True, error_model="numpy")
def task_step(
    summary: np.ndarray,
    state: np.ndarray,
    link: np.ndarray,
    actions: np.ndarray,
    prev_action: np.ndarray,
    set_point: np.ndarray,
    errors: np.ndarray,
    n_steps: np.ndarray,
    box: np.ndarray,
    weights: np.ndarray,
    scalars: np.ndarray,
    obs: np.ndarray,
    reward: np.ndarray,
    terms: np.ndarray,
    flags: np.ndarray,
    piv: np.ndarray,
    terminated: np.ndarray,
    truncated: np.ndarray,
) -> None:
    """Everything the task derives from one control period of every vehicle.

    ``actions`` (B, 3) are the clipped actions just applied; ``errors`` (B, W, 3) the ring of
    the last W true position errors; ``n_steps`` (B,) the steps of each episode so far (counted
    here); ``scalars`` = (piv threshold m, critical voltage V, battery on, fixed voltage V,
    tunnel speed m/s, control dt s, episode duration s). Fills ``obs`` (B, 18) (keeping the
    previous observation where the state is not finite), ``reward``, ``terms`` (B, 4: piv,
    alive, position, throttle), ``flags`` (B, 4: out of bounds, crashed, battery empty,
    numerical error), ``piv``, ``terminated``, ``truncated``; ``prev_action`` becomes ``actions``.
    """
    threshold, critical_v, battery_on, fixed_v, wind, dt, duration = (
        scalars[0],
        scalars[1],
        scalars[2] != 0.0,
        scalars[3],
        scalars[4],
        scalars[5],
        scalars[6],
    )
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
            pitch = q[Q_PITCH]
            crashed = (
                abs(q[Q_ROLL]) > math.pi / 2
                or not (-math.pi / 6 < pitch < 2 * math.pi / 3)
                or max(abs(q[Q_VX]), max(abs(q[Q_VX + 1]), abs(q[Q_VX + 2]))) > MAX_SPEED_MPS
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
            volt = state[b, S_VOLT] if battery_on else fixed_v
            build_observation(link[b], state[b], set_point[b], prev_action[b], volt, wind, obs[b])
        flags[b, F_OUT_OF_BOUNDS], flags[b, F_CRASHED] = out_of_bounds, crashed
        flags[b, F_BATTERY_EMPTY], flags[b, F_NUMERICAL] = empty, not finite
        piv[b] = ready
        terminated[b] = term
        truncated[b] = (not term) and n * dt >= duration - 1e-9


@njit(cache=True, error_model="numpy")
def start_episodes(
    rows: np.ndarray,
    init: np.ndarray,
    drive_offset_hz: float,
    attitude_mode: bool,
    trim_action_out: np.ndarray,
    needs_reset: np.ndarray,
    state: np.ndarray,
    link: np.ndarray,
    set_point: np.ndarray,
    scalars: np.ndarray,
    obs: np.ndarray,
    errors: np.ndarray,
    n_steps: np.ndarray,
    prev_action: np.ndarray,
    throttle_pct: np.ndarray,
    terms: np.ndarray,
    flags: np.ndarray,
    piv: np.ndarray,
    terminated: np.ndarray,
    truncated: np.ndarray,
    reward: np.ndarray,
) -> None:
    """The task's side of resetting ``rows`` in one call, from the array the simulator's
    ``reset_vehicles`` returned (``init``): each row's trim action (:func:`trim_actions`) into
    ``trim_action_out``, its episode bookkeeping (:func:`begin_episodes`), its first
    observation (:func:`observe`); ``needs_reset`` cleared."""
    prev = np.empty((rows.shape[0], 3), dtype=np.float32)
    trim_actions(
        init[:, INIT_PITCH],
        init[:, INIT_FLAP_HZ],
        init[:, INIT_VOLT],
        init[:, INIT_DRIVE_GAIN],
        drive_offset_hz,
        attitude_mode,
        prev,
    )
    for j in range(rows.shape[0]):
        for i in range(3):
            trim_action_out[rows[j], i] = prev[j, i]
        needs_reset[rows[j]] = False
    begin_episodes(
        rows, prev, errors, n_steps, prev_action, throttle_pct, terms, flags, piv, terminated, truncated, reward
    )
    observe(link, state, set_point, prev_action, scalars[2] != 0.0, scalars[3], scalars[4], rows, obs)


@njit(cache=True, error_model="numpy")
def finish_vector_step(
    summary: np.ndarray,
    state: np.ndarray,
    link: np.ndarray,
    throttle_in: np.ndarray,
    held: np.ndarray,
    trim_action: np.ndarray,
    actions: np.ndarray,
    prev_action: np.ndarray,
    set_point: np.ndarray,
    errors: np.ndarray,
    n_steps: np.ndarray,
    box: np.ndarray,
    weights: np.ndarray,
    scalars: np.ndarray,
    obs: np.ndarray,
    reward: np.ndarray,
    terms: np.ndarray,
    flags: np.ndarray,
    piv: np.ndarray,
    terminated: np.ndarray,
    truncated: np.ndarray,
    throttle_pct: np.ndarray,
    obs_out: np.ndarray,
    reward_out: np.ndarray,
    terminated_out: np.ndarray,
    truncated_out: np.ndarray,
    done_out: np.ndarray,
    info_out: np.ndarray,
    info_flags_out: np.ndarray,
) -> int:
    """The task's side of a vector-env step in one call: the throttle flown, :func:`task_step`,
    the fresh start of the ``held`` rows (sub-envs reset at the start of this step, from their
    trim actions, rows of ``trim_action``), then copies of the observations, rewards, terminations and
    truncations into the ``*_out`` arrays, ``done_out``, and the info of every row
    (:func:`fill_info`). Returns the number of rows done."""
    for b in range(throttle_pct.shape[0]):
        throttle_pct[b] = throttle_in[b]
    task_step(
        summary,
        state,
        link,
        actions,
        prev_action,
        set_point,
        errors,
        n_steps,
        box,
        weights,
        scalars,
        obs,
        reward,
        terms,
        flags,
        piv,
        terminated,
        truncated,
    )
    if held.shape[0]:
        held_actions = np.empty((held.shape[0], 3), dtype=np.float32)
        for j in range(held.shape[0]):
            for i in range(3):
                held_actions[j, i] = trim_action[held[j], i]
        begin_episodes(
            held,
            held_actions,
            errors,
            n_steps,
            prev_action,
            throttle_pct,
            terms,
            flags,
            piv,
            terminated,
            truncated,
            reward,
        )
        observe(link, state, set_point, prev_action, scalars[2] != 0.0, scalars[3], scalars[4], held, obs)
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
    rows = np.arange(obs.shape[0])
    fill_info(
        summary,
        state,
        set_point,
        throttle_pct,
        terms,
        flags,
        piv,
        scalars[2] != 0.0,
        scalars[3],
        rows,
        info_out,
        info_flags_out,
    )
    return n_done


class TaskBatch:
    """The task's per-vehicle arrays for a batch of ``n`` episodes (one row each).

    Args:
        n: rows.
        window: samples in the PIV window.
        box_m: safety-box half-widths (3,).
        weights: reward weights in the order piv, alive, position, throttle.
        scalars: see :func:`task_step`.
    """

    def __init__(self, n: int, window: int, box_m: np.ndarray, weights: np.ndarray, scalars: np.ndarray) -> None:
        self.n = n
        self.box = np.asarray(box_m, dtype=np.float64).copy()
        self.weights = np.asarray(weights, dtype=np.float64).copy()
        self.scalars = np.asarray(scalars, dtype=np.float64).copy()
        self.set_point = np.zeros((n, 3))
        self.prev_action = np.zeros((n, 3), dtype=np.float32)
        self.actions = np.zeros((n, 3))
        self.errors = np.zeros((n, window, 3))
        self.n_steps = np.zeros(n, dtype=np.int64)
        self.obs = np.zeros((n, N_OBS), dtype=np.float32)
        self.reward = np.zeros(n)
        self.terms = np.zeros((n, 4))
        self.flags = np.zeros((n, 4), dtype=np.bool_)
        self.piv = np.zeros(n, dtype=np.bool_)
        self.terminated = np.zeros(n, dtype=np.bool_)
        self.truncated = np.zeros(n, dtype=np.bool_)
        self.throttle_pct = np.zeros(n)
        self._step_arrays = (
            self.actions,
            self.prev_action,
            self.set_point,
            self.errors,
            self.n_steps,
            self.box,
            self.weights,
            self.scalars,
            self.obs,
            self.reward,
            self.terms,
            self.flags,
            self.piv,
            self.terminated,
            self.truncated,
        )

    def begin_episodes(self, rows: np.ndarray, prev_action: np.ndarray) -> None:
        """Clear the episode bookkeeping of ``rows`` (int64) at their reset: row ``rows[j]``
        starts from action ``prev_action[j]`` (its trim action) and that action's throttle."""
        begin_episodes(
            rows,
            prev_action,
            self.errors,
            self.n_steps,
            self.prev_action,
            self.throttle_pct,
            self.terms,
            self.flags,
            self.piv,
            self.terminated,
            self.truncated,
            self.reward,
        )

    def step_arrays(self) -> tuple[np.ndarray, ...]:
        """The arrays :func:`task_step` takes after the simulator's, in its order."""
        return self._step_arrays

    def step(self, summary: np.ndarray, state: np.ndarray, link: np.ndarray) -> None:
        """Derive everything from the control period just simulated (see :func:`task_step`)."""
        task_step(summary, state, link, *self._step_arrays)

    def observe(self, state: np.ndarray, link: np.ndarray, rows: np.ndarray) -> None:
        """Recompute the observations of ``rows`` (after a reset or a set-point move)."""
        s = self.scalars
        observe(link, state, self.set_point, self.prev_action, s[2] != 0.0, s[3], s[4], rows, self.obs)
