"""Trajectory digests of the single and the vector env: a refactoring's proof of no change.

Flies a fixed set of seeded cases (single env and native vector env; nominal and
domain-randomised; random actions that end episodes early and the paper's cascade that holds
the vehicle; both auto-reset modes; several tunnel speeds) and prints a SHA-256 of every
observation, reward, termination, truncation and the true-state info of each case. The test
``tests/test_digest.py`` compares them with ``tests/data/trajectory_digests.json``; after an
intended change of the physics or the task, re-record them with
``python scripts/digest.py --write tests/data/trajectory_digests.json`` and say why in the
commit.

    python scripts/digest.py            # print the digests as JSON
    python scripts/digest.py --check tests/data/trajectory_digests.json
"""

from __future__ import annotations

import argparse
import hashlib
import json
import sys
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np

import delfly_gym  # noqa: F401  (registers the env)
from baselines import CascadeController
from delfly_gym import ENV_ID

INFO_KEYS = ("position_error_m", "velocity_mps", "attitude_deg", "battery_voltage_v", "flap_frequency_hz", "sim_time_s")


def _update(h: Any, *arrays: Any) -> None:
    for a in arrays:
        h.update(np.ascontiguousarray(np.asarray(a, dtype=np.float64)).tobytes())


def single_case(steps: int, seed: int, controller: str, **kwargs: Any) -> str:
    """Digest of ``steps`` steps of the single env (reset on every episode end, seed + k)."""
    env = gym.make(ENV_ID, **kwargs)
    h = hashlib.sha256()
    rng = np.random.default_rng(seed)
    cascade = CascadeController(env) if controller == "cascade" else None
    obs, info = env.reset(seed=seed)
    episode = 0
    _update(h, obs, *(info[k] for k in INFO_KEYS))
    for _ in range(steps):
        if cascade is None:
            action = rng.uniform(-1.0, 1.0, 3).astype(np.float32)
        else:
            action, _ = cascade.predict(obs)
        obs, reward, terminated, truncated, info = env.step(action)
        _update(h, obs, reward, terminated, truncated, *(info[k] for k in INFO_KEYS))
        _update(h, list(info["reward_terms"].values()))
        if terminated or truncated:
            episode += 1
            obs, info = env.reset(seed=seed + 1000 * episode)
            if cascade is not None:
                cascade.reset()
            _update(h, obs)
    env.close()
    return h.hexdigest()


def vector_case(steps: int, seed: int, num_envs: int, controller: str, mode: str, **kwargs: Any) -> str:
    """Digest of ``steps`` steps of the native vector env (auto-reset ``mode``)."""
    env = gym.make_vec(
        ENV_ID, num_envs=num_envs, vectorization_mode="vector_entry_point", autoreset_mode=mode, **kwargs
    )
    h = hashlib.sha256()
    rng = np.random.default_rng(seed)
    cascade = CascadeController(env) if controller == "cascade" else None
    obs, info = env.reset(seed=seed)
    _update(h, obs, *(info[k] for k in INFO_KEYS))
    starts = np.ones(num_envs, dtype=bool)
    for _ in range(steps):
        if cascade is None:
            actions = rng.uniform(-1.0, 1.0, (num_envs, 3)).astype(np.float32)
        else:
            actions, _ = cascade.predict(obs, episode_start=starts)
        obs, reward, terminated, truncated, info = env.step(actions)
        _update(h, obs, reward, terminated, truncated, *(info[k] for k in INFO_KEYS))
        _update(h, *info["reward_terms"].values())
        starts = terminated | truncated
        if "final_obs" in info:
            for i in np.flatnonzero(info["_final_obs"]).tolist():
                _update(h, info["final_obs"][i])
    env.close()
    return h.hexdigest()


CASES: dict[str, tuple[Any, dict[str, Any]]] = {
    "single_random_1.2": (single_case, {"steps": 600, "seed": 3, "controller": "random", "wind_speed_mps": 1.2}),
    "single_cascade_0.8": (single_case, {"steps": 900, "seed": 5, "controller": "cascade", "wind_speed_mps": 0.8}),
    "single_cascade_2.4_dr": (
        single_case,
        {"steps": 900, "seed": 7, "controller": "cascade", "wind_speed_mps": 2.4, "domain_randomization": 1.0},
    ),
    "single_random_2.0_dr": (
        single_case,
        {"steps": 600, "seed": 9, "controller": "random", "wind_speed_mps": 2.0, "domain_randomization": 1.0},
    ),
    "vector_random_next_1.2": (
        vector_case,
        {"steps": 600, "seed": 11, "num_envs": 5, "controller": "random", "mode": "NextStep", "wind_speed_mps": 1.2},
    ),
    "vector_cascade_same_2.0_dr": (
        vector_case,
        {
            "steps": 900,
            "seed": 13,
            "num_envs": 4,
            "controller": "cascade",
            "mode": "SameStep",
            "wind_speed_mps": 2.0,
            "domain_randomization": 1.0,
        },
    ),
    "vector_random_same_0.8_dr": (
        vector_case,
        {
            "steps": 600,
            "seed": 17,
            "num_envs": 6,
            "controller": "random",
            "mode": "SameStep",
            "wind_speed_mps": 0.8,
            "domain_randomization": 1.0,
        },
    ),
    "vector_cascade_next_1.2_short_episodes": (
        vector_case,
        {
            "steps": 900,
            "seed": 19,
            "num_envs": 3,
            "controller": "cascade",
            "mode": "NextStep",
            "wind_speed_mps": 1.2,
            "episode_duration_s": 7.0,
        },
    ),
}


def versions() -> dict[str, str]:
    """The numerical libraries a digest depends on (another MuJoCo or numpy may round
    differently: the digests are compared only where these match)."""
    import mujoco
    import numba

    return {"mujoco": mujoco.__version__, "numpy": np.__version__, "numba": numba.__version__}


def digests(names: list[str] | None = None) -> dict[str, str]:
    """The digest of every case (or of ``names``)."""
    out = {}
    for name in names or list(CASES):
        fn, kwargs = CASES[name]
        out[name] = fn(**kwargs)
    return out


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    group = parser.add_mutually_exclusive_group()
    group.add_argument("--write", type=Path, help="write the digests to this JSON file")
    group.add_argument("--check", type=Path, help="compare with this JSON file; exit 1 on a difference")
    args = parser.parse_args(argv)
    found = digests()
    if args.check:
        recorded = json.loads(args.check.read_text())
        if recorded["versions"] != versions():
            print(f"note: recorded with {recorded['versions']}, running {versions()}")
        bad = [k for k in CASES if recorded["digests"].get(k) != found[k]]
        for k in CASES:
            print(f"{'ok  ' if k not in bad else 'DIFF'} {k}")
        return 1 if bad else 0
    text = json.dumps({"versions": versions(), "digests": found}, indent=2) + "\n"
    if args.write:
        args.write.parent.mkdir(parents=True, exist_ok=True)
        args.write.write_text(text)
    print(text, end="")
    return 0


if __name__ == "__main__":
    sys.exit(main())
