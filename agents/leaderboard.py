"""A leaderboard of learners at equal wall-clock budgets, beside both cascades.

    python -m agents.leaderboard                          # 4 learners x 3 seeds x 5 min, then the table
    python -m agents.leaderboard --budget 120 --seeds 0   # a quick look
    python -m agents.leaderboard --entries ppo_residual ppo_scratch --out results/leaderboard

Each entry trains with ``train.py``'s defaults for its algorithm (``agents/hyperparams``; the
paper's four speeds mixed in one native vector env) and its own settings (:data:`ENTRIES`:
``ppo_scratch`` on the trim base) for ``--budget`` seconds of learning
wall-clock per training seed (``TrainConfig.max_wall_clock_s``), whatever the step count, then
flies the competition's flights (``python -m agents.evaluate``'s: 10 episodes x 120 s per speed
after 30 s settling, evaluation seeds 1,000,000 + i, every disturbance on) beside the paper's
and the tuned cascade on the same flights. Entries already in ``--out``'s ``leaderboard.json``
with the same budget, seeds and flights are kept (``--entries ppo_scratch`` re-runs one; move
its old run folders away first). The table (markdown, ``leaderboard.md``; every figure in
``leaderboard.json``) gives per entry and speed the PIV-ready share as the mean +- std
over training seeds, crashes in all, the throttle std, the learning time and the env steps.
"""

from __future__ import annotations

import argparse
import functools
import json
import math
import statistics
import sys
import time
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from baselines import CascadeController, tuned_cascade
from delfly_gym.evaluation import PAPER_SPEEDS_MPS, Evaluation, evaluate, json_ready

from .policy import load_policy
from .training import TrainConfig, train


@dataclass(frozen=True)
class Entry:
    """A learner of the leaderboard: its description in the table and how it trains (the
    :class:`~agents.training.TrainConfig` fields that differ from ``train.py``'s defaults)."""

    description: str
    config: dict[str, Any]


#: The learners. From scratch, the whole action centred on the action space's middle (pitch 45
#: deg, 50 % throttle) never stays in the section: a fresh network falls out within a second,
#: and with the env's default weights a step's penalties (position up to 1, throttle smoothing
#: up to 0.4) outweigh its alive reward of 0.5, so PPO learns to end its episodes sooner (their
#: mean length fell from 6 s to 0.5 s in 180 s, 0/120 flights scored). Centred on each episode's
#: trim (:class:`agents.residual.TrimBase`, the residual machinery with no feedback in the base
#: and the whole action's scale) and with an alive weight of 2 (every step in the air then
#: earns at least 0.5), it learns to fly.
ENTRIES: dict[str, Entry] = {
    "ppo_residual": Entry("PPO, residual on the paper's cascade", {"algorithm": "PPO"}),
    "sac_residual": Entry("SAC, residual on the paper's cascade", {"algorithm": "SAC"}),
    "td3_residual": Entry("TD3, residual on the paper's cascade", {"algorithm": "TD3"}),
    "ppo_scratch": Entry(
        "PPO on the whole action from scratch, centred on the trim",
        {
            "algorithm": "PPO",
            "residual_base": "trim",
            "residual_scale": 1.0,
            "env_kwargs": {"reward_weights": {"alive": 2.0}},
        },
    ),
}


def train_entry(name: str, seed: int, budget_s: float, out: Path, timesteps: int) -> tuple[Path, dict[str, Any]]:
    """Train one entry with one seed for ``budget_s`` of learning; returns its run directory and
    the training figures (steps, learning time)."""
    config = TrainConfig(
        **ENTRIES[name].config,
        seed=seed,
        timesteps=timesteps,
        max_wall_clock_s=budget_s,
        out_dir=str(out / name / f"seed_{seed}"),
        eval_freq=0,
        checkpoint_freq=0,
        eval_episodes=1,
        eval_duration_s=10.0,
    )
    run_dir, _ = train(config, command=f"python -m agents.leaderboard  # {name}, seed {seed}")
    info = json.loads((run_dir / "config.json").read_text())
    session = info["sessions"][-1]
    return run_dir, {"env_steps": session["env_steps"], "learning_s": session["wall_s"] - session["evaluation_s"]}


def fly(factory: Any, name: str, episodes: int, duration_s: float) -> Evaluation:
    """The competition's flights of one controller."""
    return evaluate(factory, wind_speeds_mps=PAPER_SPEEDS_MPS, episodes=episodes, duration_s=duration_s, name=name)


