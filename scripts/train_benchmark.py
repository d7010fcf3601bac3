"""Time to beat the paper: wall-clock from fresh weights until a policy meets the competition's
targets at all four paper speeds.

    python scripts/train_benchmark.py                       # 3 training seeds, train.py's defaults
    python scripts/train_benchmark.py --seeds 0 --budget 300 --out results/train_benchmark

For each training seed the model is built exactly as ``python train.py`` builds it
(``agents.training.build_model``, train.py's defaults unless ``--hp`` / ``--throttle-smoothing``
/ ... say otherwise; fresh network weights, the residual on the paper's cascade) and learns in
chunks of ``--check-every`` env steps. After each chunk the policy flies the competition's
flights (``python -m agents.evaluate``'s: 10 seeded episodes of 120 s after 30 s settling per
speed, evaluation seeds 1,000,000 + i, every disturbance on) and is checked against the paper's
cascade on the same flights (``delfly_gym.evaluation.competition``: PIV-ready >= the paper's
+ 15 points at 0.8 / 1.2 m/s and >= 3x at 2.0 / 2.4 m/s, no more crashes, throttle std <= 1.5x).
The first check that passes stops the seed; the figure is the learning wall-clock up to it
(collecting and learning; the checks' own flying is reported beside it, not counted). Prints a
table per seed and the median and range over seeds; ``--out`` writes ``train_benchmark.json``.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import platform
import statistics
import time
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from agents.training import TrainConfig, build_model, parse_overrides, policy_factory, usable_cores
from baselines import CascadeController
from delfly_gym.evaluation import (
    DEFAULT_DURATION_S,
    PAPER_SPEEDS_MPS,
    Evaluation,
    competition_checks,
    evaluate,
    json_ready,
)


def _check(model: Any, config: TrainConfig, reference: Evaluation, flights: dict) -> tuple[bool, dict, float]:
    t0 = time.perf_counter()
    factory = policy_factory(model, config)
    ev = evaluate(factory, wind_speeds_mps=PAPER_SPEEDS_MPS, name="policy", progress=False, **flights)
    checks = competition_checks(ev, reference)
    return all(c["all"] for c in checks.values()), checks, time.perf_counter() - t0


def _line(steps: int, learn_s: float, checks: dict) -> str:
    cells = []
    for v, c in checks.items():
        mark = "ok" if c["all"] else "--"
        cells.append(
            f"{v:.1f}: {100 * c['piv_ready_share']:4.1f}/{100 * c['piv_ready_needed']:4.1f}% "
            f"x{c['throttle_std_ratio']:.2f} {mark}"
        )
    return f"  {steps:>10,d} steps {learn_s:7.1f} s  " + " | ".join(cells)


def run_seed(config: TrainConfig, reference: Evaluation, check_every: int, budget_s: float, flights: dict) -> dict:
    """Train one seed until it meets the targets or the learning budget is spent."""
    model = build_model(config)
    n_envs = model.get_env().num_envs
    learn_s = check_s = 0.0
    history = []
    met_at = None
    while learn_s < budget_s:
        t0 = time.perf_counter()
        model.learn(check_every, reset_num_timesteps=model.num_timesteps == 0)
        learn_s += time.perf_counter() - t0
        ok, checks, spent = _check(model, config, reference, flights)
        check_s += spent
        steps = int(model.num_timesteps)
        history.append({"env_steps": steps, "learning_s": round(learn_s, 1), "checks": checks})
        print(_line(steps, learn_s, checks), flush=True)
        if ok:
            met_at = history[-1]
            break
    model.get_env().close()
    return {
        "seed": config.seed,
        "met": met_at is not None,
        "time_to_target_s": met_at["learning_s"] if met_at else None,
        "env_steps_to_target": met_at["env_steps"] if met_at else None,
        "checking_s": round(check_s, 1),
        "n_envs": n_envs,
        "history": history,
    }


def parse_args(argv: Sequence[str] | None = None) -> argparse.Namespace:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--seeds", type=int, nargs="+", default=[0, 1, 2], help="training seeds (default 0 1 2)")
    p.add_argument("--check-every", type=int, default=500_000, help="env steps between checks (default 500,000)")
    p.add_argument("--budget", type=float, default=900.0, help="learning wall-clock per seed, s (default 900)")
    p.add_argument("--episodes", type=int, default=10, help="competition episodes per speed (default 10)")
    p.add_argument(
        "--duration", type=float, default=DEFAULT_DURATION_S, help="scored s per episode (default the competition's)"
    )
    p.add_argument("--throttle-smoothing", type=float, default=None, help="override train.py's default")
    p.add_argument("--hp", action="append", default=[], metavar="KEY=VALUE", help="override a hyperparameter")
    p.add_argument("--out", default=None, help="folder for train_benchmark.json")
    args = p.parse_args(argv)
    for name in ("check_every", "episodes"):
        if getattr(args, name) < 1:
            p.error(f"--{name.replace('_', '-')} must be >= 1")
    if not args.budget > 0:
        p.error("--budget must be > 0")
    if not args.duration > 0:
        p.error("--duration must be > 0")
    return args


def main(argv: Sequence[str] | None = None) -> int:
    args = parse_args(argv)
    try:
        hp = parse_overrides(args.hp)
    except ValueError as exc:
        raise SystemExit(f"error: {exc}") from None
    base = TrainConfig(out_dir="unused", eval_freq=0, checkpoint_freq=0, hyperparams=hp)
    if args.throttle_smoothing is not None:
        base = dataclasses.replace(base, throttle_smoothing=args.throttle_smoothing)
    print(f"the paper's cascade on the competition flights ({args.episodes} episodes per speed) ...", flush=True)
    flights = {"episodes": args.episodes, "duration_s": args.duration}
    reference = evaluate(CascadeController, name="paper cascade", progress=False, **flights)
    results = []
    for seed in args.seeds:
        print(f"seed {seed}: learning up to {args.budget:.0f} s, checking every {args.check_every:,} steps", flush=True)
        results.append(
            run_seed(dataclasses.replace(base, seed=seed), reference, args.check_every, args.budget, flights)
        )
    times = [r["time_to_target_s"] for r in results if r["met"]]
    print()
    print("| seed | met | time to target s | env steps | checking s |")
    print("|---|---|---|---|---|")
    for r in results:
        t = f"{r['time_to_target_s']:.0f}" if r["met"] else f"> {args.budget:.0f}"
        n = f"{r['env_steps_to_target']:,}" if r["met"] else "-"
        print(f"| {r['seed']} | {'yes' if r['met'] else 'no'} | {t} | {n} | {r['checking_s']:.0f} |")
    if len(times) == len(results):
        print(
            f"\nmedian {statistics.median(times):.0f} s, range {min(times):.0f}-{max(times):.0f} s "
            f"over {len(times)} seeds"
        )
    else:
        print(f"\n{len(times)} of {len(results)} seeds met the targets within {args.budget:.0f} s")
    if args.out:
        out = Path(args.out)
        out.mkdir(parents=True, exist_ok=True)
        data = {
            "config": base.to_json(),
            "budget_s": args.budget,
            "check_every": args.check_every,
            "episodes": args.episodes,
            "duration_s": args.duration,
            "cpu_cores": usable_cores(),
            "machine": platform.processor() or platform.machine(),
            "results": results,
        }
        (out / "train_benchmark.json").write_text(json.dumps(json_ready(data), indent=2))
        print(f"wrote {out / 'train_benchmark.json'}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
