"""One evaluation code path for every controller: fly seeded episodes, score them the paper's way
and set the result beside the paper's steady-state table.

A controller is anything with ``reset()`` and an SB3-style
``predict(observation, state=None, episode_start=None, deterministic=True) -> (action, state)``:
the paper's cascade (``baselines.CascadeController``), a loaded SB3 model
(``agents.load_policy``), or your own. :func:`evaluate` takes a *factory* ``env -> controller``
so that every episode gets a controller built for the env it flies (its tunnel speed).

Each episode: reset with seed ``seed + i`` (the same seeds at every tunnel speed and for every
controller: common random numbers), fly ``settle_s`` (the semi-adaptation and the approach to
the set-point), then score the next ``duration_s`` with :func:`delfly_gym.metrics.score_flight`
on the *true* position error. A terminated episode (out of the test section, attitude out of
the envelope, numerical blow-up, empty battery) counts as a crash and is scored on what it flew.
"""

from __future__ import annotations

import csv
import json
import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Protocol

import gymnasium as gym
import numpy as np

from . import ENV_ID
from .metrics import FlightScore, piv_ready_forward, score_flight
from .paper import PAPER
from .parallel import run_jobs

PAPER_SPEEDS_MPS = (0.8, 1.2, 2.0, 2.4)
DEFAULT_SETTLE_S = 30.0
DEFAULT_DURATION_S = 120.0
# First evaluation seed: far from the small seeds that training and tuning runs use.
EVALUATION_SEED = 1_000_000
# The calibration tolerances of the baseline against the paper (issue 3 / README).
RMS_TOLERANCE_REL = 0.35
RMS_TOLERANCE_MM = 5.0
PIV_TOLERANCE_POINTS = 0.15
PIV_HIGH_SPEED_MAX = 0.15
PITCH_TOLERANCE_DEG = 2.0


class Controller(Protocol):
    """What :func:`evaluate` flies."""

    def reset(self) -> None: ...

    def predict(
        self,
        observation: np.ndarray,
        state: Any = None,
        episode_start: np.ndarray | None = None,
        deterministic: bool = True,
    ) -> tuple[np.ndarray, Any]: ...


ControllerFactory = Callable[[gym.Env], Controller]


@dataclass
class FlightRecord:
    """Time series of one flight, one row per control step (after the step).

    Attributes:
        wind_speed_mps, seed: the flight's tunnel speed and reset seed.
        dt_s: control period.
        settle_steps: leading rows excluded from the score.
        time_s: (T,) flight time.
        error_m: (T, 3) true position minus set-point, tunnel frame.
        set_point_m: (T, 3) the set-point in force.
        attitude_deg: (T, 3) true roll, pitch, yaw.
        command: (T, 3) the physical command of the action (pitch deg, heading deg, throttle %
            in attitude mode).
        battery_voltage_v, flap_frequency_hz: (T,).
        terminated: whether the episode ended early; ``end_reason`` names the flag.
    """

    wind_speed_mps: float
    seed: int
    dt_s: float
    settle_steps: int
    time_s: np.ndarray
    error_m: np.ndarray
    set_point_m: np.ndarray
    attitude_deg: np.ndarray
    command: np.ndarray
    battery_voltage_v: np.ndarray
    flap_frequency_hz: np.ndarray
    terminated: bool
    end_reason: str = ""

    @property
    def throttle_pct(self) -> np.ndarray:
        return self.command[:, 2]

    def measured(self) -> slice:
        """The rows that are scored (after the settle phase)."""
        return slice(self.settle_steps, None)

    def score(self) -> FlightScore:
        """The paper's figures of the scored part of the flight."""
        m = self.measured()
        return score_flight(self.error_m[m], self.throttle_pct[m], self.dt_s, crashed=self.terminated)

    def piv_ready(self) -> np.ndarray:
        """(T,) forward-looking PIV-readiness of each instant (False where less than a window
        of flight is left)."""
        ready = np.zeros(len(self.time_s), dtype=bool)
        r = piv_ready_forward(self.error_m, self.dt_s)
        ready[: len(r)] = r
        return ready


