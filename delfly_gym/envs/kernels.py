"""The task's compiled per-step maths, shared by the single env and the native vector env so
that both produce the same numbers: observations, the true position errors over the PIV
window, reward terms, terminations and truncations, for a batch of vehicles in one call."""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from ..plant.dynamics import Q_FINITE, Q_PITCH, Q_ROLL, Q_VX, Q_X, S_EST, S_GYRO, S_TIME, S_VOLT
from ..plant.sensors import K_T, K_VX, K_X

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


@njit(cache=True)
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


@njit(cache=True)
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


@njit(cache=True)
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


@njit(cache=True)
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

    def begin_episode(self, row: int, prev_action: np.ndarray, throttle_pct: float) -> None:
        """Clear one row's episode bookkeeping at its reset."""
        self.errors[row] = 0.0
        self.n_steps[row] = 0
        self.prev_action[row] = prev_action
        self.throttle_pct[row] = throttle_pct
        self.terms[row] = 0.0
        self.flags[row] = False
        self.piv[row] = False
        self.terminated[row] = False
        self.truncated[row] = False
        self.reward[row] = 0.0

    def step(self, summary: np.ndarray, state: np.ndarray, link: np.ndarray) -> None:
        """Derive everything from the control period just simulated (see :func:`task_step`)."""
        task_step(summary, state, link, *self._step_arrays)

    def observe(self, state: np.ndarray, link: np.ndarray, rows: np.ndarray) -> None:
        """Recompute the observations of ``rows`` (after a reset or a set-point move)."""
        s = self.scalars
        observe(link, state, self.set_point, self.prev_action, s[2] != 0.0, s[3], s[4], rows, self.obs)
