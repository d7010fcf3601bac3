"""Hyperparameter sweeps with Optuna: one study in a relational database, any number of workers.

    python -m agents.sweep                                   # a worker on runs/sweeps/delfly-ppo.db (SQLite)
    python -m agents.sweep --trials 10 --timesteps 2000000   # this worker's trials, each trial's budget
    python -m agents.sweep --storage postgresql://user:pass@db-host/sweeps --total-trials 100

Every worker started with the same ``--study`` and ``--storage`` joins the same study: start
several on one machine (they share the SQLite file) or the same command on every machine against
one PostgreSQL database (``pip install -e ".[postgres]"`` for its driver). Each trial is a full
``train.py`` run (``agents.training.train``: the run directory with its model, checkpoints,
``config.json``) under ``--out/<study>/trial_<n>``, with hyperparameters drawn by Optuna's TPE
sampler from :data:`SEARCH_SPACES` and train.py's defaults for the rest. The periodic
evaluation (every ``--eval-freq`` env steps, the code of ``python -m agents.evaluate``)
reports its score to the trial, and the median pruner stops trials that fall behind the
others at the same step. The objective is the final evaluation's score
(:func:`agents.training.evaluation_score`: PIV-ready share less half the crash fraction).
``optuna-dashboard sqlite:///runs/sweeps/delfly-ppo.db`` shows the study live.
"""

from __future__ import annotations

import argparse
import dataclasses
import shlex
import sys
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

from .training import (
    ALGORITHMS,
    TrainConfig,
    TrainingInterrupted,
    _policy_kwargs,
    evaluation_score,
    load_hyperparams,
    train,
)

#: Per algorithm: name -> (kind, low/choices, high, log) of each hyperparameter the sweep draws.
#: ``residual_scale`` and ``throttle_smoothing`` are TrainConfig fields; ``log_std_init`` goes
#: into PPO's policy_kwargs; the rest are the algorithm's own arguments.
SEARCH_SPACES: dict[str, dict[str, tuple]] = {
    "PPO": {
        "learning_rate": ("float", 1e-4, 1e-3, True),
        "n_steps": ("categorical", (128, 256, 512)),
        "batch_size": ("categorical", (2048, 4096, 8192)),
        "n_epochs": ("categorical", (5, 10, 20)),
        "gamma": ("categorical", (0.98, 0.99, 0.995)),
        "gae_lambda": ("float", 0.9, 0.99, False),
        "clip_range": ("categorical", (0.1, 0.2, 0.3)),
        "log_std_init": ("float", -2.5, -0.5, False),
        "residual_scale": ("float", 0.1, 0.4, False),
        "throttle_smoothing": ("float", 0.02, 0.5, True),
    },
    "SAC": {
        "learning_rate": ("float", 1e-4, 1e-3, True),
        "batch_size": ("categorical", (256, 512, 1024)),
        "tau": ("float", 0.002, 0.02, True),
        "gamma": ("categorical", (0.98, 0.99, 0.995)),
        "residual_scale": ("float", 0.1, 0.4, False),
        "throttle_smoothing": ("float", 0.02, 0.5, True),
    },
    "TD3": {
        "learning_rate": ("float", 1e-4, 2e-3, True),
        "batch_size": ("categorical", (256, 512, 1024)),
        "gamma": ("categorical", (0.98, 0.99, 0.995)),
        "residual_scale": ("float", 0.1, 0.4, False),
        "throttle_smoothing": ("float", 0.02, 0.5, True),
    },
}
_CONFIG_FIELDS = {"residual_scale", "throttle_smoothing"}


def default_storage(out_dir: str | Path, study: str) -> str:
    """The SQLite file a study lives in by default: ``<out_dir>/<study>.db``."""
    return f"sqlite:///{Path(out_dir) / f'{study}.db'}"


def open_storage(url: str) -> Any:
    """Optuna's relational storage for ``url`` (SQLite waits up to 60 s for a lock that another
    worker holds; PostgreSQL checks its connections before use)."""
    import optuna

    if url.startswith("sqlite"):
        engine = {"connect_args": {"timeout": 60}}
    elif url.startswith("postgresql"):
        engine = {"pool_pre_ping": True}
    else:
        engine = {}
    try:
        return optuna.storages.RDBStorage(url, engine_kwargs=engine)
    except ImportError as exc:  # the database's driver
        raise ValueError(f"cannot open storage {url!r}: {exc} (PostgreSQL: pip install -e '.[postgres]')") from exc
    except Exception as exc:
        raise ValueError(f"cannot open storage {url!r}: {type(exc).__name__}: {exc}") from exc


def suggest(trial: Any, algorithm: str) -> tuple[dict[str, Any], dict[str, Any]]:
    """Draw a trial's settings: (TrainConfig fields, hyperparameter overrides)."""
    fields: dict[str, Any] = {}
    hp: dict[str, Any] = {}
    for name, spec in SEARCH_SPACES[algorithm].items():
        if spec[0] == "float":
            value = trial.suggest_float(name, spec[1], spec[2], log=spec[3])
        else:
            value = trial.suggest_categorical(name, list(spec[1]))
        if name in _CONFIG_FIELDS:
            fields[name] = value
        elif name == "log_std_init":  # into the hyperparameter file's policy_kwargs (its network kept)
            hp["policy_kwargs"] = {**_policy_kwargs(load_hyperparams(algorithm).get("policy_kwargs")), name: value}
        else:
            hp[name] = value
    return fields, hp