def _finite_mean(values: Any) -> float:
    """The mean of the finite values (a speed whose every episode crashed before scoring has no
    throttle std); NaN where there is none."""
    finite = [v for v in values if math.isfinite(v)]
    return statistics.fmean(finite) if finite else math.nan


def _fmt(value: float) -> str:
    return f"{value:.2f}" if math.isfinite(value) else "- (every flight crashed before scoring)"


def table(references: list[Evaluation], results: dict[str, list[tuple[Evaluation, dict[str, Any]]]]) -> str:
    """The leaderboard in markdown: the cascades first, then each entry (mean +- std over seeds)."""
    speeds = [f"{v:g}" for v in PAPER_SPEEDS_MPS]
    head = (
        "| controller | "
        + " | ".join(f"PIV-ready % {v} m/s" for v in speeds)
        + " | crashes | throttle std % (mean over speeds) | learning time | env steps |"
    )
    lines = [head, "|" + "---|" * (head.count("|") - 1)]
    for ev in references:
        sums = ev.summaries()
        piv = " | ".join(f"{100 * s['piv_ready_share']:.1f}" for s in sums)
        crashes = sum(s["crashes"] for s in sums)
        episodes = sum(s["episodes"] for s in sums)
        throttle = _finite_mean(s["throttle_std_pct"] for s in sums)
        lines.append(f"| {ev.name} | {piv} | {crashes}/{episodes} | {_fmt(throttle)} | - | - |")
    for name, runs in results.items():
        per_speed = list(zip(*[[s["piv_ready_share"] for s in ev.summaries()] for ev, _ in runs], strict=True))
        cells = []
        for shares in per_speed:
            mean = 100 * statistics.fmean(shares)
            spread = 100 * statistics.pstdev(shares) if len(shares) > 1 else 0.0
            cells.append(f"{mean:.1f} +- {spread:.1f}")
        crashes = sum(s["crashes"] for ev, _ in runs for s in ev.summaries())
        episodes = sum(s["episodes"] for ev, _ in runs for s in ev.summaries())
        throttle = _finite_mean(s["throttle_std_pct"] for ev, _ in runs for s in ev.summaries())
        learn = statistics.fmean(t["learning_s"] for _, t in runs)
        steps = statistics.fmean(t["env_steps"] for _, t in runs)
        lines.append(
            f"| {ENTRIES[name].description} ({len(runs)} seeds) | {' | '.join(cells)} | {crashes}/{episodes} "
            f"| {_fmt(throttle)} | {learn:.0f} s | {steps:,.0f} |"
        )
    return "\n".join(lines)


