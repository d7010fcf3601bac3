"""Re-identify the plant's lateral-directional parameters on the campaign's flight logs: replay
the logged flights (:mod:`baselines.replay`) with candidate parameters and minimise the misfit of
their figures to the logs' (CMA-ES).

    python -m baselines.identify --budget 96 --seeds 2

Searched (each physically bounded; :data:`PARAMETERS`):

* the rudder's yaw moment and the yaw damping of the airframe (scales of the shipped
  :class:`~delfly_gym.plant.aero.AeroParams` values): with the firmware's attitude loop in the
  Paparazzi body frame they set how lightly damped the heading loop is;
* the open jet's lateral unsteadiness that does not scale with the tunnel speed
  (``lateral_gust_floor_mps``): the lateral drift and, where it is fast, the heading's real
  0.1-2 Hz motion (the replays fly the campaign's tuning-day tunnel,
  :data:`~delfly_gym.plant.tunnel.TUNING_DAYS_2016_07`, with this floor in place of its own: since
  0.5 the std of the jet's 2 s meander, ``lateral_gust_floor_time_s``);
* the flapping harmonic's roll moment arm (``rock_roll_arm_m``) and the autopilot board's rocking
  on its mount (``AhrsParams.mount_rocking_*``): the flap-frequency lines that the telemetry's
  snapshots alias into the heading and tilt spreads.

The misfit: the mean over every figure of every flight of ``min(((sim - log) / tolerance)^2,
9)`` (the validation's tolerances, :func:`baselines.replay.flight_quantities`; a figure a crashed
replay lacks counts 9), plus 5 per crashed replay. Each candidate replays every log ``seeds``
times (seeds ``first_seed`` ..); the best candidate, the command and the misfits are written to
``--out``. The values chosen are then set as the plant's defaults (documented in the README,
"Against real flights").
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import math
import multiprocessing
import os
import sys
import time
from collections.abc import Sequence
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path
from typing import Any

import numpy as np

from delfly_gym.plant.aero import AeroParams
from delfly_gym.plant.sensors import AhrsParams
from delfly_gym.plant.tunnel import TUNING_DAYS_2016_07

from .replay import FlightValidation, validate

# name: (start, lower bound, upper bound); searched linearly between the bounds (scaled to [0, 1]);
# the scales are relative to the shipped coefficients, so the start is the shipped plant
PARAMETERS: dict[str, tuple[float, float, float]] = {
    "rudder_scale": (1.0, 0.3, 1.5),
    "yaw_damping_scale": (1.0, 0.3, 2.0),
    "lateral_gust_floor_mps": (TUNING_DAYS_2016_07.lateral_gust_floor_mps, 0.0, 0.1),
    "rock_roll_arm_m": (0.063, 0.0, 0.12),
    "mount_rocking_roll_rad_per_n": (-0.17, -0.5, 0.1),
    "mount_rocking_yaw_rad_per_n": (0.20, -0.1, 0.4),
}
CRASH_PENALTY = 5.0
MAX_TERM = 9.0


def env_kwargs_of(values: dict[str, float], aero: AeroParams | None = None, ahrs: AhrsParams | None = None) -> dict:
    """The env arguments of a parameter set (relative to ``aero`` and ``ahrs``, default the
    shipped ones)."""
    aero = aero or AeroParams.fitted()
    ahrs = ahrs or AhrsParams()
    return {
        "aero": dataclasses.replace(
            aero,
            yaw_rudder_nm_per_mps2_rad=aero.yaw_rudder_nm_per_mps2_rad * values["rudder_scale"],
            yaw_damping_nms=aero.yaw_damping_nms * values["yaw_damping_scale"],
            yaw_damping_flap_nms_per_hz=aero.yaw_damping_flap_nms_per_hz * values["yaw_damping_scale"],
            rock_roll_arm_m=values["rock_roll_arm_m"],
        ),
        "ahrs": dataclasses.replace(
            ahrs,
            mount_rocking_roll_rad_per_n=values["mount_rocking_roll_rad_per_n"],
            mount_rocking_yaw_rad_per_n=values["mount_rocking_yaw_rad_per_n"],
        ),
        "lateral_gust_floor_mps": values["lateral_gust_floor_mps"],
    }


def misfit(validations: Sequence[FlightValidation]) -> float:
    """See the module docstring."""
    terms: list[float] = []
    crashes = 0.0
    for v in validations:
        crashes += v.crashes / max(len(v.replays), 1)
        for c in v.comparisons:
            if c.log is None or not c.tolerance:
                continue
            if c.sim_mean is None:
                terms.append(MAX_TERM)
            else:
                terms.append(min(((c.sim_mean - c.log) / c.tolerance) ** 2, MAX_TERM))
    return float(np.mean(terms)) + CRASH_PENALTY * crashes


def identify(
    log_paths: Sequence[str],
    budget: int,
    seeds: int,
    first_seed: int,
    workers: int,
    fixed: dict[str, float] | None = None,
    sigma0: float = 0.15,
) -> dict[str, Any]:
    """CMA-ES over :data:`PARAMETERS` (less those held at ``fixed`` values); returns the best
    values, their misfit and the history."""
    import cma

    fixed = dict(fixed or {})
    unknown = set(fixed) - set(PARAMETERS)
    if unknown:
        raise ValueError(f"fixed parameters must be among {sorted(PARAMETERS)}, got {sorted(unknown)}")
    names = [n for n in PARAMETERS if n not in fixed]

    def _values(z: np.ndarray) -> dict[str, float]:
        out = dict(fixed)
        for zi, name in zip(z, names, strict=True):
            _, lo, hi = PARAMETERS[name]
            out[name] = float(lo + (hi - lo) * min(max(float(zi), 0.0), 1.0))
        return {n: out[n] for n in PARAMETERS}

    z0 = [(PARAMETERS[n][0] - PARAMETERS[n][1]) / (PARAMETERS[n][2] - PARAMETERS[n][1]) for n in names]
    es = cma.CMAEvolutionStrategy(z0, sigma0, {"bounds": [0.0, 1.0], "seed": 1, "verbose": -9})
    history: list[dict[str, Any]] = []
    best: tuple[float, dict[str, float]] = (math.inf, _values(np.array(z0)))

    pool = ProcessPoolExecutor(max_workers=workers, mp_context=multiprocessing.get_context("spawn"))

    def evaluate(values: dict[str, float]) -> float:
        results = validate(
            log_paths, seeds=seeds, first_seed=first_seed, env_kwargs=env_kwargs_of(values), progress=False, pool=pool
        )
        return misfit(results)

    try:
        start = evaluate(best[1])
        best = (start, best[1])
        history.append({"values": best[1], "misfit": start})
        print(f"start: misfit {start:.3f} {best[1]}", flush=True)
        used = 1
        while used < budget:
            zs = es.ask()
            fs = []
            for z in zs:
                values = _values(np.asarray(z))
                f = evaluate(values)
                fs.append(f)
                history.append({"values": values, "misfit": f})
                if f < best[0]:
                    best = (f, values)
                used += 1
            es.tell(zs, fs)
            print(f"{used:4d} evaluations: best misfit {best[0]:.3f} {best[1]}", flush=True)
    finally:
        pool.shutdown()
    return {"best": best[1], "misfit": best[0], "start_misfit": start, "history": history}


def main(argv: Sequence[str] | None = None) -> int:
    from delfly_gym.flightlogs import shipped_log_paths

    parser = argparse.ArgumentParser(prog="python -m baselines.identify", description=__doc__.splitlines()[0])
    parser.add_argument("logs", nargs="*", help="Paparazzi .log files (default: the shipped five)")
    parser.add_argument("--budget", type=int, default=96, help="candidate parameter sets (default 96)")
    parser.add_argument("--seeds", type=int, default=2, help="replays per log and candidate (default 2)")
    parser.add_argument("--first-seed", type=int, default=100, help="first replay seed (default 100)")
    parser.add_argument("--workers", type=int, default=os.cpu_count() or 1)
    parser.add_argument("--out", type=Path, default=Path("results/identify"))
    parser.add_argument(
        "--fix", action="append", default=[], metavar="NAME=VALUE", help="hold a parameter at a value (repeatable)"
    )
    args = parser.parse_args(argv)
    if args.budget < 1 or args.seeds < 1:
        parser.error("--budget and --seeds must be >= 1")
    fixed = {}
    for item in args.fix:
        name, sep, value = item.partition("=")
        try:
            fixed[name] = float(value)
        except ValueError:
            parser.error(f"--fix takes NAME=VALUE, got {item!r}")
        if not sep or name not in PARAMETERS:
            parser.error(f"--fix takes NAME=VALUE with NAME among {sorted(PARAMETERS)}, got {item!r}")
    paths = [str(p) for p in (args.logs or shipped_log_paths())]
    t0 = time.perf_counter()
    result = identify(paths, args.budget, args.seeds, args.first_seed, args.workers, fixed)
    result["command"] = "python -m baselines.identify " + " ".join(argv if argv is not None else sys.argv[1:])
    result["wall_time_s"] = time.perf_counter() - t0
    args.out.mkdir(parents=True, exist_ok=True)
    (args.out / "identify.json").write_text(json.dumps(result, indent=2) + "\n")
    print(json.dumps({"best": result["best"], "misfit": result["misfit"]}, indent=2))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
