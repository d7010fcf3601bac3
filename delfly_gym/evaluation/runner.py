"""The evaluation itself: :func:`evaluate` flies ``episodes`` seeded episodes per tunnel speed,
all of a speed at once as the rows of one native vector env, and scores them."""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from typing import Any

import gymnasium as gym

from .. import ENV_ID
from ..parallel import run_jobs
from .paper import PAPER_SPEEDS_MPS
from .records import Evaluation, FlightRecord, SpeedResult
from .rollout import DEFAULT_SETTLE_S, BatchEnvView, ControllerFactory, fly_batch

DEFAULT_DURATION_S = 120.0
"""Scored length of an evaluation episode (s), after :data:`DEFAULT_SETTLE_S`."""
EVALUATION_SEED = 1_000_000
"""First evaluation seed: far from the small seeds that training and tuning runs use."""


def make_batch_env(env_id: str, num_envs: int, env_kwargs: dict[str, Any]) -> gym.vector.VectorEnv:
    """The native vector env of ``env_id`` with ``num_envs`` rows (``"NextStep"`` auto-reset)."""
    return gym.make_vec(env_id, num_envs=num_envs, vectorization_mode="vector_entry_point", **env_kwargs)


def fly_speed(
    controller_factory: ControllerFactory,
    env_kwargs: dict[str, Any],
    seeds: Sequence[int],
    settle_s: float = DEFAULT_SETTLE_S,
    env_id: str = ENV_ID,
    on_steps: Callable[[int], None] | None = None,
    tracking_outage: tuple[float, float] | None = None,
) -> list[FlightRecord]:
    """Fly one episode per seed as the rows of one native vector env made with ``env_kwargs``
    (:func:`make_batch_env`), with one controller ``controller_factory(BatchEnvView(venv))``
    predicting on the batch; see :func:`~delfly_gym.evaluation.fly_batch`."""
    venv = make_batch_env(env_id, len(seeds), env_kwargs)
    try:
        controller = controller_factory(BatchEnvView(venv))
        return fly_batch(venv, controller, seeds, settle_s=settle_s, on_steps=on_steps, tracking_outage=tracking_outage)
    finally:
        venv.close()


def _speed_job(args: tuple) -> list[FlightRecord]:
    """:func:`fly_speed` of one job's arguments (a worker process's entry)."""
    factory, env_id, env_kwargs, seeds, settle_s, outage = args
    return fly_speed(factory, env_kwargs, seeds, settle_s=settle_s, env_id=env_id, tracking_outage=outage)