def parse_args(argv: Sequence[str] | None = None) -> argparse.Namespace:
    p = argparse.ArgumentParser(
        prog="python -m agents.leaderboard", description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    p.add_argument("--entries", nargs="+", choices=sorted(ENTRIES), default=list(ENTRIES), help="learners to train")
    p.add_argument("--seeds", type=int, nargs="+", default=[0, 1, 2], help="training seeds (default 0 1 2)")
    p.add_argument("--budget", type=float, default=300.0, help="learning wall-clock per run, s (default 300)")
    p.add_argument("--episodes", type=int, default=10, help="competition episodes per speed (default 10)")
    p.add_argument("--duration", type=float, default=120.0, help="scored s per episode (default 120)")
    p.add_argument("--timesteps", type=int, default=10**9, help="a step cap per run (default: none in practice)")
    p.add_argument("--out", default="results/leaderboard", help="runs, leaderboard.md and leaderboard.json")
    p.add_argument("--rewrite", action="store_true", help="rewrite leaderboard.md from --out's leaderboard.json")
    args = p.parse_args(argv)
    if not args.budget > 0 or args.episodes < 1 or args.duration <= 0 or args.timesteps < 1:
        p.error("--budget and --duration must be > 0, --episodes and --timesteps >= 1")
    return args


def main(argv: Sequence[str] | None = None) -> int:
    args = parse_args(argv)
    out = Path(args.out)
    if args.rewrite:
        return rewrite(out)
    command = "python -m agents.leaderboard " + " ".join(sys.argv[1:] if argv is None else argv)
    taken = [out / n / f"seed_{k}" for n in args.entries for k in args.seeds if (out / n / f"seed_{k}").exists()]
    if taken:  # before anything flies
        print(f"error: {taken[0]} already holds a run; move it away or choose another --out", file=sys.stderr)
        return 2
    out.mkdir(parents=True, exist_ok=True)
    t0 = time.perf_counter()
    print("the cascades on the competition flights ...", flush=True)
    references = [
        fly(CascadeController, "paper cascade", args.episodes, args.duration),
        fly(tuned_cascade, "tuned cascade", args.episodes, args.duration),
    ]
    results: dict[str, list[tuple[Evaluation, dict[str, Any]]]] = {}
    for name in args.entries:
        for seed in args.seeds:
            print(f"{name}, seed {seed}: learning for {args.budget:.0f} s", flush=True)
            try:
                run_dir, figures = train_entry(name, seed, args.budget, out, args.timesteps)
            except ValueError as exc:
                print(f"error: {exc}", file=sys.stderr)
                return 2
            ev = fly(functools.partial(load_policy, run_dir), f"{name} seed {seed}", args.episodes, args.duration)
            figures |= {"config": ENTRIES[name].config, "timesteps": args.timesteps, "command": command}
            results.setdefault(name, []).append((ev, figures))
    kept = previous_entries(out, args)
    if kept:
        print(f"kept from {out / 'leaderboard.json'} (same budget, seeds and flights): {', '.join(kept)}")
    results = {name: (results.get(name) or kept[name]) for name in ENTRIES if name in results or name in kept}
    text = table(references, results)
    header = _header(args.budget, args.seeds, args.episodes, args.duration)
    (out / "leaderboard.md").write_text(header + text + "\n")
    data = {
        "command": command,  # this run's; each entry records the command that trained it
        "budget_s": args.budget,
        "seeds": args.seeds,
        "episodes": args.episodes,
        "duration_s": args.duration,
        "references": [ev.to_json() for ev in references],
        "entries": {name: [{"evaluation": ev.to_json(), **fig} for ev, fig in runs] for name, runs in results.items()},
    }
    (out / "leaderboard.json").write_text(json.dumps(json_ready(data), indent=2, allow_nan=False))
    print()
    print(header + text)
    print(f"\nwrote {out / 'leaderboard.md'} and leaderboard.json ({time.perf_counter() - t0:.0f} s)")
    return 0


def _read_entries(data: dict[str, Any]) -> dict[str, list[tuple[Evaluation, dict[str, Any]]]]:
    return {
        name: [(Evaluation.from_json(r["evaluation"]), {k: v for k, v in r.items() if k != "evaluation"}) for r in runs]
        for name, runs in data["entries"].items()
    }


def previous_entries(out: Path, args: argparse.Namespace) -> dict[str, list[tuple[Evaluation, dict[str, Any]]]]:
    """The entries of an earlier leaderboard in ``out`` that this run does not train again, where
    that leaderboard used the same budget, training seeds and competition flights and each run
    was trained as the entry is defined now (its recorded ``config`` and step cap), so that one
    entry can be re-run alone; none otherwise."""
    try:
        data = json.loads((out / "leaderboard.json").read_text())
        entries = _read_entries(data)
    except (OSError, ValueError, KeyError, TypeError):
        return {}
    if (data.get("budget_s"), data.get("seeds")) != (args.budget, list(args.seeds)):
        return {}
    kept = {}
    for name, runs in entries.items():
        if name not in ENTRIES or name in args.entries or not runs:
            continue
        same = all(
            fig.get("config") == ENTRIES[name].config
            and fig.get("timesteps") == args.timesteps
            and (ev.settings.get("episodes"), ev.settings.get("duration_s")) == (args.episodes, args.duration)
            for ev, fig in runs
        )
        if same:
            kept[name] = runs
    return kept


def _header(budget_s: float, seeds: Sequence[int], episodes: int, duration_s: float) -> str:
    return (
        f"Leaderboard: {budget_s:.0f} s of learning per run, training seeds {', '.join(map(str, seeds))}; "
        f"{episodes} episodes x {duration_s:g} s per speed on the evaluation seeds.\n\n"
    )


def rewrite(out: Path) -> int:
    """``leaderboard.md`` again from ``leaderboard.json`` (no flying)."""
    try:
        data = json.loads((out / "leaderboard.json").read_text())
        references = [Evaluation.from_json(e) for e in data["references"]]
        results = _read_entries(data)
    except (OSError, ValueError, KeyError, TypeError) as exc:
        print(f"error: {out / 'leaderboard.json'} cannot be read back: {exc}", file=sys.stderr)
        return 2
    settings = [ev.settings for runs in results.values() for ev, _ in runs] or [e.settings for e in references]
    if not settings:
        print(f"error: {out / 'leaderboard.json'} holds no evaluations", file=sys.stderr)
        return 2
    header = _header(data["budget_s"], data["seeds"], settings[0]["episodes"], settings[0]["duration_s"])
    text = header + table(references, results)
    (out / "leaderboard.md").write_text(text + "\n")
    print(text)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
