"""Train a learned controller for DelFly-PositionHold-v0 and compare it with the paper's cascade.

    python train.py                                   # residual PPO at the paper's four speeds, its defaults (~3 min)
    python train.py --algorithm SAC --speeds 0.8 1.2 2.0 2.4 --timesteps 500000 --out runs/sac
    python train.py --residual-base trim --reward-weight alive=2.0   # the whole action from scratch, around the trim
    python train.py --resume runs/ppo                 # continue an interrupted run

Options map one to one onto ``agents.training.TrainConfig``; hyperparameters come from
``agents/hyperparams/<algo>.yml`` (rl-zoo3 format), overridable with ``--hp key=value``. The
run directory holds the model, its normalisation statistics, the best model on the PIV-ready
share, checkpoints, TensorBoard logs (``tensorboard --logdir RUN``), the resolved config with
the git revision, and the final comparison with the baseline, which is also printed.
"""

from __future__ import annotations

import argparse
import json
import shlex
import sys
import time
from collections.abc import Sequence

from agents.residual import tuned_base_gains
from agents.training import ALGORITHMS, TrainConfig, TrainingInterrupted, parse_overrides, report, resume, train


def _default_out(algorithm: str, residual: bool, base: str = "paper") -> str:
    stamp = time.strftime("%Y%m%d-%H%M%S")
    kind = ("_trim" if base == "trim" else "_residual") if residual else ""
    return f"runs/{algorithm.lower()}{kind}_{stamp}"


def parse_args(argv: Sequence[str] | None = None) -> argparse.Namespace:
    d = TrainConfig()
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--algorithm", choices=ALGORITHMS, default=d.algorithm)
    p.add_argument("--speeds", type=float, nargs="+", default=list(d.wind_speeds_mps), help="tunnel speeds, m/s")
    p.add_argument("--timesteps", type=int, default=None, help="total env steps (default: the hyperparameter file)")
    p.add_argument("--n-envs", type=int, default=None, help="sub-envs (default: the hyperparameter file)")
    p.add_argument("--seed", type=int, default=d.seed)
    p.add_argument(
        "--residual",
        action=argparse.BooleanOptionalAction,
        default=d.residual,
        help="learn a bounded correction to the cascade baseline (default) or, --no-residual, the whole action",
    )
    p.add_argument(
        "--residual-scale",
        type=float,
        default=None,
        help="the correction's bound in action units (default 0.2; 1.0 with --residual-base trim)",
    )
    p.add_argument(
        "--residual-base",
        choices=("paper", "tuned", "trim"),
        default="paper",
        help="what the residual corrects: the paper's cascade (default), the tuned one (its gains are recorded), "
        "or each episode's trim action alone (no feedback: the whole action from scratch, centred on the trim)",
    )
    p.add_argument(
        "--throttle-smoothing",
        type=float,
        default=d.throttle_smoothing,
        help="weight of the training penalty on throttle activity (agents/shaping.py; default %(default)s; 0: off)",
    )
    p.add_argument("--out", default=None, help="run directory (default runs/<algo>_<date-time>)")
    p.add_argument("--episode-duration", type=float, default=d.episode_duration_s, help="training episode, s")
    p.add_argument("--eval-freq", type=int, default=d.eval_freq, help="env steps between evaluations (0: none)")
    p.add_argument("--eval-episodes", type=int, default=d.eval_episodes)
    p.add_argument("--eval-duration", type=float, default=d.eval_duration_s, help="scored s per evaluation episode")
    p.add_argument("--checkpoint-freq", type=int, default=d.checkpoint_freq)
    p.add_argument("--randomize", type=float, default=0.0, help="domain-randomisation scale while training")
    p.add_argument(
        "--initial-charge",
        type=float,
        nargs="+",
        default=None,
        metavar="CHARGE",
        help="battery states of charge the sub-envs start at, cycled over them (default the env's 0.85)",
    )
    p.add_argument(
        "--reward-weight",
        action="append",
        default=[],
        metavar="TERM=WEIGHT",
        help="a weight of the env's reward while training (piv, alive, position, throttle; e.g. alive=2.0)",
    )
    p.add_argument(
        "--init-from",
        default=None,
        metavar="MODEL_ZIP",
        help="start from this saved model's weights (a warm start; it is unpickled: only your own or trusted files)",
    )
    p.add_argument(
        "--time-budget",
        type=float,
        default=None,
        metavar="SECONDS",
        help="stop learning after this wall-clock time, whatever the step count (then save and evaluate)",
    )
    p.add_argument(
        "--torch-threads", type=int, default=None, help="torch threads for the network (default: the usable cores)"
    )
    p.add_argument("--hp", action="append", default=[], metavar="KEY=VALUE", help="override a hyperparameter")
    p.add_argument(
        "--resume",
        metavar="RUN_DIR",
        default=None,
        help="continue this run from its last checkpoint (unpickles it: only your own or trusted runs)",
    )
    return p.parse_args(argv)


def _env_kwargs(args: argparse.Namespace) -> dict[str, object]:
    """The training env's extra arguments from ``--randomize`` and ``--reward-weight``."""
    kwargs: dict[str, object] = {}
    if args.randomize:
        kwargs["domain_randomization"] = args.randomize
    if args.reward_weight:
        kwargs["reward_weights"] = parse_overrides(args.reward_weight, option="--reward-weight")
    return kwargs


def main(argv: Sequence[str] | None = None) -> int:
    args = parse_args(argv)
    try:
        if args.resume:
            run_dir, evals = resume(args.resume, timesteps=args.timesteps)
        else:
            overrides = parse_overrides(args.hp)
            config = TrainConfig(
                algorithm=args.algorithm,
                wind_speeds_mps=tuple(args.speeds),
                timesteps=args.timesteps,
                n_envs=args.n_envs,
                seed=args.seed,
                residual=args.residual,
                residual_scale=args.residual_scale,  # None: the base's default (0.2, or 1.0 on the trim)
                residual_base_gains=tuned_base_gains() if args.residual_base == "tuned" else None,
                residual_base="trim" if args.residual_base == "trim" else "cascade",
                throttle_smoothing=args.throttle_smoothing,
                out_dir=args.out or _default_out(args.algorithm, args.residual, args.residual_base),
                episode_duration_s=args.episode_duration,
                eval_freq=args.eval_freq,
                eval_episodes=args.eval_episodes,
                eval_duration_s=args.eval_duration,
                checkpoint_freq=args.checkpoint_freq,
                hyperparams=overrides,
                init_from=args.init_from,
                torch_threads=args.torch_threads,
                max_wall_clock_s=args.time_budget,
                env_kwargs=_env_kwargs(args),
                initial_charges=tuple(args.initial_charge) if args.initial_charge else None,
            )
            words = list(sys.argv[1:] if argv is None else argv)
            if not args.out:
                words += ["--out", config.out_dir]
            run_dir, evals = train(config, command=shlex.join(["python", "train.py", *words]))
    except TrainingInterrupted as exc:
        print(f"\n{exc}", file=sys.stderr)
        return 130
    except ValueError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    print()
    print(report(evals))
    info = json.loads((run_dir / "config.json").read_text())
    print(f"\ntraining throughput: {info['env_steps_per_s']:,.0f} env steps/s (collecting and learning)")
    print(f"run directory: {run_dir}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