def evaluate(
    controller_factory: ControllerFactory,
    wind_speeds_mps: Sequence[float] = PAPER_SPEEDS_MPS,
    episodes: int = 10,
    seed: int = EVALUATION_SEED,
    settle_s: float = DEFAULT_SETTLE_S,
    duration_s: float = DEFAULT_DURATION_S,
    env_kwargs: dict[str, Any] | None = None,
    name: str = "controller",
    workers: int = 1,
    keep_records: int = 1,
    progress: bool = True,
    env_id: str = ENV_ID,
    tracking_outage_s: float | None = None,
) -> Evaluation:
    """Fly ``episodes`` seeded episodes per tunnel speed and score them.

    Each episode: reset with seed ``seed + i`` (the same seeds at every tunnel speed and for
    every controller: common random numbers), fly ``settle_s``, then score the next
    ``duration_s`` with :func:`delfly_gym.metrics.score_flight` on the *true* position error. A
    terminated episode counts as a crash and is scored on what it flew. The episodes of a speed
    fly at once, as the rows of one native vector env (:func:`fly_speed`); each gives the same
    record as :func:`~delfly_gym.evaluation.fly_episode` on the single env with its seed.

    Args:
        controller_factory: ``env -> controller``, called once per speed with the
            :class:`~delfly_gym.evaluation.BatchEnvView` of that speed's vector env (its
            ``unwrapped`` is the vector env, which has the single env's ``config``,
            ``command_to_action``, ``action_mode``); the controller predicts on batches
            ``(episodes, 18)``. Must be picklable when ``workers > 1`` (a class such as
            ``CascadeController`` or a ``functools.partial``).
        wind_speeds_mps: tunnel speeds.
        episodes: episodes per speed, seeds ``seed .. seed + episodes - 1``.
        settle_s, duration_s: unscored lead-in and scored length of each episode (s).
        env_kwargs: further env arguments (disturbances, ``domain_randomization``, ...).
        name: the controller's name in reports.
        workers: processes to fly the speeds in (1: all in this process, one after the other;
            more: the speeds split over up to that many spawned processes, which pays only
            where flying a speed takes much longer than starting a process, e.g. many episodes
            or long ones on several cores).
        keep_records: full time series kept per speed (the first episodes), for plots.
        progress: show a progress bar (over the vector steps in this process; over the
            episodes with ``workers > 1``).
        env_id: a registered env with a native vector entry point.
        tracking_outage_s: silence every episode's tracking link for this long from the middle
            of its scored window (``settle_s + duration_s / 2``), a robustness check: the share
            of episodes that stay in the test section is one less the crash share. None: no
            injected outage (the link's own rare random outages happen either way).

    Raises:
        ValueError: an argument out of range.
    """
    if episodes < 1:
        raise ValueError(f"episodes must be >= 1, got {episodes}")
    if not wind_speeds_mps:
        raise ValueError("wind_speeds_mps must name at least one speed")
    if not (settle_s >= 0.0 and duration_s > 0.0):
        raise ValueError(f"settle_s must be >= 0 and duration_s > 0, got {settle_s}, {duration_s}")
    if workers < 1:
        raise ValueError(f"workers must be >= 1, got {workers}")
    outage = None
    if tracking_outage_s is not None:
        if not (math.isfinite(tracking_outage_s) and tracking_outage_s > 0.0):
            raise ValueError(f"tracking_outage_s must be a finite number > 0 or None, got {tracking_outage_s!r}")
        outage = (settle_s + 0.5 * duration_s, float(tracking_outage_s))
    kwargs = dict(env_kwargs or {})
    for reserved in ("wind_speed_mps", "episode_duration_s"):
        if reserved in kwargs:
            raise ValueError(f"env_kwargs must not set {reserved!r}; evaluate() sets it")
    seeds = [seed + i for i in range(episodes)]
    speed_kwargs = [
        {**kwargs, "wind_speed_mps": float(v), "episode_duration_s": settle_s + duration_s} for v in wind_speeds_mps
    ]
    desc = f"evaluating {name}"
    if workers > 1 and len(wind_speeds_mps) > 1:
        jobs = [(controller_factory, env_id, kw, seeds, settle_s, outage) for kw in speed_kwargs]
        per_speed: list[list[FlightRecord]] = run_jobs(
            _speed_job,
            jobs,
            min(workers, len(jobs)),
            desc=desc,
            unit="episode",
            progress=progress,
            sizes=[episodes] * len(jobs),
        )
    else:
        per_speed = _fly_speeds_here(controller_factory, env_id, speed_kwargs, seeds, settle_s, desc, progress, outage)
    speeds = [
        SpeedResult.from_records(v, recs, keep_records) for v, recs in zip(wind_speeds_mps, per_speed, strict=True)
    ]
    settings = {
        "env_id": env_id,
        "episodes": episodes,
        "seed": seed,
        "settle_s": settle_s,
        "duration_s": duration_s,
        "tracking_outage_s": tracking_outage_s,
        "env_kwargs": {k: repr(v) if not isinstance(v, (int, float, str, bool)) else v for k, v in kwargs.items()},
    }
    return Evaluation(name=name, settings=settings, speeds=speeds)


def _fly_speeds_here(
    factory: ControllerFactory,
    env_id: str,
    speed_kwargs: list[dict[str, Any]],
    seeds: list[int],
    settle_s: float,
    desc: str,
    progress: bool,
    outage: tuple[float, float] | None = None,
) -> list[list[FlightRecord]]:
    """:func:`fly_speed` for every speed in this process, one after the other, with a progress
    bar over the vector steps (each flying every episode of the speed)."""
    bar = None
    out = []
    try:
        for k, kw in enumerate(speed_kwargs):
            venv = make_batch_env(env_id, len(seeds), kw)
            try:
                if progress and bar is None:  # a whole episode's steps per speed
                    from tqdm.auto import tqdm

                    per_speed = int(round(kw["episode_duration_s"] / float(venv.unwrapped.config.control_dt_s)))
                    bar = tqdm(total=per_speed * len(speed_kwargs), desc=desc, unit="step")
                controller = factory(BatchEnvView(venv))
                on_steps = bar.update if bar else None
                out.append(fly_batch(venv, controller, seeds, settle_s, on_steps=on_steps, tracking_outage=outage))
            finally:
                venv.close()
            if bar is not None:  # where every row ended early, the speed's share is done all the same
                bar.n = (k + 1) * per_speed
                bar.refresh()
    finally:
        if bar is not None:
            bar.close()
    return out