def fly_episode(
    env: gym.Env,
    controller: Controller,
    seed: int,
    settle_s: float = DEFAULT_SETTLE_S,
    set_point_schedule: Sequence[tuple[float, Sequence[float]]] = (),
    reset_options: dict[str, Any] | None = None,
) -> FlightRecord:
    """Fly one episode of ``env`` with ``controller`` until it terminates or truncates.

    ``set_point_schedule``: ``(time_s, (x, y, z))`` pairs; from each time on the set-point is
    that position (tunnel frame, m), as in the paper's step-response test.
    """
    base = env.unwrapped
    obs, info = env.reset(seed=seed, options=reset_options)
    controller.reset()
    dt = float(base.config.control_dt_s)
    schedule = sorted((float(t), np.asarray(p, dtype=np.float64)) for t, p in set_point_schedule)
    rows: dict[str, list] = {k: [] for k in ("t", "e", "sp", "att", "cmd", "v", "f")}
    episode_start = np.ones(1, dtype=bool)
    state = None
    terminated = truncated = False
    step = 0
    while not (terminated or truncated):
        while schedule and schedule[0][0] <= step * dt + 1e-9:
            obs = base.move_set_point(schedule.pop(0)[1])  # seen by the controller at once
        action, state = controller.predict(obs, state=state, episode_start=episode_start, deterministic=True)
        episode_start = np.zeros(1, dtype=bool)
        command = base.action_to_command(action)
        obs, _, terminated, truncated, info = env.step(action)
        step += 1
        rows["t"].append(info["sim_time_s"])
        rows["e"].append(info["position_error_m"])
        rows["sp"].append(base.set_point_m.copy())
        rows["att"].append(info["attitude_deg"])
        rows["cmd"].append(list(command.values()))
        rows["v"].append(info["battery_voltage_v"])
        rows["f"].append(info["flap_frequency_hz"])
    reason = ""
    if terminated:
        reason = next(
            (k for k in ("numerical_error", "crashed", "out_of_bounds", "battery_empty") if info.get(k)), "terminated"
        )
    return FlightRecord(
        wind_speed_mps=float(base.config.wind_speed_mps),
        seed=int(seed),
        dt_s=dt,
        settle_steps=min(int(round(settle_s / dt)), step),
        time_s=np.asarray(rows["t"]),
        error_m=np.asarray(rows["e"], dtype=np.float64).reshape(-1, 3),
        set_point_m=np.asarray(rows["sp"], dtype=np.float64).reshape(-1, 3),
        attitude_deg=np.asarray(rows["att"], dtype=np.float64).reshape(-1, 3),
        command=np.asarray(rows["cmd"], dtype=np.float64).reshape(-1, 3),
        battery_voltage_v=np.asarray(rows["v"]),
        flap_frequency_hz=np.asarray(rows["f"]),
        terminated=bool(terminated),
        end_reason=reason,
    )


@dataclass
class SpeedResult:
    """All episodes at one tunnel speed."""

    wind_speed_mps: float
    scores: list[FlightScore]
    attitude_mean_deg: list[tuple[float, float, float]]
    attitude_std_deg: list[tuple[float, float, float]]
    records: list[FlightRecord] = field(default_factory=list)

    def summary(self) -> dict[str, Any]:
        """Pooled figures: rms per axis over all scored samples (root of the mean square of the
        episodes' rms, episodes being equally long), mean PIV-ready share, ..."""
        s = self.scores
        rms = np.sqrt(np.mean(np.square([x.rms_mm for x in s]), axis=0))
        waits = [x.mean_wait_s for x in s if math.isfinite(x.mean_wait_s)]
        return {
            "wind_speed_mps": self.wind_speed_mps,
            "episodes": len(s),
            "rms_mm": [float(v) for v in rms],
            "piv_ready_share": float(np.mean([x.piv_ready_share for x in s])),
            "piv_ready_share_std": float(np.std([x.piv_ready_share for x in s])),
            "longest_ready_s": float(np.mean([x.longest_ready_s for x in s])),
            "mean_wait_s": float(np.mean(waits)) if waits else float("inf"),
            "throttle_std_pct": float(np.mean([x.throttle_std_pct for x in s])),
            "crashes": int(sum(x.crashed for x in s)),
            "attitude_mean_deg": [float(v) for v in np.mean(self.attitude_mean_deg, axis=0)],
            "attitude_std_deg": [float(v) for v in np.sqrt(np.mean(np.square(self.attitude_std_deg), axis=0))],
        }


