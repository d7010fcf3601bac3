"""A tuned classical reference: the paper's cascade with its guidance and speed-thrust gains
optimised on the simulator per tunnel speed (CMA-ES), on tuning seeds disjoint from the
evaluation seeds.

    python -m baselines.tuning --speeds 0.8 1.2 2.0 2.4 --budget 100 --episodes 4

Each candidate flies ``episodes`` episodes (seeds 10,000 + i; the evaluation uses 1,000,000 + i)
with every disturbance on, and ``randomized_episodes`` more on domain-randomised airframes: 30 s
settling, then ``duration_s`` scored; the objective is the PIV-ready share minus half the crash
fraction over all of them, less the throttle std's relative excess over 1.5 times the paper's
cascade's on the same episodes (the competition's own constraint; without it the tuner bought
PIV-ready share with throttle std 2-4x the paper's at 2.0-2.4 m/s, and without the randomised
episodes with gains that crashed 3-4 of 10 randomised airframes). CMA-ES searches the logarithm of each gain
relative to the paper's (zero paper gains are searched additively), starting from the paper's
gains, which stay a candidate: the result is never worse than the paper on the tuning seeds.
The result, with the command, seeds and objective values, is written to
``baselines/data/tuned_gains.json``; :func:`tuned_gains` reads it.
"""

from __future__ import annotations

import argparse
import dataclasses
import functools
import json
import math
import time
from collections.abc import Sequence
from importlib import resources
from pathlib import Path
from typing import Any

import numpy as np

from delfly_gym.evaluation import evaluate

from .cascade import CascadeController
from .paper_tables import HIGH_SPEED_SPLIT_MPS, LOW_SPEED_SPLIT_MPS, CascadeGains, paper_gains

TUNING_SEED = 10_000
TUNED_FIELDS = tuple(f.name for f in dataclasses.fields(CascadeGains))
TUNED_GAINS_FILE = "data/tuned_gains.json"


def gains_from_vector(x: np.ndarray, reference: CascadeGains) -> CascadeGains:
    """Gains from a search vector: ``g = g_ref exp(x)`` where the reference is positive,
    ``g = max(x, 0)`` where it is zero."""
    values = {}
    for xi, name in zip(x, TUNED_FIELDS, strict=True):
        ref = getattr(reference, name)
        values[name] = float(ref * math.exp(float(np.clip(xi, -3.0, 3.0))) if ref > 0.0 else max(float(xi), 0.0))
    return CascadeGains(**values)


#: the tuned cascade's throttle std may be at most this multiple of the paper's cascade's at the
#: same speed and seeds (the competition's constraint: thrust and power steady during PIV)
THROTTLE_STD_RATIO = 1.5


def flight_figures(
    gains: CascadeGains,
    wind_speed_mps: float,
    episodes: int,
    duration_s: float,
    seed: int = TUNING_SEED,
    randomized_episodes: int = 0,
) -> tuple[float, float]:
    """(PIV-ready share less half the crash fraction, throttle std %) of the cascade with
    ``gains`` over ``episodes`` nominal tuning episodes and ``randomized_episodes`` on
    domain-randomised airframes (scale 1; seeds after the nominal ones), pooled."""
    runs = [(episodes, seed, None)]
    if randomized_episodes:
        runs.append((randomized_episodes, seed + episodes, {"domain_randomization": 1.0}))
    scores, throttles, counts = [], [], []
    for n, first, env_kwargs in runs:
        ev = evaluate(
            functools.partial(CascadeController, gains=gains),
            wind_speeds_mps=[wind_speed_mps],
            episodes=n,
            seed=first,
            duration_s=duration_s,
            env_kwargs=env_kwargs,
            progress=False,
        )
        s = ev.summaries()[0]
        scores.append(s["piv_ready_share"] - 0.5 * s["crashes"] / s["episodes"])
        # NaN where every episode crashed before its scored window: the crashes already cost
        throttles.append(s["throttle_std_pct"] if math.isfinite(s["throttle_std_pct"]) else 0.0)
        counts.append(n)
    return float(np.average(scores, weights=counts)), float(np.average(throttles, weights=counts))


