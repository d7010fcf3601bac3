"""The competition's targets: what a controller must do against the paper's cascade, per speed.

A controller *beats the paper* at a tunnel speed when, on the same seeded flights:

- its PIV-ready share is at least the reference's plus 15 points at the low speeds (0.8 and
  1.2 m/s, where the reference is PIV-ready about half the time) and at least 3 times the
  reference's at the high speeds (2.0 and 2.4 m/s, where it is a few per cent);
- it crashes no more often than the reference;
- its throttle std is at most 1.5 times the reference's (the paper's constraint that the thrust
  and power should not vary much during a PIV measurement).

:func:`competition_checks` applies them to two :class:`~delfly_gym.evaluation.Evaluation`
results; ``scripts/train_benchmark.py`` stops training when every speed passes.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

from .records import Evaluation

#: slack on every comparison, so that a figure exactly at its target passes despite rounding
_SLACK = 1e-9


@dataclass(frozen=True)
class CompetitionTargets:
    """The targets (shares as fractions).

    Attributes:
        low_speed_max_mps: speeds up to this are "low": the PIV-ready share must lead by
            ``low_speed_lead``; above it, it must be ``high_speed_ratio`` times the reference's.
        low_speed_lead: the lead in PIV-ready share at low speeds (0.15: 15 points).
        high_speed_ratio: the PIV-ready ratio at high speeds.
        throttle_std_ratio: the largest throttle std, as a multiple of the reference's.
    """

    low_speed_max_mps: float = 1.6
    low_speed_lead: float = 0.15
    high_speed_ratio: float = 3.0
    throttle_std_ratio: float = 1.5


def competition_checks(
    candidate: Evaluation, reference: Evaluation, targets: CompetitionTargets | None = None
) -> dict[float, dict[str, Any]]:
    """Per tunnel speed flown by both: the candidate's figures beside the reference's and
    whether each target holds (``piv_ready``, ``crashes``, ``throttle_std``, ``all``)."""
    t = targets or CompetitionTargets()
    ref = {s["wind_speed_mps"]: s for s in reference.summaries()}
    out: dict[float, dict[str, Any]] = {}
    for s in candidate.summaries():
        v = s["wind_speed_mps"]
        r = ref.get(v)
        if r is None:
            continue
        if v <= t.low_speed_max_mps:
            needed = r["piv_ready_share"] + t.low_speed_lead
        else:
            needed = t.high_speed_ratio * r["piv_ready_share"]
        checks = {
            "piv_ready": s["piv_ready_share"] >= needed - _SLACK,
            "crashes": s["crashes"] <= r["crashes"],
            "throttle_std": s["throttle_std_pct"] <= t.throttle_std_ratio * r["throttle_std_pct"] + _SLACK,
        }
        out[v] = {
            "piv_ready_share": s["piv_ready_share"],
            "piv_ready_needed": needed,
            "crashes": s["crashes"],
            "reference_crashes": r["crashes"],
            "throttle_std_ratio": s["throttle_std_pct"] / r["throttle_std_pct"]
            if r["throttle_std_pct"] > 0
            else float("inf"),
            **checks,
            "all": all(checks.values()),
        }
    return out


def beats_the_paper(candidate: Evaluation, reference: Evaluation, targets: CompetitionTargets | None = None) -> bool:
    """Whether every speed both flew passes every target (and they share at least one speed)."""
    checks = competition_checks(candidate, reference, targets)
    return bool(checks) and all(c["all"] for c in checks.values())
