"""Speed of the env on this machine: ``python scripts/benchmark.py [--steps N] [--json]``.

Prints env steps per second (random actions, resets included, every disturbance on), the reset
time, the bare MuJoCo cost of the physics substeps of one env step, and Gymnasium's Hopper-v5 as
a reference measured in the same run.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import resource
import time

import gymnasium as gym
import mujoco

import delfly_gym


def env_steps_per_s(env: gym.Env, steps: int, seed: int = 0) -> float:
    env.reset(seed=seed)
    env.action_space.seed(seed)
    for _ in range(200):  # warm-up: compilation and caches
        _, _, te, tr, _ = env.step(env.action_space.sample())
        if te or tr:
            env.reset()
    actions = [env.action_space.sample() for _ in range(steps)]
    t0 = time.perf_counter()
    for a in actions:
        _, _, te, tr, _ = env.step(a)
        if te or tr:
            env.reset()
    return steps / (time.perf_counter() - t0)


def reset_time_s(env: gym.Env, n: int = 500) -> float:
    t0 = time.perf_counter()
    for i in range(n):
        env.reset(seed=i)
    return (time.perf_counter() - t0) / n


def bare_mujoco_substep_s(env: gym.Env, n: int = 50_000) -> float:
    sim = env.unwrapped.sim
    model = sim.model
    data = mujoco.MjData(model)
    data.qpos[:] = sim.data.qpos
    t0 = time.perf_counter()
    mujoco.mj_step(model, data, nstep=n)
    return (time.perf_counter() - t0) / n


def main(argv: list[str] | None = None) -> dict:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--steps", type=int, default=20_000)
    parser.add_argument("--json", action="store_true")
    parser.add_argument("--no-hopper", action="store_true", help="skip the Hopper-v5 reference")
    args = parser.parse_args(argv)

    env = gym.make(delfly_gym.ENV_ID)
    sps = env_steps_per_s(env, args.steps)
    reset_s = reset_time_s(env)
    substep_s = bare_mujoco_substep_s(env)
    n_sub = env.unwrapped.config.physics_substeps
    control_dt = env.unwrapped.config.control_dt_s
    result = {
        "machine": f"{platform.machine()} {os.cpu_count()} cores, {platform.python_version()}",
        "delfly_steps_per_s": sps,
        "delfly_real_time_factor": sps * control_dt,
        "delfly_reset_ms": reset_s * 1e3,
        "mujoco_substep_us": substep_s * 1e6,
        "mujoco_per_env_step_us": substep_s * n_sub * 1e6,
        "env_step_us": 1e6 / sps,
        "physics_substeps": n_sub,
    }
    if not args.no_hopper:
        try:
            hopper = gym.make("Hopper-v5")
            result["hopper_v5_steps_per_s"] = env_steps_per_s(hopper, args.steps)
        except Exception as exc:  # gymnasium[mujoco] missing
            result["hopper_v5_steps_per_s"] = None
            result["hopper_error"] = str(exc)
    result["peak_rss_mib"] = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
    if args.json:
        print(json.dumps(result, indent=2))
    else:
        print(f"machine: {result['machine']}")
        print(f"{'':38s}{'steps/s':>10s}{'real-time x':>13s}")
        print(f"{'DelFly-PositionHold-v0 (1 env)':38s}{sps:10.0f}{sps * control_dt:13.0f}")
        if result.get("hopper_v5_steps_per_s"):
            h = result["hopper_v5_steps_per_s"]
            print(f"{'Gymnasium Hopper-v5 (reference)':38s}{h:10.0f}{h * 0.008:13.0f}")
        print(
            f"env step: {result['env_step_us']:.1f} us, of which bare MuJoCo {n_sub} x "
            f"{result['mujoco_substep_us']:.2f} us = {result['mujoco_per_env_step_us']:.1f} us"
        )
        print(f"reset: {result['delfly_reset_ms']:.3f} ms; peak memory {result['peak_rss_mib']:.0f} MiB")
    return result


if __name__ == "__main__":
    main()
