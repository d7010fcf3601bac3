"""Training throughput: env steps per second that SB3 collects and learns on this machine.

    python scripts/train_throughput.py                 # the defaults and the variants beside them
    python scripts/train_throughput.py --steps 400000  # longer runs, steadier figures

Each row builds the model exactly as ``python train.py`` builds it (``agents.training.build_model``:
the native vector env through the SB3 adapter, the residual wrapper, ``VecNormalize``) with the
row's settings, learns ``--steps`` env steps after a warm-up rollout, and prints env steps per
second of wall-clock (collecting and learning; no evaluation). The first row is ``train.py``'s
defaults; the others change one or two settings from them, as the hyperparameter file's comments
explain. Figures depend on the processor: compare rows of one run.
"""

from __future__ import annotations

import argparse
import dataclasses
import time
from collections.abc import Sequence
from typing import Any

import torch

from agents.training import TrainConfig, build_model, usable_cores

#: (label, TrainConfig changes, hyperparameter overrides) of the rows after the defaults
VARIANTS: tuple[tuple[str, dict[str, Any], dict[str, Any]], ...] = (
    ("16 envs, batch 1,024 (the old defaults)", {"n_envs": 16}, {"batch_size": 1024}),
    ("1 torch thread", {"torch_threads": 1}, {}),
    ("one speed (1.2 m/s)", {"wind_speeds_mps": (1.2,)}, {}),
    ("128 envs, n_steps 128", {"n_envs": 128}, {"n_steps": 128}),
    ("5 epochs", {}, {"n_epochs": 5}),
    ("whole action (no residual)", {"residual": False}, {}),
)


def measure(config: TrainConfig, steps: int) -> dict[str, Any]:
    """Env steps/s of ``config``'s model learning ``steps`` env steps after one warm-up rollout."""
    model = build_model(config)
    n_envs = model.get_env().num_envs
    n_steps = getattr(model, "n_steps", None)  # PPO's rollout length (the off-policy learners have none)
    warm = n_envs * n_steps if n_steps else 10 * n_envs
    model.learn(warm)  # compiles, fills the first rollout
    t0 = time.perf_counter()
    model.learn(steps, reset_num_timesteps=False)
    seconds = time.perf_counter() - t0
    model.get_env().close()
    return {
        "n_envs": n_envs,
        "n_steps": n_steps,
        "batch_size": model.batch_size,
        "n_epochs": getattr(model, "n_epochs", None),
        "torch_threads": torch.get_num_threads(),
        "env_steps_per_s": steps / seconds,
    }


def parse_args(argv: Sequence[str] | None = None) -> argparse.Namespace:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--steps", type=int, default=200_000, help="env steps learned per row (default 200,000)")
    p.add_argument("--algorithm", default="PPO", choices=("PPO", "SAC", "TD3"))
    p.add_argument("--defaults-only", action="store_true", help="measure train.py's defaults alone")
    args = p.parse_args(argv)
    if args.steps < 1:
        p.error(f"--steps must be >= 1, got {args.steps}")
    return args


def main(argv: Sequence[str] | None = None) -> int:
    args = parse_args(argv)
    base = TrainConfig(algorithm=args.algorithm, out_dir="unused")
    rows = [("train.py defaults", base)]
    if not args.defaults_only and args.algorithm == "PPO":
        for label, changes, hp in VARIANTS:
            rows.append((label, dataclasses.replace(base, **changes, hyperparams=hp)))
    print(f"{args.algorithm}, {args.steps:,} env steps per row, {usable_cores()} usable cores")
    print(f"{'setting':42s} {'envs':>5s} {'n_steps':>7s} {'batch':>6s} {'epochs':>6s} {'threads':>7s} {'steps/s':>9s}")
    for label, config in rows:
        r = measure(config, args.steps)
        print(
            f"{label:42s} {r['n_envs']:5d} {r['n_steps']!s:>7s} {r['batch_size']!s:>6s} {r['n_epochs']!s:>6s} "
            f"{r['torch_threads']:7d} {r['env_steps_per_s']:9,.0f}",
            flush=True,
        )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