@dataclass
class Evaluation:
    """The result of :func:`evaluate`."""

    name: str
    settings: dict[str, Any]
    speeds: list[SpeedResult]

    def summaries(self) -> list[dict[str, Any]]:
        return [s.summary() for s in self.speeds]

    @classmethod
    def from_json(cls, data: dict[str, Any]) -> Evaluation:
        """An evaluation read back from :meth:`to_json`'s output (scores and attitudes, no
        time series), e.g. to tabulate or plot a stored ``evaluation.json``."""
        speeds = []
        for key, episodes in data["episodes"].items():
            scores = []
            for e in episodes:
                fields = {k: e[k] for k in FlightScore.__dataclass_fields__}
                fields["rms_mm"] = tuple(fields["rms_mm"])
                scores.append(FlightScore(**fields))
            speeds.append(
                SpeedResult(
                    float(key),
                    scores,
                    [tuple(e["attitude_mean_deg"]) for e in episodes],
                    [tuple(e["attitude_std_deg"]) for e in episodes],
                )
            )
        return cls(data["name"], dict(data["settings"]), speeds)

    def to_json(self) -> dict[str, Any]:
        return {
            "name": self.name,
            "settings": self.settings,
            "summary": self.summaries(),
            "paper": {str(v): paper_row(v) for v in (s.wind_speed_mps for s in self.speeds) if paper_row(v)},
            "episodes": {
                str(s.wind_speed_mps): [
                    {
                        **sc.as_dict(),
                        "seed": self.settings["seed"] + i,
                        "attitude_mean_deg": list(s.attitude_mean_deg[i]),
                        "attitude_std_deg": list(s.attitude_std_deg[i]),
                    }
                    for i, sc in enumerate(s.scores)
                ]
                for s in self.speeds
            },
        }


def paper_row(wind_speed_mps: float) -> dict[str, Any] | None:
    """The paper's steady-state figures at a tunnel speed (None where it did not fly)."""
    key = min(PAPER.rms_mm, key=lambda v: abs(v - wind_speed_mps))
    if abs(key - wind_speed_mps) > 1e-6:
        return None
    rows = {r[0]: r for r in PAPER.raw["table_steady_state"]["rows"]}
    r = rows[key]
    return {
        "rms_mm": list(PAPER.rms_mm[key]),
        "piv_ready_share": PAPER.piv_ready_fraction[key],
        "attitude_mean_deg": [r[4][0], r[5][0], r[6][0]],
        "attitude_std_deg": [r[4][1], r[5][1], r[6][1]],
    }


def calibration_checks(summary: dict[str, Any]) -> dict[str, bool] | None:
    """Whether a baseline summary meets the calibration targets against the paper (rms within
    35 % or 5 mm per axis, PIV-ready share within 15 points at low speed and below 15 % at
    high speed, mean pitch within 2 deg); None where the paper has no row."""
    paper = paper_row(summary["wind_speed_mps"])
    if paper is None:
        return None
    rms_ok = all(
        abs(s - p) <= max(RMS_TOLERANCE_REL * p, RMS_TOLERANCE_MM)
        for s, p in zip(summary["rms_mm"], paper["rms_mm"], strict=True)
    )
    if paper["piv_ready_share"] >= PIV_HIGH_SPEED_MAX:
        piv_ok = abs(summary["piv_ready_share"] - paper["piv_ready_share"]) <= PIV_TOLERANCE_POINTS
    else:
        piv_ok = summary["piv_ready_share"] < PIV_HIGH_SPEED_MAX
    pitch_ok = abs(summary["attitude_mean_deg"][1] - paper["attitude_mean_deg"][1]) <= PITCH_TOLERANCE_DEG
    return {"rms": rms_ok, "piv_ready": piv_ok, "pitch": pitch_ok, "crashes": summary["crashes"] == 0}


def _episode_job(args: tuple) -> FlightRecord:
    factory, env_id, env_kwargs, seed, settle_s = args
    env = gym.make(env_id, **env_kwargs)
    try:
        record = fly_episode(env, factory(env), seed, settle_s=settle_s)
    finally:
        env.close()
    return record