def make_objective(base: TrainConfig, out_dir: Path, command: str) -> Callable[[Any], float]:
    """The objective: one training run per trial, pruned on its periodic evaluations."""
    import optuna

    def objective(trial: Any) -> float:
        fields, hp = suggest(trial, base.algorithm)
        config = dataclasses.replace(
            base,
            **fields,
            hyperparams={**base.hyperparams, **hp},
            seed=base.seed + trial.number,
            out_dir=str(out_dir / f"trial_{trial.number:04d}"),
        )
        trial.set_user_attr("run_dir", config.out_dir)

        def report(score: float, steps: int) -> None:
            trial.report(score, steps)
            if trial.should_prune():
                raise optuna.TrialPruned(f"score {score:.3f} at {steps:,} env steps")

        run_dir, evals = train(config, command=f"{command}  # trial {trial.number}", on_evaluation=report)
        score = evaluation_score(evals[1])
        trial.set_user_attr("final_summaries", [_brief(s) for s in evals[1].summaries()])
        return score

    return objective


def _brief(summary: dict[str, Any]) -> dict[str, float]:
    return {k: summary[k] for k in ("wind_speed_mps", "piv_ready_share", "crashes", "throttle_std_pct")}


def run_sweep(
    base: TrainConfig,
    study_name: str,
    storage: str,
    trials: int,
    out_dir: str | Path,
    total_trials: int | None = None,
    pruner: Any = None,
    sampler: Any = None,
    command: str = "python -m agents.sweep",
) -> Any:
    """Join (or create) ``study_name`` in ``storage`` and run ``trials`` trials in this process;
    returns the study. ``total_trials``: stop once the study as a whole has that many finished
    (complete or pruned) trials, whichever worker ran them. ``pruner`` / ``sampler``: Optuna's
    (default: the median pruner after 3 trials and one evaluation, and TPE)."""
    import optuna
    from optuna.study import MaxTrialsCallback
    from optuna.trial import TrialState

    study = optuna.create_study(
        study_name=study_name,
        storage=open_storage(storage),
        direction="maximize",
        sampler=sampler or optuna.samplers.TPESampler(n_startup_trials=5),
        pruner=pruner or optuna.pruners.MedianPruner(n_startup_trials=3, n_warmup_steps=0),
        load_if_exists=True,
    )
    callbacks = []
    if total_trials is not None:
        callbacks.append(MaxTrialsCallback(total_trials, states=(TrialState.COMPLETE, TrialState.PRUNED)))
    objective = make_objective(base, Path(out_dir) / study_name, command)
    study.optimize(objective, n_trials=trials, callbacks=callbacks, catch=(ValueError,))
    return study


def parse_args(argv: Sequence[str] | None = None) -> argparse.Namespace:
    d = TrainConfig()
    p = argparse.ArgumentParser(
        prog="python -m agents.sweep", description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    p.add_argument("--study", default=None, help="study name (default delfly-<algorithm>)")
    p.add_argument("--storage", default=None, help="database URL (default sqlite:///<out>/<study>.db)")
    p.add_argument("--out", default="runs/sweeps", help="folder of the trials' runs and the SQLite file")
    p.add_argument("--algorithm", choices=ALGORITHMS, default="PPO")
    p.add_argument("--trials", type=int, default=20, help="trials this worker runs (default 20)")
    p.add_argument("--total-trials", type=int, default=None, help="stop when the study has this many")
    p.add_argument("--timesteps", type=int, default=1_000_000, help="env steps per trial (default 1,000,000)")
    p.add_argument("--n-envs", type=int, default=None, help="sub-envs (default: the hyperparameter file)")
    p.add_argument("--speeds", type=float, nargs="+", default=list(d.wind_speeds_mps), help="tunnel speeds, m/s")
    p.add_argument("--eval-freq", type=int, default=250_000, help="env steps between evaluations (pruning)")
    p.add_argument("--eval-episodes", type=int, default=d.eval_episodes)
    p.add_argument("--eval-duration", type=float, default=d.eval_duration_s, help="scored s per episode")
    p.add_argument("--episode-duration", type=float, default=d.episode_duration_s, help="training episode, s")
    p.add_argument("--seed", type=int, default=0, help="trial n trains with seed + n")
    args = p.parse_args(argv)
    for name in ("trials", "timesteps", "eval_freq", "eval_episodes"):
        if getattr(args, name) < 1:
            p.error(f"--{name.replace('_', '-')} must be >= 1, got {getattr(args, name)}")
    if args.total_trials is not None and args.total_trials < 1:
        p.error(f"--total-trials must be >= 1, got {args.total_trials}")
    return args


def main(argv: Sequence[str] | None = None) -> int:
    args = parse_args(argv)
    study_name = args.study or f"delfly-{args.algorithm.lower()}"
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    storage = args.storage or default_storage(out, study_name)
    words = list(sys.argv[1:] if argv is None else argv)
    try:
        base = TrainConfig(
            algorithm=args.algorithm,
            wind_speeds_mps=tuple(args.speeds),
            timesteps=args.timesteps,
            n_envs=args.n_envs,
            seed=args.seed,
            out_dir="unused",
            episode_duration_s=args.episode_duration,
            eval_freq=args.eval_freq,
            eval_episodes=args.eval_episodes,
            eval_duration_s=args.eval_duration,
            checkpoint_freq=args.eval_freq,
        )
        study = run_sweep(
            base,
            study_name,
            storage,
            args.trials,
            out,
            total_trials=args.total_trials,
            command=shlex.join(["python", "-m", "agents.sweep", *words]),
        )
    except TrainingInterrupted as exc:
        print(f"\n{exc}", file=sys.stderr)
        return 130
    except ValueError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    done = [t for t in study.trials if t.value is not None]
    print(f"\nstudy {study_name!r} in {storage}: {len(study.trials)} trials, {len(done)} complete")
    if done:
        best = study.best_trial
        print(f"best: trial {best.number}, score {best.value:.3f}, run {best.user_attrs.get('run_dir')}")
        for k, v in best.params.items():
            print(f"  {k} = {v}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
