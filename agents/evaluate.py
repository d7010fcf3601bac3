"""Fly controllers in ``DelFly-PositionHold-v0`` and set their figures beside the paper's.

    python -m agents.evaluate                       # paper's cascade, tuned cascade, shipped policy
    python -m agents.evaluate -c baseline           # the paper's cascade alone (calibration check)
    python -m agents.evaluate -c baseline -c tuned -c runs/ppo/model.zip --episodes 10
    python -m agents.evaluate --speeds 1.2 --episodes 3 --no-extra

Prints the steady-state table (rms x/y/z, PIV-ready share, mean attitude, with the paper's
values beside them; for the baseline also whether each row meets the calibration targets) and
the competition table (each controller's PIV-ready lead over the paper's cascade); writes
``evaluation.json`` / ``evaluation.csv`` and the figures (steady-state traces per controller
and speed, every controller's traces of the same flight side by side, baseline-vs-policy bars,
step response and throttle creep at 1.2 m/s) into ``--out``.
"""

from __future__ import annotations

import argparse
import functools
import math
import shlex
import sys
import tempfile
import time
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np

from baselines import CascadeController, tuned_cascade
from delfly_gym import ENV_ID
from delfly_gym.evaluation import (
    DEFAULT_DURATION_S,
    DEFAULT_SETTLE_S,
    EVALUATION_SEED,
    PAPER_SPEEDS_MPS,
    ControllerFactory,
    Evaluation,
    FlightRecord,
    evaluate,
    fly_episode,
    format_comparison,
    format_table,
    save_results,
)
from delfly_gym.evaluation.report import write_report
from delfly_gym.plant.config import PlantConfig
from delfly_gym.plant.overrides import add_set_argument, plant_overrides
from delfly_gym.plant.turbulence import tunnel_turbulence_intensity

from .policy import SHIPPED_POLICY, load_policy, load_shipped_policy, shipped_policies

BASELINE_NAMES = ("baseline", "paper", "cascade")
TUNED_NAMES = ("tuned", "tuned-cascade")
SHIPPED_NAMES = ("policy", "shipped", "pretrained")
STEP_SCHEDULE = ((40.0, (0.2, 0.0, 0.0)), (60.0, (0.2, 0.2, 0.0)), (80.0, (0.2, 0.2, -0.2)), (100.0, (0.0, 0.0, 0.0)))
STEP_FLIGHT_S = 120.0
CREEP_FLIGHT_S = 180.0


def controller_factory(spec: str) -> tuple[str, ControllerFactory]:
    """A (name, factory) for ``baseline``, ``tuned``, ``policy`` (or a shipped policy's name), the
    path of a saved SB3 model / run directory, or ``package.module:factory``."""
    if spec.lower() in BASELINE_NAMES:
        return "paper cascade", CascadeController
    if spec.lower() in TUNED_NAMES:
        return "tuned cascade", tuned_cascade
    if spec.lower() in SHIPPED_NAMES or spec in shipped_policies():
        name = SHIPPED_POLICY if spec.lower() in SHIPPED_NAMES else spec
        return f"{name} (shipped)", functools.partial(load_shipped_policy, name=name)
    path = Path(spec)
    if ":" in spec and not path.exists():
        return spec, imported_factory(spec)
    env = gym.make(ENV_ID)
    try:
        load_policy(path, env)  # fail early, with a readable message, before any flying
    finally:
        env.close()
    return path.stem if path.suffix else path.name, functools.partial(load_policy, path)


def imported_factory(spec: str) -> ControllerFactory:
    """The ``factory`` named by ``package.module:factory`` (``env -> controller``, the
    controller with the baseline's ``reset()`` / ``predict(obs, state, episode_start,
    deterministic)``), imported and tried once on a single env so that a wrong name or a
    factory that fails says so before any flying. Importing runs the module's code: name only
    modules you trust."""
    import importlib

    module_name, _, attr = spec.partition(":")
    if not module_name or not attr:
        raise ValueError(f"a controller given as module:factory needs both parts, got {spec!r}")
    try:
        module = importlib.import_module(module_name)
    except ImportError as exc:
        raise ValueError(f"cannot import {module_name!r} for controller {spec!r}: {exc}") from exc
    factory = module
    for part in attr.split("."):
        factory = getattr(factory, part, None)
        if factory is None:
            raise ValueError(f"{module_name!r} has no {attr!r} (controller {spec!r})")
    if not callable(factory):
        raise ValueError(f"controller {spec!r} is not callable (a factory env -> controller)")
    env = gym.make(ENV_ID)
    try:
        controller = factory(env)
    except Exception as exc:
        raise ValueError(f"controller factory {spec!r} failed on an env: {type(exc).__name__}: {exc}") from exc
    finally:
        env.close()
    for method in ("reset", "predict"):
        if not callable(getattr(controller, method, None)):
            raise ValueError(
                f"controller factory {spec!r} returned {type(controller).__name__}, which has no {method}()"
            )
    return factory