def objective(
    gains: CascadeGains,
    wind_speed_mps: float,
    episodes: int,
    duration_s: float,
    seed: int = TUNING_SEED,
    randomized_episodes: int = 0,
    throttle_limit_pct: float | None = None,
) -> float:
    """PIV-ready share less half the crash fraction over the tuning episodes (nominal and
    randomised, pooled), less the throttle std's relative excess over ``throttle_limit_pct``
    (10 % over the limit costs 0.1)."""
    score, throttle = flight_figures(gains, wind_speed_mps, episodes, duration_s, seed, randomized_episodes)
    if throttle_limit_pct is not None and throttle > throttle_limit_pct:
        score -= throttle / throttle_limit_pct - 1.0
    return score


def tune(
    wind_speed_mps: float,
    budget: int = 100,
    episodes: int = 4,
    duration_s: float = 60.0,
    sigma0: float = 0.3,
    seed: int = 0,
    progress: bool = True,
    randomized_episodes: int = 0,
) -> dict[str, Any]:
    """CMA-ES over the cascade's gains at one tunnel speed; returns the best gains found and
    the objective values (the paper's included)."""
    import cma

    if budget < 1 or episodes < 1:
        raise ValueError(f"budget and episodes must be >= 1, got {budget}, {episodes}")
    ref = paper_gains(wind_speed_mps)
    x0 = np.zeros(len(TUNED_FIELDS))
    paper_value, paper_throttle = flight_figures(
        ref, wind_speed_mps, episodes, duration_s, TUNING_SEED, randomized_episodes
    )
    limit = THROTTLE_STD_RATIO * paper_throttle

    def value(gains: CascadeGains) -> float:
        return objective(gains, wind_speed_mps, episodes, duration_s, TUNING_SEED, randomized_episodes, limit)

    best = (paper_value, x0.copy())
    es = cma.CMAEvolutionStrategy(x0, sigma0, {"seed": seed + 1, "verbose": -9, "maxfevals": budget})
    bar = None
    if progress:
        from tqdm.auto import tqdm

        bar = tqdm(total=budget, desc=f"tuning at {wind_speed_mps} m/s", unit="candidate")
    evals = 0
    improvements = [(0, paper_value)]  # (candidates flown, best objective) at each improvement
    while not es.stop() and evals < budget:
        xs = es.ask()
        values = []
        for x in xs:
            if evals >= budget:
                break
            v = value(gains_from_vector(np.asarray(x), ref))
            values.append(-v)
            evals += 1
            if v > best[0]:
                best = (v, np.asarray(x).copy())
                improvements.append((evals, v))
            if bar is not None:
                bar.update()
                bar.set_postfix(best=f"{best[0]:.3f}", paper=f"{paper_value:.3f}")
        if len(values) == len(xs):
            es.tell(xs, values)
    if bar is not None:
        bar.close()
    gains = gains_from_vector(best[1], ref)
    return {
        "gains": dataclasses.asdict(gains),
        "objective": best[0],
        "paper_objective": paper_value,
        "paper_throttle_std_pct": paper_throttle,
        "throttle_std_limit_pct": limit,
        "evaluations": evals + 1,
        # convergence: the best objective after each improvement, by candidates flown
        "improvements": [[n, round(float(v), 4)] for n, v in improvements],
    }


def tuned_gain_table(path: str | Path | None = None) -> dict[float, CascadeGains]:
    """The shipped tuned gains (or those of a tuning result file ``path``) per tuned speed."""
    text = Path(path).read_text() if path else resources.files("baselines").joinpath(TUNED_GAINS_FILE).read_text()
    return {float(v): CascadeGains(**entry["gains"]) for v, entry in json.loads(text)["speeds"].items()}


