"""Speed of the env on this machine, side by side in one run:
``python scripts/benchmark.py [--steps N] [--repeats R] [--json] [--no-hopper] [--quick]``.

Rows (random actions, resets included, every disturbance on, each measured in its own fresh
process so that its peak memory is its own): the single env, the native vector env at
1/16/64/256 sub-envs, SB3's ``SubprocVecEnv`` with 2 workers, Gymnasium's Hopper-v5 as the
reference, and the bare MuJoCo substep (``mj_step`` in a C loop) of the env's physics model (free
bodies, no visual geometry: `delfly_gym.plant.mjcf.physics_model`) of one vehicle and,
per vehicle, of the 64-vehicle model: with MuJoCo's profiler off, as the env's compiled
period runs its substeps (the reference of the ratios), and on, as a plain ``mujoco.mj_step``
loop runs after ``import mujoco`` installs its timer callback. Steps/s count env steps (sub-env steps for vector envs);
the real-time factor is simulated seconds per wall second. The rows run in ``--repeats`` (3)
interleaved rounds and each keeps its fastest round: on a shared machine single runs of a row
vary by 10-20 %.
"""

from __future__ import annotations

import argparse
import json
import multiprocessing as mp
import os
import platform
import resource
import time
from typing import Any

import numpy as np

VECTOR_SIZES = (1, 16, 64, 256)


def _peak_rss_mib(children: bool = False) -> float:
    who = resource.RUSAGE_CHILDREN if children else resource.RUSAGE_SELF
    return resource.getrusage(who).ru_maxrss / 1024


def _single(steps: int, env_id: str) -> dict[str, Any]:
    import gymnasium as gym

    import delfly_gym  # noqa: F401 - registers the env

    env = gym.make(env_id)
    env.reset(seed=0)
    env.action_space.seed(0)
    for _ in range(300):  # warm-up: compilation and caches
        _, _, te, tr, _ = env.step(env.action_space.sample())
        if te or tr:
            env.reset()
    actions = [env.action_space.sample() for _ in range(steps)]
    resets = 0
    t0 = time.perf_counter()
    for a in actions:
        _, _, te, tr, _ = env.step(a)
        if te or tr:
            env.reset()
            resets += 1
    wall = time.perf_counter() - t0
    out: dict[str, Any] = {"steps_per_s": steps / wall, "resets": resets}
    dt = getattr(env.unwrapped, "dt", None) or env.unwrapped.config.control_dt_s
    out["real_time_factor"] = out["steps_per_s"] * dt
    if env_id.startswith("DelFly"):
        n = 500
        t0 = time.perf_counter()
        for i in range(n):
            env.reset(seed=i)
        out["reset_ms"] = (time.perf_counter() - t0) / n * 1e3
    out["peak_rss_mib"] = _peak_rss_mib()
    return out


