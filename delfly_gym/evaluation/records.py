"""What an evaluation keeps: the time series of a flight (:class:`FlightRecord`), the scores of
every episode at one tunnel speed (:class:`SpeedResult`) and the whole run
(:class:`Evaluation`), with its JSON form."""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from ..metrics import FlightScore, piv_ready_forward, score_flight
from .paper import paper_row


def json_ready(obj: Any) -> Any:
    """``obj`` with every non-finite float as ``None`` (strict JSON has no ``Infinity`` or
    ``NaN``; :meth:`Evaluation.from_json` reads them back: a never-ready flight's infinite mean
    wait, the NaN attitude of a flight that ended before its scored part)."""
    if isinstance(obj, dict):
        return {k: json_ready(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [json_ready(v) for v in obj]
    if isinstance(obj, (float, np.floating)):
        return float(obj) if math.isfinite(obj) else None
    return obj


def _number(value: Any, missing: float) -> float:
    return missing if value is None else float(value)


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
        """(T,) the throttle command (%)."""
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

    def attitude_stats(self) -> tuple[tuple[float, float, float], tuple[float, float, float]]:
        """Mean and standard deviation of roll, pitch and yaw over the scored rows (NaN where
        none was flown)."""
        a = self.attitude_deg[self.measured()]
        mean = a.mean(axis=0) if len(a) else np.full(3, np.nan)
        std = a.std(axis=0) if len(a) else np.full(3, np.nan)
        return tuple(float(x) for x in mean), tuple(float(x) for x in std)  # type: ignore[return-value]


@dataclass
class SpeedResult:
    """All episodes at one tunnel speed."""

    wind_speed_mps: float
    scores: list[FlightScore]
    attitude_mean_deg: list[tuple[float, float, float]]
    attitude_std_deg: list[tuple[float, float, float]]
    records: list[FlightRecord] = field(default_factory=list)

    @classmethod
    def from_records(cls, wind_speed_mps: float, records: Sequence[FlightRecord], keep_records: int) -> SpeedResult:
        """The scores and attitude statistics of ``records``, keeping the first ``keep_records``
        time series."""
        stats = [r.attitude_stats() for r in records]
        return cls(
            wind_speed_mps=float(wind_speed_mps),
            scores=[r.score() for r in records],
            attitude_mean_deg=[m for m, _ in stats],
            attitude_std_deg=[s for _, s in stats],
            records=list(records[:keep_records]),
        )

    def summary(self) -> dict[str, Any]:
        """Pooled figures: rms per axis over all scored samples (root of the mean square of the
        episodes' rms, episodes being equally long), mean PIV-ready share, ...

        An episode that crashed before its scored window has no rms, attitude or throttle std:
        it counts in the PIV-ready share (as never ready) and the crashes, and is left out of
        those three (NaN where no episode was scored at all)."""
        s = self.scores
        flown = [k for k, x in enumerate(s) if x.duration_s > 0.0]
        nan3 = [float("nan")] * 3
        rms = np.sqrt(np.mean(np.square([s[k].rms_mm for k in flown]), axis=0)) if flown else nan3
        waits = [x.mean_wait_s for x in s if math.isfinite(x.mean_wait_s)]
        att_mean = np.mean([self.attitude_mean_deg[k] for k in flown], axis=0) if flown else nan3
        att_std = np.sqrt(np.mean(np.square([self.attitude_std_deg[k] for k in flown]), axis=0)) if flown else nan3
        return {
            "wind_speed_mps": self.wind_speed_mps,
            "episodes": len(s),
            "rms_mm": [float(v) for v in rms],
            "piv_ready_share": float(np.mean([x.piv_ready_share for x in s])),
            "piv_ready_share_std": float(np.std([x.piv_ready_share for x in s])),
            "longest_ready_s": float(np.mean([x.longest_ready_s for x in s])),
            "mean_wait_s": float(np.mean(waits)) if waits else float("inf"),
            "throttle_std_pct": float(np.mean([s[k].throttle_std_pct for k in flown])) if flown else float("nan"),
            "crashes": int(sum(x.crashed for x in s)),
            "attitude_mean_deg": [float(v) for v in att_mean],
            "attitude_std_deg": [float(v) for v in att_std],
        }


@dataclass
class Evaluation:
    """The result of :func:`~delfly_gym.evaluation.evaluate`."""

    name: str
    settings: dict[str, Any]
    speeds: list[SpeedResult]

    def summaries(self) -> list[dict[str, Any]]:
        """One :meth:`SpeedResult.summary` per tunnel speed."""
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
                fields["rms_mm"] = tuple(_number(v, math.nan) for v in fields["rms_mm"])
                fields["mean_wait_s"] = _number(fields["mean_wait_s"], math.inf)  # never ready
                scores.append(FlightScore(**fields))
            speeds.append(
                SpeedResult(
                    float(key),
                    scores,
                    [tuple(_number(v, math.nan) for v in e["attitude_mean_deg"]) for e in episodes],
                    [tuple(_number(v, math.nan) for v in e["attitude_std_deg"]) for e in episodes],
                )
            )
        return cls(data["name"], dict(data["settings"]), speeds)

    def to_json(self) -> dict[str, Any]:
        """Settings, summaries, the paper's rows and every episode's score (JSON-ready)."""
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