def check_conditions(args: argparse.Namespace, env_kwargs: dict[str, Any]) -> None:
    """The robustness options checked before any flying: the outage against the scored window,
    the env settings by the plant's own configuration checks at each speed."""
    if args.tracking_outage is not None and not (math.isfinite(args.tracking_outage) and args.tracking_outage > 0):
        raise ValueError(f"--tracking-outage must be > 0 s, got {args.tracking_outage}")
    if args.tracking_outage is not None and args.tracking_outage >= args.duration / 2:
        raise ValueError(f"--tracking-outage must end inside the scored window (< {args.duration / 2:g} s)")
    if args.turbulence_scale is not None and not (math.isfinite(args.turbulence_scale) and args.turbulence_scale >= 0):
        raise ValueError(f"--turbulence-scale must be a number >= 0, got {args.turbulence_scale}")
    for v in args.speeds:
        kwargs = dict(env_kwargs)
        if args.turbulence_scale is not None:
            kwargs["turbulence_intensity"] = args.turbulence_scale * tunnel_turbulence_intensity(float(v))
        PlantConfig(wind_speed_mps=float(v), **kwargs)


def describe_conditions(args: argparse.Namespace) -> str:
    """The non-nominal flight conditions asked for, in words (empty: nominal)."""
    parts = []
    if args.tracking_outage is not None:
        parts.append(f"tracking outage {args.tracking_outage:g} s mid-window")
    if args.sensor_noise is not None:
        parts.append(f"sensor noise x{args.sensor_noise:g}")
    if args.latency_scale is not None:
        parts.append(f"link latency x{args.latency_scale:g}")
    if args.turbulence_scale is not None:
        parts.append(f"turbulence x{args.turbulence_scale:g}")
    parts += [f"plant {x}" for x in getattr(args, "set", None) or []]
    return ", ".join(parts)


def evaluate_in_conditions(
    factory: ControllerFactory,
    name: str,
    speeds: Sequence[float],
    env_kwargs: dict[str, Any],
    turbulence_scale: float | None,
    flights: dict[str, Any],
) -> Evaluation:
    """:func:`~delfly_gym.evaluation.evaluate` with ``env_kwargs``; with a turbulence scale,
    each speed flies with that multiple of its calibrated turbulence intensity (one evaluation
    per speed, merged)."""
    if turbulence_scale is None:
        return evaluate(factory, wind_speeds_mps=speeds, env_kwargs=env_kwargs, name=name, **flights)
    parts = []
    for v in speeds:
        ti = turbulence_scale * tunnel_turbulence_intensity(float(v))
        kwargs = {**env_kwargs, "turbulence_intensity": ti}
        parts.append(evaluate(factory, wind_speeds_mps=[v], env_kwargs=kwargs, name=name, **flights))
    settings = {**parts[0].settings, "turbulence_scale": turbulence_scale}
    settings["env_kwargs"] = {k: v for k, v in settings["env_kwargs"].items() if k != "turbulence_intensity"}
    return Evaluation(name=name, settings=settings, speeds=[s for part in parts for s in part.speeds])


def step_metrics(record: FlightRecord, t_step_s: float, axis: int, amplitude_m: float, start_m: float) -> dict:
    """Rise time (10 to 90 % of the step) and overshoot (%) of one set-point step."""
    t = record.time_s
    pos = record.error_m[:, axis] + record.set_point_m[:, axis]
    after = t >= t_step_s
    frac = (pos[after] - start_m) / amplitude_m
    ta = t[after] - t_step_s
    i10 = np.flatnonzero(frac >= 0.1)
    i90 = np.flatnonzero(frac >= 0.9)
    rise = float(ta[i90[0]] - ta[i10[0]]) if len(i10) and len(i90) else float("nan")
    window = ta < 20.0
    overshoot = float(max(0.0, frac[window].max() - 1.0) * 100.0) if window.any() else float("nan")
    return {"rise_time_s": rise, "overshoot_pct": overshoot}