def _vector(steps: int, num_envs: int) -> dict[str, Any]:
    from delfly_gym.envs import DelFlyPositionHoldVectorEnv

    v = DelFlyPositionHoldVectorEnv(num_envs=num_envs)
    v.reset(seed=0)
    v.action_space.seed(0)
    calls = max(30, steps // num_envs)
    for _ in range(20):
        v.step(v.action_space.sample())
    actions = [v.action_space.sample() for _ in range(calls)]
    t0 = time.perf_counter()
    for a in actions:
        v.step(a)
    wall = time.perf_counter() - t0
    sps = calls * num_envs / wall
    return {
        "steps_per_s": sps,
        "real_time_factor": sps * v.config.control_dt_s,
        "us_per_env_step": 1e6 / sps,
        "peak_rss_mib": _peak_rss_mib(),
    }


def _subproc(steps: int) -> dict[str, Any]:
    from stable_baselines3.common.env_util import make_vec_env
    from stable_baselines3.common.vec_env import SubprocVecEnv

    import delfly_gym

    venv = make_vec_env("delfly_gym:" + delfly_gym.ENV_ID, n_envs=2, seed=0, vec_env_cls=SubprocVecEnv)
    venv.reset()
    rng = np.random.default_rng(0)
    for _ in range(100):
        venv.step(rng.uniform(-1, 1, (2, 3)).astype(np.float32))
    calls = steps // 2
    actions = rng.uniform(-1, 1, (calls, 2, 3)).astype(np.float32)
    t0 = time.perf_counter()
    for a in actions:
        venv.step(a)
    wall = time.perf_counter() - t0
    venv.close()
    sps = calls * 2 / wall
    return {
        "steps_per_s": sps,
        "real_time_factor": sps / 30.0,
        "peak_rss_mib": _peak_rss_mib() + _peak_rss_mib(children=True),
    }


def _bare_mujoco(num_vehicles: int, n: int = 50_000) -> dict[str, Any]:
    import ctypes

    import mujoco

    from delfly_gym.plant.dynamics import _MJCB_TIME_ADDR
    from delfly_gym.plant.mjcf import physics_model
    from delfly_gym.plant.simulator import PlantConfig

    model = physics_model(num_vehicles)  # the model the env steps (no visual geometry)
    model.opt.timestep = PlantConfig().physics_dt_s
    data = mujoco.MjData(model)
    mujoco.mj_forward(model, data)
    n = max(1000, n // num_vehicles)
    out: dict[str, Any] = {"peak_rss_mib": 0.0}
    # as a plain mujoco.mj_step loop runs (the profiler callback that import mujoco installs),
    # then as the env's compiled period runs its substeps (profiler off)
    slot = ctypes.c_void_p.from_address(_MJCB_TIME_ADDR) if _MJCB_TIME_ADDR else None
    for key in ("substep_us_per_vehicle_profiler_on", "substep_us_per_vehicle"):
        callback = slot.value if slot is not None else None
        if key == "substep_us_per_vehicle" and slot is not None:
            slot.value = None
        try:
            t0 = time.perf_counter()
            mujoco.mj_step(model, data, nstep=n)
            per_step = (time.perf_counter() - t0) / n
        finally:
            if slot is not None:
                slot.value = callback
        out[key] = per_step / num_vehicles * 1e6
    out["peak_rss_mib"] = _peak_rss_mib()
    return out


def _child(queue: Any, fn: Any, args: tuple) -> None:
    try:
        queue.put(fn(*args))
    except Exception as exc:  # reported as the row's error
        queue.put({"error": f"{type(exc).__name__}: {exc}"})


def _faster(a: dict[str, Any], b: dict[str, Any]) -> bool:
    """Whether row result ``a`` is faster than ``b`` (errors never are)."""
    if "error" in a:
        return False
    if "error" in b:
        return True
    if "steps_per_s" in a:
        return a["steps_per_s"] > b["steps_per_s"]
    return a["substep_us_per_vehicle"] < b["substep_us_per_vehicle"]


def _isolated(fn: Any, *args: Any) -> dict[str, Any]:
    """Run one row in a fresh (non-daemonic, so it may start workers) process."""
    ctx = mp.get_context("spawn")
    queue = ctx.Queue()
    proc = ctx.Process(target=_child, args=(queue, fn, args))
    proc.start()
    result = queue.get()
    proc.join()
    return result


def main(argv: list[str] | None = None) -> dict:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--steps", type=int, default=20_000, help="env steps per row")
    parser.add_argument("--json", action="store_true", help="print JSON instead of the table")
    parser.add_argument("--no-hopper", action="store_true", help="skip the Hopper-v5 reference")
    parser.add_argument("--quick", action="store_true", help="a fifth of the steps")
    parser.add_argument(
        "--repeats", type=int, default=3, help="rounds over all rows (interleaved); each row keeps its fastest"
    )
    args = parser.parse_args(argv)
    if args.repeats < 1:
        parser.error("--repeats must be >= 1")
    steps = args.steps // 5 if args.quick else args.steps
    from tqdm.auto import tqdm

    jobs: list[tuple[str, Any, tuple]] = [
        ("DelFly-PositionHold-v0 (1 env)", _single, (steps, "DelFly-PositionHold-v0"))
    ]
    jobs += [(f"native vector env, {n} envs", _vector, (steps, n)) for n in VECTOR_SIZES]
    jobs.append(("SB3 SubprocVecEnv, 2 workers", _subproc, (steps,)))
    if not args.no_hopper:
        jobs.append(("Gymnasium Hopper-v5 (reference)", _single, (steps, "Hopper-v5")))
    jobs.append(("bare mj_step, 1-vehicle model", _bare_mujoco, (1,)))
    jobs.append(("bare mj_step, 64-vehicle model", _bare_mujoco, (64,)))
    rows: dict[str, dict[str, Any]] = {}
    with tqdm(total=len(jobs) * args.repeats, desc="benchmark", unit="row") as bar:
        for _ in range(args.repeats):  # round after round, so slow spells of the machine hit every row
            for name, fn, fargs in jobs:
                r = _isolated(fn, *fargs)
                if name not in rows or _faster(r, rows[name]):
                    rows[name] = r
                bar.update()
    n_sub = 16
    single = rows["DelFly-PositionHold-v0 (1 env)"]
    bare1 = rows["bare mj_step, 1-vehicle model"]["substep_us_per_vehicle"]
    bare64 = rows["bare mj_step, 64-vehicle model"]["substep_us_per_vehicle"]
    bare1_on = rows["bare mj_step, 1-vehicle model"]["substep_us_per_vehicle_profiler_on"]
    bare64_on = rows["bare mj_step, 64-vehicle model"]["substep_us_per_vehicle_profiler_on"]
    result = {
        "machine": f"{platform.machine()} {os.cpu_count()} cores, Python {platform.python_version()}",
        "steps": steps,
        "rows": rows,
        "physics_substeps": n_sub,
        "bare_mujoco_per_env_step_us": {"1-vehicle model": bare1 * n_sub, "64-vehicle model": bare64 * n_sub},
        "bare_mujoco_per_env_step_us_profiler_on": {
            "1-vehicle model": bare1_on * n_sub,
            "64-vehicle model": bare64_on * n_sub,
        },
    }
    hopper = rows.get("Gymnasium Hopper-v5 (reference)", {}).get("steps_per_s")
    v64 = rows["native vector env, 64 envs"]
    result["ratios"] = {
        "single_over_hopper": single["steps_per_s"] / hopper if hopper else None,
        "vector64_over_single": v64["steps_per_s"] / single["steps_per_s"],
        "vector64_cost_over_bare_batched": v64["us_per_env_step"] / (bare64 * n_sub),
        "vector64_cost_over_bare_single_model": v64["us_per_env_step"] / (bare1 * n_sub),
        "vector64_cost_over_bare_batched_profiler_on": v64["us_per_env_step"] / (bare64_on * n_sub),
    }
    if args.json:
        print(json.dumps(result, indent=2))
        return result
    print(
        f"machine: {result['machine']}; {steps} env steps per row, each row in a fresh process, "
        f"best of {args.repeats} interleaved rounds"
    )
    print(f"| {'row':38s} | {'steps/s':>9s} | {'real-time x':>11s} | {'us/step':>8s} | {'peak MiB':>8s} |")
    print(f"|{'-' * 40}|{'-' * 11}:|{'-' * 13}:|{'-' * 10}:|{'-' * 10}:|")
    for name, r in rows.items():
        if "error" in r:
            print(f"| {name:38s} | {'n/a':>9s} | {'':>11s} | {'':>8s} | {'':>8s} |  {r['error'][:60]}")
        elif "steps_per_s" in r:
            print(
                f"| {name:38s} | {r['steps_per_s']:9.0f} | {r['real_time_factor']:11.0f} | "
                f"{1e6 / r['steps_per_s']:8.1f} | {r['peak_rss_mib']:8.0f} |"
            )
        else:
            us = r["substep_us_per_vehicle"]
            print(
                f"| {name:38s} | {1e6 / (us * n_sub):9.0f} | {1.0 / (us * n_sub * 1e-6) / 30.0:11.0f} | "
                f"{us * n_sub:8.1f} | {r['peak_rss_mib']:8.0f} |"
            )
    q = result["ratios"]
    print(
        f"(bare mj_step rows: {n_sub} substeps = one env step, per vehicle, MuJoCo's profiler off as in the env; "
        f"on, as a plain mujoco.mj_step loop: {bare1_on * n_sub:.1f} and {bare64_on * n_sub:.1f} us)"
    )
    print(f"single env reset: {single['reset_ms']:.3f} ms; {single['resets']} resets in the single-env row")
    if q["single_over_hopper"]:
        print(f"single env / Hopper-v5: {q['single_over_hopper']:.2f}x")
    print(f"vector env (64) / single env: {q['vector64_over_single']:.2f}x")
    print(
        f"vector env (64) cost per env step: {v64['us_per_env_step']:.1f} us = "
        f"{q['vector64_cost_over_bare_batched']:.2f}x the bare MuJoCo cost of its substeps in the 64-vehicle model "
        f"({bare64 * n_sub:.1f} us), {q['vector64_cost_over_bare_single_model']:.2f}x in the one-vehicle model "
        f"({bare1 * n_sub:.1f} us); {q['vector64_cost_over_bare_batched_profiler_on']:.2f}x the 64-vehicle model's "
        "with the profiler on"
    )
    return result


if __name__ == "__main__":
    main()