def select_gains(table: dict[float, CascadeGains], wind_speed_mps: float) -> CascadeGains:
    """The gains of a per-speed table for a tunnel speed: the sets tuned below 1.0 m/s there, the
    sets tuned in 1.0-1.6 m/s up to 1.6 m/s, and above it those tuned above (the paper's split),
    the nearest of them in speed; all sets where none is in that range."""
    speeds = sorted(table)
    if wind_speed_mps < LOW_SPEED_SPLIT_MPS:
        pool = [v for v in speeds if v < LOW_SPEED_SPLIT_MPS]
    elif wind_speed_mps < HIGH_SPEED_SPLIT_MPS:
        pool = [v for v in speeds if LOW_SPEED_SPLIT_MPS <= v < HIGH_SPEED_SPLIT_MPS]
    else:
        pool = [v for v in speeds if v >= HIGH_SPEED_SPLIT_MPS]
    pool = pool or speeds
    return table[min(pool, key=lambda v: abs(v - wind_speed_mps))]


def tuned_gains(wind_speed_mps: float, path: str | Path | None = None) -> CascadeGains:
    """The shipped tuned gains for a tunnel speed: the 0.8 m/s set below 1.0 m/s, the 1.2 m/s set
    to 1.6 m/s, and above it the nearer of the 2.0 and 2.4 m/s sets (the paper's split)."""
    return select_gains(tuned_gain_table(path), wind_speed_mps)


def tuned_cascade(env: Any) -> CascadeController:
    """The cascade with the tuned gains for the env's tunnel speed, or each row's (a controller
    factory)."""
    return CascadeController(env, gains=tuned_gains)


def main(argv: Sequence[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="python -m baselines.tuning", description=__doc__.splitlines()[0])
    p.add_argument("--speeds", type=float, nargs="+", default=[0.8, 1.2, 2.0, 2.4])
    p.add_argument("--budget", type=int, default=100, help="candidates per speed")
    p.add_argument("--episodes", type=int, default=4, help="tuning episodes per candidate")
    p.add_argument("--duration", type=float, default=60.0, help="scored seconds per episode")
    p.add_argument("--seed", type=int, default=0, help="CMA-ES seed")
    p.add_argument(
        "--randomized-episodes",
        type=int,
        default=4,
        help="further tuning episodes per candidate on domain-randomised airframes (default 4; 0: none)",
    )
    p.add_argument("--out", default=str(Path(__file__).parent / TUNED_GAINS_FILE))
    args = p.parse_args(argv)
    if args.budget < 1 or args.episodes < 1 or args.randomized_episodes < 0:
        p.error("--budget and --episodes must be >= 1, --randomized-episodes >= 0")
    result: dict[str, Any] = {
        "command": "python -m baselines.tuning "
        + " ".join(
            [
                "--speeds",
                *map(str, args.speeds),
                "--budget",
                str(args.budget),
                "--episodes",
                str(args.episodes),
                "--duration",
                str(args.duration),
                "--seed",
                str(args.seed),
                "--randomized-episodes",
                str(args.randomized_episodes),
            ]
        ),
        "tuning_seeds": [TUNING_SEED, TUNING_SEED + args.episodes + args.randomized_episodes - 1],
        "objective": "PIV-ready share - 0.5 x crash fraction over the nominal and the domain-randomised "
        "episodes (30 s settle, then --duration scored), less the throttle std's relative excess over "
        f"{THROTTLE_STD_RATIO} x the paper's cascade's on the same episodes",
        "speeds": {},
    }
    t0 = time.perf_counter()
    for v in args.speeds:
        result["speeds"][str(v)] = tune(
            v, args.budget, args.episodes, args.duration, seed=args.seed, randomized_episodes=args.randomized_episodes
        )
        r = result["speeds"][str(v)]
        last = r["improvements"][-1][0]
        half = max((val for n, val in r["improvements"] if n <= args.budget // 2), default=r["paper_objective"])
        print(
            f"{v} m/s: objective {r['objective']:.3f} (paper's gains {r['paper_objective']:.3f}; "
            f"{half:.3f} after half the budget, last improvement at candidate {last} of {args.budget})"
        )
    result["wall_clock_s"] = round(time.perf_counter() - t0, 1)
    Path(args.out).parent.mkdir(parents=True, exist_ok=True)
    Path(args.out).write_text(json.dumps(result, indent=2))
    print(f"wrote {args.out} ({result['wall_clock_s']:.0f} s)")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