def step_response(factory: ControllerFactory, seed: int, env_kwargs: dict[str, Any]) -> tuple[FlightRecord, list]:
    """The paper's step-response test at 1.2 m/s: steps of 0.2 m in x, y and z (up), then back."""
    env = gym.make(ENV_ID, wind_speed_mps=1.2, episode_duration_s=STEP_FLIGHT_S, **env_kwargs)
    rec = fly_episode(env, factory(env), seed, settle_s=0.0, set_point_schedule=STEP_SCHEDULE)
    env.close()
    steps = [("x", 0, 0.2), ("y", 1, 0.2), ("z (up)", 2, -0.2)]  # the first three entries of the schedule
    return rec, [
        (name, step_metrics(rec, STEP_SCHEDULE[k][0], axis, amplitude, 0.0))
        for k, (name, axis, amplitude) in enumerate(steps)
    ]


def throttle_creep(factory: ControllerFactory, seed: int, env_kwargs: dict[str, Any]) -> FlightRecord:
    """A 3-minute hold at 1.2 m/s with the battery sagging."""
    env = gym.make(ENV_ID, wind_speed_mps=1.2, episode_duration_s=CREEP_FLIGHT_S, **env_kwargs)
    rec = fly_episode(env, factory(env), seed, settle_s=DEFAULT_SETTLE_S)
    env.close()
    return rec


