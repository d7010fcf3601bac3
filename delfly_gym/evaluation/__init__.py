"""One evaluation code path for every controller: fly seeded episodes, score them the paper's way
and set the result beside the paper's steady-state table.

A controller is anything with ``reset()`` and an SB3-style
``predict(observation, state=None, episode_start=None, deterministic=True) -> (action, state)``
on one observation ``(18,)`` or a batch ``(n, 18)``: the paper's cascade
(``baselines.CascadeController``), a loaded SB3 model (``agents.load_policy``), or your own.
:func:`evaluate` takes a *factory* ``env -> controller`` so that every tunnel speed gets a
controller built for the env it flies.

Each episode: reset with seed ``seed + i`` (the same seeds at every tunnel speed and for every
controller: common random numbers), fly ``settle_s`` (the semi-adaptation and the approach to
the set-point), then score the next ``duration_s`` with :func:`delfly_gym.metrics.score_flight`
on the *true* position error. A terminated episode (out of the test section, attitude out of
the envelope, numerical blow-up, empty battery) counts as a crash and is scored on what it flew.
The episodes of a speed fly at once as the rows of one native vector env, each exactly as the
single env would fly it.

Modules: :mod:`.rollout` (flying), :mod:`.records` (records, results, JSON), :mod:`.paper`
(the paper's table and the calibration targets), :mod:`.runner` (:func:`evaluate`),
:mod:`.reports` (tables and result files), :mod:`.competition` (the targets against the paper's
controller).
"""

from .competition import CompetitionTargets, beats_the_paper, competition_checks
from .paper import (
    PAPER_SPEEDS_MPS,
    PITCH_TOLERANCE_DEG,
    PIV_HIGH_SPEED_MAX,
    PIV_TOLERANCE_POINTS,
    RMS_TOLERANCE_MM,
    RMS_TOLERANCE_REL,
    calibration_checks,
    paper_row,
    steady_state_table,
)
from .records import Evaluation, FlightRecord, SpeedResult, json_ready
from .reports import format_comparison, format_table, save_results
from .rollout import (
    DEFAULT_SETTLE_S,
    BatchEnvView,
    Controller,
    ControllerFactory,
    commands_of,
    fly_batch,
    fly_episode,
)
from .runner import DEFAULT_DURATION_S, EVALUATION_SEED, evaluate, fly_speed, make_batch_env

__all__ = [
    "DEFAULT_DURATION_S",
    "DEFAULT_SETTLE_S",
    "EVALUATION_SEED",
    "PAPER_SPEEDS_MPS",
    "PITCH_TOLERANCE_DEG",
    "PIV_HIGH_SPEED_MAX",
    "PIV_TOLERANCE_POINTS",
    "RMS_TOLERANCE_MM",
    "RMS_TOLERANCE_REL",
    "BatchEnvView",
    "CompetitionTargets",
    "Controller",
    "ControllerFactory",
    "Evaluation",
    "FlightRecord",
    "SpeedResult",
    "beats_the_paper",
    "calibration_checks",
    "commands_of",
    "competition_checks",
    "evaluate",
    "fly_batch",
    "fly_episode",
    "fly_speed",
    "format_comparison",
    "format_table",
    "json_ready",
    "make_batch_env",
    "paper_row",
    "save_results",
    "steady_state_table",
]
