"""Flying: one episode of a single env (:func:`fly_episode`, with set-point schedules for the
step-response test) or a batch of seeded episodes as the rows of one native vector env
(:func:`fly_batch`), each recorded as a :class:`~delfly_gym.evaluation.FlightRecord`.

Row ``i`` of :func:`fly_batch` reset with seed ``s`` gives the same record, bit for bit, as
:func:`fly_episode` on the single env reset with seed ``s``: the vector env flies each row as
the single env flies it, and the controllers predict each row of a batch as they predict one
observation (the cascade exactly; an SB3 network up to the last bits of a batched matrix
product, see :func:`fly_batch`).
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from typing import Any, Protocol

import gymnasium as gym
import numpy as np

from .records import FlightRecord

DEFAULT_SETTLE_S = 30.0
"""Unscored lead-in of an evaluation episode (s): the semi-adaptation and the approach to the set-point."""

TERMINATION_FLAGS = ("numerical_error", "crashed", "out_of_bounds", "battery_empty")
"""The info flags that end an episode early, in the order :attr:`FlightRecord.end_reason` names them."""


class Controller(Protocol):
    """What the evaluation flies: ``reset()`` and SB3's ``predict`` on one observation
    ``(18,)`` or a batch ``(n, 18)`` (one state per row, reset per row by ``episode_start``)."""

    def reset(self) -> None: ...

    def predict(
        self,
        observation: np.ndarray,
        state: Any = None,
        episode_start: np.ndarray | None = None,
        deterministic: bool = True,
    ) -> tuple[np.ndarray, Any]: ...


ControllerFactory = Callable[[Any], Controller]
"""``env -> controller``: a single env, or the :class:`BatchEnvView` of a vector env."""


class BatchEnvView:
    """A vector env as a controller factory sees it: everything of the vector env (its
    ``unwrapped`` is the vector env: ``config``, ``command_to_action``, ``action_mode``, ...),
    except that ``observation_space`` and ``action_space`` are one row's, as a controller
    predicting row by row sees them (so that e.g. ``agents.load_policy``'s check of the model's
    observation shape against the env's holds).

    Args:
        venv: the vector env (``single_observation_space`` / ``single_action_space``).
    """

    def __init__(self, venv: gym.vector.VectorEnv) -> None:
        self._venv = venv

    @property
    def unwrapped(self) -> gym.vector.VectorEnv:
        """The vector env itself."""
        return self._venv.unwrapped

    @property
    def observation_space(self) -> gym.Space:
        """One row's observation space."""
        return self._venv.single_observation_space

    @property
    def action_space(self) -> gym.Space:
        """One row's action space."""
        return self._venv.single_action_space

    def __getattr__(self, name: str) -> Any:
        if name.startswith("__") or name == "_venv":  # not set yet (copy, unpickling)
            raise AttributeError(name)
        return getattr(self._venv, name)


def _end_reason(flags: Callable[[str], Any]) -> str:
    """The first termination flag set (``flags(key)`` reads one), else ``"terminated"``."""
    return next((k for k in TERMINATION_FLAGS if flags(k)), "terminated")


def fly_episode(
    env: gym.Env,
    controller: Controller,
    seed: int,
    settle_s: float = DEFAULT_SETTLE_S,
    set_point_schedule: Sequence[tuple[float, Sequence[float]]] = (),
    reset_options: dict[str, Any] | None = None,
) -> FlightRecord:
    """Fly one episode of a single ``env`` with ``controller`` until it terminates or truncates.

    Args:
        env: a ``DelFly-PositionHold-v0`` env, wrapped or not.
        controller: flown on one observation at a time; ``reset()`` before the episode.
        seed: the reset seed.
        settle_s: leading time excluded from the score (s).
        set_point_schedule: ``(time_s, (x, y, z))`` pairs; from each time on the set-point is
            that position (tunnel frame, m), as in the paper's step-response test.
        reset_options: the env's reset options (``set_point_m``, ``exact_trim``).
    """
    base = env.unwrapped
    obs, info = env.reset(seed=seed, options=reset_options)
    controller.reset()
    dt = float(base.config.control_dt_s)
    schedule = sorted((float(t), np.asarray(p, dtype=np.float64)) for t, p in set_point_schedule)
    rows: dict[str, list] = {k: [] for k in ("t", "e", "sp", "att", "cmd", "v", "f")}
    episode_start = np.ones(1, dtype=bool)
    state = None
    terminated = truncated = False
    step = 0
    while not (terminated or truncated):
        while schedule and schedule[0][0] <= step * dt + 1e-9:
            obs = base.move_set_point(schedule.pop(0)[1])  # seen by the controller at once
        action, state = controller.predict(obs, state=state, episode_start=episode_start, deterministic=True)
        episode_start = np.zeros(1, dtype=bool)
        command = base.action_to_command(action)
        obs, _, terminated, truncated, info = env.step(action)
        step += 1
        rows["t"].append(info["sim_time_s"])
        rows["e"].append(info["position_error_m"])
        rows["sp"].append(base.set_point_m.copy())
        rows["att"].append(info["attitude_deg"])
        rows["cmd"].append(list(command.values()))
        rows["v"].append(info["battery_voltage_v"])
        rows["f"].append(info["flap_frequency_hz"])
    return FlightRecord(
        wind_speed_mps=float(base.config.wind_speed_mps),
        seed=int(seed),
        dt_s=dt,
        settle_steps=min(int(round(settle_s / dt)), step),
        time_s=np.asarray(rows["t"]),
        error_m=np.asarray(rows["e"], dtype=np.float64).reshape(-1, 3),
        set_point_m=np.asarray(rows["sp"], dtype=np.float64).reshape(-1, 3),
        attitude_deg=np.asarray(rows["att"], dtype=np.float64).reshape(-1, 3),
        command=np.asarray(rows["cmd"], dtype=np.float64).reshape(-1, 3),
        battery_voltage_v=np.asarray(rows["v"]),
        flap_frequency_hz=np.asarray(rows["f"]),
        terminated=bool(terminated),
        end_reason=_end_reason(info.get) if terminated else "",
    )


def commands_of(env: Any, actions: np.ndarray) -> np.ndarray:
    """``(..., 3)`` the physical commands of actions ``(..., 3)``, as the env's
    ``action_to_command`` gives them one at a time, in one vectorised affine map.

    The map ``offset + scale * clip(a, -1, 1)`` is read off ``action_to_command`` at 0 and 1 and
    checked to reproduce it exactly at a few actions; where it does not (an env whose
    conversion is not affine, or not exactly so in floating point), every action goes through
    ``action_to_command``.
    """
    base = getattr(env, "unwrapped", env)
    a = np.asarray(actions, dtype=np.float64)
    flat = a.reshape(-1, 3)

    def one(x: np.ndarray) -> np.ndarray:
        return np.array(list(base.action_to_command(x).values()), dtype=np.float64)

    offset = one(np.zeros(3))
    scale = one(np.ones(3)) - offset
    probe = np.array([[-1.0, 1.0, -1.0], [0.3, -0.7, 0.123456789], [2.0, -3.0, 0.5]])
    if all(np.array_equal(offset + scale * np.clip(p, -1.0, 1.0), one(p)) for p in probe):
        out = offset + scale * np.clip(flat, -1.0, 1.0)
    else:
        out = np.array([one(x) for x in flat]).reshape(-1, 3)
    return out.reshape(a.shape)


def fly_batch(
    venv: gym.vector.VectorEnv,
    controller: Controller,
    seeds: Sequence[int],
    settle_s: float = DEFAULT_SETTLE_S,
    reset_options: dict[str, Any] | None = None,
    on_steps: Callable[[int], None] | None = None,
    tracking_outage: tuple[float, float] | None = None,
) -> list[FlightRecord]:
    """Fly one seeded episode per row of a vector env at once, with one controller predicting
    on the batch, and record each row until its episode ends (terminated or truncated).

    A row that has ended is no longer recorded (with ``"NextStep"`` auto-reset it starts over
    on the next step; with ``"SameStep"`` its last step is read from ``info["final_info"]``);
    the batch stops when every row has ended. The set-point of each row is fixed: the origin,
    or ``reset_options["set_point_m"]`` ((3,) or one row per env).

    An SB3 policy's network on a batch may round the last bits differently from one row at a
    time (the matrix products are blocked differently), so its trajectories can drift from
    :func:`fly_episode`'s by rounding; the cascade's are identical.

    Args:
        venv: the native ``DelFly-PositionHold-v0`` vector env (``num_envs == len(seeds)``).
        controller: flown on ``(num_envs, 18)`` batches; ``reset()`` before the episodes.
        seeds: one reset seed per row.
        settle_s: leading time of each episode excluded from the score (s).
        reset_options: the vector env's reset options.
        on_steps: called with the number of vector steps flown since its last call (for a
            progress bar), about once per simulated second.
        tracking_outage: ``(start_s, duration_s)``: every row's tracking link goes silent for
            ``duration_s`` from the first control step at or after ``start_s`` of flight
            (``start_tracking_outage`` of the vector env); None: no injected outage.

    Raises:
        ValueError: as many seeds as rows are not given.
    """
    n = int(venv.num_envs)
    if len(seeds) != n:
        raise ValueError(f"fly_batch needs one seed per row: {n} rows, got {len(seeds)} seeds")
    base = venv.unwrapped
    dt = float(base.config.control_dt_s)
    obs, info = venv.reset(seed=[int(s) for s in seeds], options=reset_options)
    controller.reset()
    sp = (reset_options or {}).get("set_point_m")
    set_point = np.broadcast_to(np.zeros(3) if sp is None else np.asarray(sp, dtype=np.float64), (n, 3))
    keys = ("sim_time_s", "position_error_m", "attitude_deg", "battery_voltage_v", "flap_frequency_hz")
    series: dict[str, list[np.ndarray]] = {k: [] for k in (*keys, "action")}
    steps = np.zeros(n, dtype=np.int64)  # steps each row has flown, fixed once it ended
    terminated = np.zeros(n, dtype=bool)
    reasons = [""] * n
    active = np.ones(n, dtype=bool)
    episode_start = np.ones(n, dtype=bool)
    no_start = np.zeros(n, dtype=bool)
    state = None
    step = reported = 0
    report_every = max(1, int(round(1.0 / dt)))
    outage_step = None if tracking_outage is None else int(math.ceil(tracking_outage[0] / dt - 1e-9))
    while active.any():
        if step == outage_step:
            base.start_tracking_outage(float(tracking_outage[1]))
        action, state = controller.predict(obs, state=state, episode_start=episode_start, deterministic=True)
        episode_start = no_start
        obs, _, term, trunc, info = venv.step(action)
        step += 1
        done = (np.asarray(term) | np.asarray(trunc)) & active
        ended = np.flatnonzero(done)
        final = info.get("final_info") if len(ended) else None
        for k in keys:
            v = np.array(info[k], dtype=np.float64)
            if final is not None:
                v[ended] = final[k][ended]
            series[k].append(v)
        series["action"].append(np.array(action, dtype=np.float64))
        for i in ended.tolist():
            steps[i] = step
            if term[i]:
                terminated[i] = True
                src = final if final is not None else info
                reasons[i] = _end_reason(lambda k, i=i, src=src: bool(src[k][i]))
        active &= ~done
        if on_steps is not None and step - reported >= report_every:
            on_steps(step - reported)
            reported = step
    if on_steps is not None and step > reported:
        on_steps(step - reported)
    stacked = {k: np.stack(v) for k, v in series.items()}  # (T, n, ...)
    commands = commands_of(base, stacked.pop("action"))
    records = []
    for i in range(n):
        t = int(steps[i])

        def col(a: np.ndarray, i: int = i, t: int = t) -> np.ndarray:
            return np.ascontiguousarray(a[:t, i])

        records.append(
            FlightRecord(
                wind_speed_mps=float(base.config.wind_speed_mps),
                seed=int(seeds[i]),
                dt_s=dt,
                settle_steps=min(int(round(settle_s / dt)), t),
                time_s=col(stacked["sim_time_s"]),
                error_m=col(stacked["position_error_m"]),
                set_point_m=np.repeat(set_point[i][None, :], t, axis=0),
                attitude_deg=col(stacked["attitude_deg"]),
                command=col(commands),
                battery_voltage_v=col(stacked["battery_voltage_v"]),
                flap_frequency_hz=col(stacked["flap_frequency_hz"]),
                terminated=bool(terminated[i]),
                end_reason=reasons[i],
            )
        )
    return records