def evaluate(
    controller_factory: ControllerFactory,
    wind_speeds_mps: Sequence[float] = PAPER_SPEEDS_MPS,
    episodes: int = 10,
    seed: int = EVALUATION_SEED,
    settle_s: float = DEFAULT_SETTLE_S,
    duration_s: float = DEFAULT_DURATION_S,
    env_kwargs: dict[str, Any] | None = None,
    name: str = "controller",
    workers: int = 1,
    keep_records: int = 1,
    progress: bool = True,
    env_id: str = ENV_ID,
) -> Evaluation:
    """Fly ``episodes`` seeded episodes per tunnel speed and score them.

    Args:
        controller_factory: ``env -> controller``; must be picklable when ``workers > 1``
            (a class such as ``CascadeController`` or a ``functools.partial``).
        wind_speeds_mps: tunnel speeds.
        episodes: episodes per speed, seeds ``seed .. seed + episodes - 1``.
        settle_s, duration_s: unscored lead-in and scored length of each episode (s).
        env_kwargs: further env arguments (disturbances, ``domain_randomization``, ...).
        workers: processes to fly episodes in parallel (1: in this process).
        keep_records: full time series kept per speed (the first episodes), for plots.
        progress: show a progress bar.

    Raises:
        ValueError: an argument out of range.
    """
    if episodes < 1:
        raise ValueError(f"episodes must be >= 1, got {episodes}")
    if not wind_speeds_mps:
        raise ValueError("wind_speeds_mps must name at least one speed")
    if not (settle_s >= 0.0 and duration_s > 0.0):
        raise ValueError(f"settle_s must be >= 0 and duration_s > 0, got {settle_s}, {duration_s}")
    if workers < 1:
        raise ValueError(f"workers must be >= 1, got {workers}")
    kwargs = dict(env_kwargs or {})
    for reserved in ("wind_speed_mps", "episode_duration_s"):
        if reserved in kwargs:
            raise ValueError(f"env_kwargs must not set {reserved!r}; evaluate() sets it")
    jobs = [
        (
            controller_factory,
            env_id,
            {**kwargs, "wind_speed_mps": float(v), "episode_duration_s": settle_s + duration_s},
            seed + i,
            settle_s,
        )
        for v in wind_speeds_mps
        for i in range(episodes)
    ]
    records: list[FlightRecord] = run_jobs(
        _episode_job, jobs, workers, desc=f"evaluating {name}", unit="episode", progress=progress
    )
    speeds = []
    for k, v in enumerate(wind_speeds_mps):
        recs = records[k * episodes : (k + 1) * episodes]
        att = [r.attitude_deg[r.measured()] for r in recs]
        speeds.append(
            SpeedResult(
                wind_speed_mps=float(v),
                scores=[r.score() for r in recs],
                attitude_mean_deg=[
                    tuple(float(x) for x in (a.mean(axis=0) if len(a) else np.full(3, np.nan))) for a in att
                ],
                attitude_std_deg=[
                    tuple(float(x) for x in (a.std(axis=0) if len(a) else np.full(3, np.nan))) for a in att
                ],
                records=recs[:keep_records],
            )
        )
    settings = {
        "env_id": env_id,
        "episodes": episodes,
        "seed": seed,
        "settle_s": settle_s,
        "duration_s": duration_s,
        "env_kwargs": {k: repr(v) if not isinstance(v, (int, float, str, bool)) else v for k, v in kwargs.items()},
    }
    return Evaluation(name=name, settings=settings, speeds=speeds)


# -- reports ----------------------------------------------------------------------------------
def format_table(
    evaluations: Sequence[Evaluation], check_calibration: bool = False, reference: str = "paper cascade"
) -> str:
    """The paper's steady-state table with every evaluation's figures beside the paper's
    (markdown). ``check_calibration`` adds the calibration verdict to the rows of the
    ``reference`` evaluation (the paper's controller, which the plant is calibrated with)."""
    head = (
        "| controller | V_W m/s | rms x / y / z mm | paper | PIV-ready % | paper | "
        "roll / pitch / yaw deg | paper | longest ready s | throttle std % | crashes |"
    )
    if check_calibration:
        head += " within targets |"
    lines = [head, "|" + "---|" * (head.count("|") - 1)]
    for ev in evaluations:
        for s in ev.summaries():
            p = paper_row(s["wind_speed_mps"])
            prms = " / ".join(f"{v:.0f}" for v in p["rms_mm"]) if p else "-"
            ppiv = f"{100 * p['piv_ready_share']:.1f}" if p else "-"
            patt = " / ".join(f"{v:.1f}" for v in p["attitude_mean_deg"]) if p else "-"
            rms = " / ".join(f"{v:.1f}" for v in s["rms_mm"])
            att = " / ".join(f"{v:.1f}" for v in s["attitude_mean_deg"])
            row = (
                f"| {ev.name} | {s['wind_speed_mps']:.1f} | {rms} | {prms} "
                f"| {100 * s['piv_ready_share']:.1f} | {ppiv} | {att} "
                f"| {patt} | {s['longest_ready_s']:.1f} | {s['throttle_std_pct']:.2f} "
                f"| {s['crashes']}/{s['episodes']} |"
            )
            if check_calibration:
                c = calibration_checks(s) if ev.name == reference else None
                row += (
                    (" yes |" if all(c.values()) else f" no ({', '.join(k for k, ok in c.items() if not ok)}) |")
                    if c
                    else " - |"
                )
            lines.append(row)
    return "\n".join(lines)


