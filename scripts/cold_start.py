"""Cold start of the env: time from a fresh Python process to its first steps.

``python scripts/cold_start.py [--runs N] [--env-id ID] [--no-warm] [--no-bytecode] [--json]``

Runs ``N`` (5) fresh subprocesses, each timing ``import delfly_gym`` (with gymnasium),
``gym.make``, ``reset(seed=0)``, the first ``step`` and the next 100 steps, and prints the
median and the minimum of each phase plus their total (import to first step; the 100 steps are
reported, not summed), wall-clock and as the main thread's CPU time (steadier on a busy
machine). One untimed run goes first so that the caches are warm: numba's and
Python's bytecode (``--no-warm`` skips it, to see cold caches). The children may write
bytecode even where ``PYTHONDONTWRITEBYTECODE`` is set, as for a user; ``--no-bytecode`` keeps
that setting (then every run compiles the package's sources, some 50 ms).
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys

PHASES = ("import", "make", "reset", "first_step", "next_100_steps")
TOTAL_OF = ("import", "make", "reset", "first_step")

CHILD = r"""
import json, sys, time
clocks = (time.perf_counter, time.thread_time)
marks = []
mark = lambda: marks.append([c() for c in clocks])
mark()
import gymnasium as gym
import delfly_gym
mark()
env = gym.make(sys.argv[1])
mark()
env.reset(seed=0)
mark()
a = env.action_space.sample() * 0.0
env.step(a)
mark()
for _ in range(100):
    _, _, te, tr, _ = env.step(a)
    if te or tr:
        env.reset()
mark()
names = ("import", "make", "reset", "first_step", "next_100_steps")
print(json.dumps({n: [b[i] - a[i] for i in range(2)] for n, a, b in zip(names, marks, marks[1:])}))
"""


def run_once(env_id: str, bytecode: bool = True) -> dict[str, list[float]]:
    """One fresh process: the seconds of each phase, wall-clock and the main thread's CPU."""
    env = dict(os.environ)
    if bytecode:
        env.pop("PYTHONDONTWRITEBYTECODE", None)
    cmd = [sys.executable, "-c", CHILD, env_id]
    out = subprocess.run(cmd, capture_output=True, text=True, check=False, env=env)
    if out.returncode != 0:
        raise RuntimeError(f"child failed ({out.returncode}):\n{out.stderr}")
    return json.loads(out.stdout.strip().splitlines()[-1])


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--runs", type=int, default=5)
    parser.add_argument("--env-id", default="delfly_gym:DelFly-PositionHold-v0")
    parser.add_argument("--no-warm", action="store_true", help="skip the untimed cache-warming run")
    parser.add_argument("--no-bytecode", action="store_true", help="keep PYTHONDONTWRITEBYTECODE if set")
    parser.add_argument("--json", action="store_true", help="print the raw runs as JSON")
    args = parser.parse_args(argv)
    bytecode = not args.no_bytecode
    if not args.no_warm:
        run_once(args.env_id, bytecode)
    runs = [run_once(args.env_id, bytecode) for _ in range(args.runs)]
    for r in runs:
        r["total"] = [sum(r[p][i] for p in TOTAL_OF) for i in range(2)]
    if args.json:
        print(json.dumps(runs, indent=2))
        return
    print(f"{'phase':<16}{'median s':>10}{'min s':>10}{'cpu med s':>11}")
    for p in (*PHASES, "total"):
        wall, cpu = [r[p][0] for r in runs], [r[p][1] for r in runs]
        print(f"{p:<16}{statistics.median(wall):>10.3f}{min(wall):>10.3f}{statistics.median(cpu):>11.3f}")
    print(
        f"({args.runs} fresh processes; wall-clock, and the main thread's CPU time, which other load on the"
        f" machine disturbs less; total = {' + '.join(TOTAL_OF)})"
    )


if __name__ == "__main__":
    main()