def parse_args(argv: Sequence[str] | None = None) -> argparse.Namespace:
    p = argparse.ArgumentParser(
        prog="python -m agents.evaluate", description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    p.add_argument(
        "-c",
        "--controller",
        action="append",
        help="'baseline' (the paper's cascade), 'tuned' (the cascade with simulator-tuned gains), 'policy' "
        "(the shipped pretrained policy, or a shipped policy's name), a saved SB3 model / run directory, or "
        "package.module:factory (any factory env -> controller with reset() and predict(); importing runs its code); "
        "repeat to compare (default: baseline, tuned and policy)",
    )
    p.add_argument("--speeds", type=float, nargs="+", default=list(PAPER_SPEEDS_MPS), help="tunnel speeds, m/s")
    p.add_argument("--episodes", type=int, default=10, help="seeded episodes per speed (default 10)")
    p.add_argument("--seed", type=int, default=EVALUATION_SEED, help=f"first episode seed (default {EVALUATION_SEED})")
    p.add_argument("--settle", type=float, default=DEFAULT_SETTLE_S, help="unscored lead-in per episode, s")
    p.add_argument("--duration", type=float, default=DEFAULT_DURATION_S, help="scored time per episode, s")
    p.add_argument(
        "--randomize", type=float, default=0.0, help="domain-randomisation scale of the airframes (default 0: off)"
    )
    p.add_argument(
        "--tracking-outage",
        type=float,
        default=None,
        metavar="SECONDS",
        help="silence the tracking link this long from the middle of each scored window (a robustness check)",
    )
    p.add_argument("--sensor-noise", type=float, default=None, help="scale of every sensor's noise (default 1)")
    p.add_argument("--latency-scale", type=float, default=None, help="scale of the link's network delay (default 1)")
    p.add_argument(
        "--turbulence-scale",
        type=float,
        default=None,
        help="multiply the tunnel's calibrated turbulence intensity at each speed (default 1)",
    )
    p.add_argument(
        "--workers",
        type=int,
        default=1,
        help="processes to split the tunnel speeds over (default 1: each speed's episodes fly as one batch in "
        "this process, which is faster on 2 cores than spawning workers)",
    )
    p.add_argument(
        "--out",
        default=None,
        help="output directory (JSON, CSV, PNG); default a new folder results/evaluation/<date-time> per run",
    )
    p.add_argument("--overwrite", action="store_true", help="write into an --out that already holds an evaluation")
    p.add_argument("--no-plots", action="store_true", help="write no figures")
    p.add_argument("--no-extra", action="store_true", help="skip the step-response and throttle-creep flights")
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    p.add_argument(
        "--video",
        action="store_true",
        help="also write videos/: an MP4 of the first seed's flight (10 s after settling) per controller and "
        "speed, the paper's cascade and the others side by side, and a small GIF of that",
    )
    add_set_argument(p)
    p.add_argument("--video-camera", default="track", help="camera of the videos: track, side, behind or wide")
    p.add_argument("--video-seconds", type=float, default=10.0, help="length of each video after settling (s)")
    return p.parse_args(argv)


def write_videos(
    controllers: Sequence[tuple[str, ControllerFactory]],
    speeds: Sequence[float],
    seed: int,
    settle_s: float,
    env_kwargs: dict[str, Any],
    out: Path,
    camera: str = "track",
    length_s: float = 10.0,
) -> list[Path]:
    """The videos of ``--video`` (see :mod:`delfly_gym.video`): per controller and speed the
    same seeded flight, then per speed every controller side by side (MP4, and a half-size GIF
    of its first 4 s)."""
    from delfly_gym.video import record_flight, side_by_side, write_video

    written = []
    for v in speeds:
        clips = []
        for name, factory in controllers:
            frames = record_flight(
                factory, v, seed, start_s=settle_s, length_s=length_s, camera=camera, label=name, env_kwargs=env_kwargs
            )
            written.append(write_video(frames, out / "videos" / f"{_slug(name)}_{v:.1f}.mp4"))
            clips.append(frames)
        if len(clips) > 1:
            both = side_by_side(*clips)
            written.append(write_video(both, out / "videos" / f"side_by_side_{v:.1f}.mp4"))
            small = both[: int(4 * 30) : 2, ::2, ::2]  # 4 s at 15 frames/s, half the size
            written.append(write_video(small, out / "videos" / f"side_by_side_{v:.1f}.gif", fps=15))
    return written


def _slug(name: str) -> str:
    """A file-name part without spaces or parentheses."""
    return "".join(c if c.isalnum() or c in "._-" else "_" for c in name).strip("_")


def new_run_folder(root: Path) -> Path:
    """A folder name under ``root`` for this run: its date and time (a suffix if taken)."""
    stamp = time.strftime("%Y%m%d-%H%M%S")
    path, k = root / stamp, 1
    while path.exists():
        k += 1
        path = root / f"{stamp}-{k}"
    return path


def check_controllers(
    controllers: Sequence[tuple[str, ControllerFactory]], speeds: Sequence[float], env_kwargs: dict[str, Any]
) -> None:
    """Build each controller once per tunnel speed, as the evaluation builds it (for the
    :class:`~delfly_gym.evaluation.BatchEnvView` of that speed's vector env): a controller that
    refuses a speed (the cascades outside 0.7-2.6 m/s) raises ``ValueError`` naming it and the
    speed before anything flies."""
    from delfly_gym import ENV_ID
    from delfly_gym.evaluation.rollout import BatchEnvView
    from delfly_gym.evaluation.runner import make_batch_env

    for v in speeds:
        venv = make_batch_env(ENV_ID, 1, {**env_kwargs, "wind_speed_mps": float(v)})
        try:
            for name, factory in controllers:
                try:
                    factory(BatchEnvView(venv))
                except ValueError as exc:
                    raise ValueError(f"{name} cannot be built for {float(v):g} m/s: {exc}") from exc
        finally:
            venv.close()


def main(argv: Sequence[str] | None = None) -> int:
    args = parse_args(argv)
    if args.episodes < 1:
        print("error: --episodes must be >= 1", file=sys.stderr)
        return 2
    from delfly_gym.plant.mjcf import CAMERAS

    if args.video_camera not in CAMERAS:
        print(f"error: --video-camera must be one of {list(CAMERAS)}, got {args.video_camera!r}", file=sys.stderr)
        return 2
    if not 0.1 <= args.video_seconds <= 600.0:
        print(f"error: --video-seconds must be in [0.1, 600], got {args.video_seconds}", file=sys.stderr)
        return 2
    specs = args.controller or (["baseline", "tuned", "policy"] if shipped_policies() else ["baseline"])
    try:
        controllers = [controller_factory(s) for s in specs]
    except ValueError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    env_kwargs: dict[str, Any] = {"domain_randomization": args.randomize} if args.randomize else {}
    if args.sensor_noise is not None:
        env_kwargs["sensor_noise"] = args.sensor_noise
    if args.latency_scale is not None:
        env_kwargs["link_latency_scale"] = args.latency_scale
    try:
        env_kwargs.update(plant_overrides(args.set))
    except ValueError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    conditions = describe_conditions(args)
    try:
        check_conditions(args, env_kwargs)
    except ValueError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    try:  # every controller takes every speed: refused now, not after the others have flown
        check_controllers(controllers, args.speeds, env_kwargs)
    except ValueError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    out = Path(args.out) if args.out else new_run_folder(Path("results/evaluation"))
    if (out / "evaluation.json").exists() and not args.overwrite:
        print(f"error: {out} already holds an evaluation; pass --overwrite or another --out", file=sys.stderr)
        return 2
    try:  # before flying anything: an unwritable --out would lose the whole evaluation
        out.mkdir(parents=True, exist_ok=True)
        with tempfile.TemporaryFile(dir=out):
            pass
    except OSError as exc:
        print(f"error: --out {out} is not a writable folder ({exc.strerror or exc})", file=sys.stderr)
        return 2
    t0 = time.perf_counter()
    evaluations: list[Evaluation] = []
    flights = {"episodes": args.episodes, "seed": args.seed, "settle_s": args.settle, "duration_s": args.duration}
    flights |= {"workers": max(1, args.workers), "progress": not args.no_progress}
    flights["tracking_outage_s"] = args.tracking_outage
    for name, factory in controllers:
        evaluations.append(
            evaluate_in_conditions(factory, name, args.speeds, env_kwargs, args.turbulence_scale, flights)
        )
    has_baseline = any(n == "paper cascade" for n, _ in controllers)
    print()
    print(
        f"Steady state, {args.episodes} episodes x {args.duration:.0f} s per speed after {args.settle:.0f} s "
        f"settling, seeds {args.seed}..{args.seed + args.episodes - 1}"
        + (f", domain randomisation {args.randomize:g}" if args.randomize else "")
        + (f", {conditions}" if conditions else "")
    )
    print(format_table(evaluations, check_calibration=has_baseline and not args.randomize and not conditions))
    if has_baseline and len(evaluations) > 1:
        print("\nPIV-ready share against the paper's cascade")
        print(format_comparison(evaluations))
    jpath, cpath = save_results(evaluations, out)
    media: list[Path] = []
    print(f"\nwrote {jpath} and {cpath}")

    if not args.no_plots:
        from delfly_gym.plots import comparison_figure, steady_state_figure, trace_comparison_figure

        figs = []
        for ev in evaluations:
            for s in ev.speeds:
                if s.records:
                    slug = _slug(ev.name)
                    figs.append(
                        steady_state_figure(
                            s.records[0], out / f"steady_state_{slug}_{s.wind_speed_mps:.1f}.png", name=ev.name
                        )
                    )
        figs.append(comparison_figure(evaluations, out / "comparison.png"))
        if len(evaluations) > 1:
            for k, v in enumerate(evaluations[0].speeds):
                flights = [(ev.name, ev.speeds[k].records[0]) for ev in evaluations if ev.speeds[k].records]
                if len(flights) > 1:
                    figs.append(trace_comparison_figure(flights, out / f"traces_{v.wind_speed_mps:.1f}.png"))
        print("figures: " + ", ".join(str(f) for f in figs))
        media += figs
    notes: list[str] = []  # the step-response and creep figures, for the report too
    if not args.no_extra:
        from delfly_gym.plots import step_response_figure, throttle_creep_figure, throttle_trend

        for name, factory in controllers:
            slug = _slug(name)
            rec, metrics = step_response(factory, args.seed, env_kwargs)
            line = "; ".join(
                f"{axis}: rise {m['rise_time_s']:.1f} s, overshoot {m['overshoot_pct']:.0f} %" for axis, m in metrics
            )
            notes.append(f"{name}, 0.2 m set-point steps at 1.2 m/s: {line} (paper: rise 3-6 s, slight overshoot)")
            print("\n" + notes[-1])
            creep = throttle_creep(factory, args.seed, env_kwargs)
            slope, drop = throttle_trend(creep, DEFAULT_SETTLE_S)
            notes.append(
                f"{name}, 3-minute hold at 1.2 m/s: throttle {slope:+.2f} %/min while the battery sags "
                f"{drop:.2f} V (paper: throttle creeps up)"
            )
            print(notes[-1])
            if not args.no_plots:
                extra = [
                    step_response_figure(rec, out / f"step_response_{slug}.png", name=name),
                    throttle_creep_figure(creep, out / f"throttle_creep_{slug}.png", name=name),
                ]
                media += extra
                print("figures: " + ", ".join(str(f) for f in extra))
    if args.video:
        videos = write_videos(
            controllers,
            args.speeds,
            args.seed,
            args.settle,
            env_kwargs,
            out,
            camera=args.video_camera,
            length_s=args.video_seconds,
        )
        print("videos: " + ", ".join(str(v) for v in videos))
        media += [v for v in videos if v.suffix == ".mp4"]
    words = list(sys.argv[1:] if argv is None else argv)
    report = write_report(out, evaluations, shlex.join(["python", "-m", "agents.evaluate", *words]), media, notes=notes)
    print(f"report: {report}")
    print(f"\nevaluation took {time.perf_counter() - t0:.0f} s")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