def format_comparison(evaluations: Sequence[Evaluation], reference: str = "paper cascade") -> str:
    """The competition table (markdown): per speed, each controller's PIV-ready share, crashes
    and throttle std, with its lead over the ``reference`` evaluation (PIV-ready points and
    ratio, throttle std ratio)."""
    ref = next((ev for ev in evaluations if ev.name == reference), None)
    if ref is None:
        raise ValueError(
            f"reference must name one of the evaluations {[ev.name for ev in evaluations]}, got {reference!r}"
        )
    by_speed = [{s["wind_speed_mps"]: s for s in ev.summaries()} for ev in evaluations]
    ref_by_speed = by_speed[evaluations.index(ref)]
    head = (
        "| V_W m/s | controller | PIV-ready % | vs reference, points | x reference | crashes "
        "| throttle std % | x reference |"
    )
    lines = [head, "|" + "---|" * (head.count("|") - 1)]
    speeds = sorted({v for rows in by_speed for v in rows})
    for v in speeds:
        r = ref_by_speed.get(v)
        for ev, rows in zip(evaluations, by_speed, strict=True):
            s = rows.get(v)
            if s is None:
                continue
            piv = 100 * s["piv_ready_share"]
            if r is None or ev is ref:
                lead = ratio = thr_ratio = "-"
            else:
                rp = 100 * r["piv_ready_share"]
                lead = f"{piv - rp:+.1f}"
                ratio = f"{piv / rp:.1f}" if rp > 0 else "-"
                thr_ratio = f"{s['throttle_std_pct'] / r['throttle_std_pct']:.2f}" if r["throttle_std_pct"] > 0 else "-"
            lines.append(
                f"| {v:.1f} | {ev.name} | {piv:.1f} | {lead} | {ratio} | {s['crashes']}/{s['episodes']} "
                f"| {s['throttle_std_pct']:.2f} | {thr_ratio} |"
            )
    return "\n".join(lines)


def save_results(evaluations: Sequence[Evaluation], out_dir: str | Path) -> tuple[Path, Path]:
    """Write ``evaluation.json`` (settings, summaries, every episode's score, the paper's
    values) and ``evaluation.csv`` (one row per controller and speed) into ``out_dir``."""
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    jpath, cpath = out / "evaluation.json", out / "evaluation.csv"
    jpath.write_text(json.dumps([ev.to_json() for ev in evaluations], indent=2, default=float))
    with cpath.open("w", newline="") as f:
        w = csv.writer(f)
        w.writerow(
            [
                "controller",
                "wind_speed_mps",
                "episodes",
                "rms_x_mm",
                "rms_y_mm",
                "rms_z_mm",
                "piv_ready_share",
                "longest_ready_s",
                "mean_wait_s",
                "throttle_std_pct",
                "crashes",
                "roll_deg",
                "pitch_deg",
                "yaw_deg",
                "paper_rms_x_mm",
                "paper_rms_y_mm",
                "paper_rms_z_mm",
                "paper_piv_ready_share",
                "paper_pitch_deg",
            ]
        )
        for ev in evaluations:
            for s in ev.summaries():
                p = paper_row(s["wind_speed_mps"])
                w.writerow(
                    [
                        ev.name,
                        s["wind_speed_mps"],
                        s["episodes"],
                        *(f"{v:.2f}" for v in s["rms_mm"]),
                        f"{s['piv_ready_share']:.4f}",
                        f"{s['longest_ready_s']:.2f}",
                        f"{s['mean_wait_s']:.2f}",
                        f"{s['throttle_std_pct']:.3f}",
                        s["crashes"],
                        *(f"{v:.2f}" for v in s["attitude_mean_deg"]),
                        *(p["rms_mm"] if p else ["", "", ""]),
                        p["piv_ready_share"] if p else "",
                        p["attitude_mean_deg"][1] if p else "",
                    ]
                )
    return jpath, cpath
