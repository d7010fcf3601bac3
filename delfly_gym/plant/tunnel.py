"""The open jet's unsteadiness on a day of flying: named tunnel conditions.

The Open Jet Facility was not equally steady on every day of the paper's July 2016 campaign,
and the evidence is the vehicle's own pitch. To hold its position against a change of the
tunnel speed the fore/aft loop must pitch (the trim pitch falls by ~45 deg per m/s between 0.8
and 1.2 m/s), so slow speed changes show as slow pitch motion:

* on the PIV days behind the paper's steady-state table the tracked pitch varied by 0.8 deg
  (std, flap-frequency rocking included) at 0.8 and 1.2 m/s;
* on the tuning days of 11 and 13 July (the shipped flight logs) the pitch command varied by
  4.1-4.2 deg at 0.8 m/s and 5.8 deg at 1.2 m/s (std over the steady segments), and the
  on-board pitch estimate averaged over 2 s by 2.5-3.1 and 5.6 deg.

The plant's defaults are the PIV days' (:data:`PIV_DAYS`: calibrated on the paper's table,
``delfly_gym.calibration``); :data:`TUNING_DAYS_2016_07` is the tuning days' tunnel, which the
replays of the logged flights fly (``python -m baselines.replay validate --tunnel``). Each is a
set of :class:`~delfly_gym.plant.config.PlantConfig` arguments::

    gymnasium.make("delfly_gym:DelFly-PositionHold-v0", **TUNING_DAYS_2016_07.env_kwargs())
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass

from .checks import check_number_fields
from .config import check_intermittency

__all__ = [
    "PIV_DAYS",
    "TUNING_DAYS_2016_07",
    "TUNING_DAYS_2016_07_INTERMITTENT",
    "TUNNEL_CONDITIONS",
    "TunnelCondition",
    "tunnel_condition",
]


@dataclass(frozen=True)
class TunnelCondition:
    """The tunnel's slow unsteadiness beyond the calibrated turbulence.

    Attributes:
        name: how the condition is named (``--tunnel NAME``).
        wind_drift: std of the slow mean-speed drift as a fraction of V_W
            (``PlantConfig.wind_drift``).
        wind_drift_time_s: its correlation time (s).
        lateral_gust_floor_mps: the lateral unsteadiness that does not scale with the tunnel
            speed (m/s, ``PlantConfig.lateral_gust_floor_mps``).
        evidence: where the values come from.
        intermittency_calm_s, intermittency_gusty_s: mean dwell times (s) of the calm and the
            gusty spells of the slow unsteadiness (both 0, the default: steady in its
            statistics; ``PlantConfig.intermittency_calm_s`` / ``_gusty_s``).
        intermittency_calm_scale: the calm spells' intensity of the drift and the lateral floor
            (``PlantConfig.intermittency_calm_scale``).
        intermittency_ramp_s: the intensity's time constant between spells
            (``PlantConfig.intermittency_ramp_s``).
        lateral_gust_floor_time_s: the lateral floor's correlation time (s;
            ``PlantConfig.lateral_gust_floor_time_s``; 0: the Dryden lateral gust's, > 0: the
            jet's meander).
    """

    name: str
    wind_drift: float
    wind_drift_time_s: float
    lateral_gust_floor_mps: float
    evidence: str
    intermittency_calm_s: float = 0.0
    intermittency_gusty_s: float = 0.0
    intermittency_calm_scale: float = 0.3
    intermittency_ramp_s: float = 1.0
    lateral_gust_floor_time_s: float = 0.0

    def __post_init__(self) -> None:
        check_number_fields(self)
        for field, lo, hi in (
            ("wind_drift", 0.0, 0.2),
            ("wind_drift_time_s", 0.1, 600.0),
            ("lateral_gust_floor_mps", 0.0, 1.0),
            ("lateral_gust_floor_time_s", 0.0, 600.0),
            ("intermittency_calm_scale", 0.0, 1.0),
            ("intermittency_ramp_s", 0.0, 60.0),
        ):
            value = getattr(self, field)
            if not (math.isfinite(value) and lo <= value <= hi):
                raise ValueError(f"TunnelCondition.{field} must be in [{lo}, {hi}], got {value!r}")
        check_intermittency(self.intermittency_calm_s, self.intermittency_gusty_s, "TunnelCondition.")
        if not (isinstance(self.name, str) and self.name):
            raise ValueError(f"TunnelCondition.name must be a non-empty string, got {self.name!r}")

    @property
    def intermittent(self) -> bool:
        """Whether the slow unsteadiness comes in calm and gusty spells."""
        return self.intermittency_calm_s > 0.0

    def env_kwargs(self) -> dict[str, float]:
        """The env (plant) arguments that fly this condition: the drift and the lateral floor
        always (a floor in the Dryden filter as an explicit 0 s meander time), the
        intermittency's only where it is on (off, the plant's defaults fly)."""
        kwargs = {
            "wind_drift": self.wind_drift,
            "wind_drift_time_s": self.wind_drift_time_s,
            "lateral_gust_floor_mps": self.lateral_gust_floor_mps,
            "lateral_gust_floor_time_s": self.lateral_gust_floor_time_s,
        }
        if self.intermittent:
            kwargs.update(
                intermittency_calm_s=self.intermittency_calm_s,
                intermittency_gusty_s=self.intermittency_gusty_s,
                intermittency_calm_scale=self.intermittency_calm_scale,
                intermittency_ramp_s=self.intermittency_ramp_s,
            )
        return kwargs


PIV_DAYS = TunnelCondition(
    "piv-days",
    wind_drift=0.017,
    wind_drift_time_s=10.0,
    lateral_gust_floor_mps=0.015,
    evidence=(
        "the plant's defaults, calibrated on the paper's steady-state table (its PIV flights: pitch std 0.8 deg); "
        "the drift 1.7 % since the attitude loop runs at the firmware's 256 Hz (2 % before)"
    ),
)

TUNING_DAYS_2016_07 = TunnelCondition(
    "tuning-days-2016-07",
    wind_drift=0.05,
    wind_drift_time_s=10.0,
    lateral_gust_floor_mps=0.025,
    lateral_gust_floor_time_s=2.0,
    evidence=(
        "the five logged flights of 11 and 13 July 2016: their pitch command (std 4.1-5.8 deg against "
        "0.9 simulated on the PIV days' tunnel), x wander and tracked heading; a grid over the "
        "drift (2-8 %) and the lateral floor (0.015-0.045 m/s) of the replays (python -m baselines.replay "
        "validate), best at 5 % and 0.04 m/s, and again at 4-5 % with the 256 Hz attitude loop. The floor "
        "as the jet's slow meander (0.5): the 13 July step flights' lateral deviation has 6-8 mm rms in "
        "each of the 0.25-0.5 and 0.5-1 Hz bands, the floor in the Dryden filter (0.6 s at 0.8 m/s) gave "
        "16-22 mm there and a PIV-ready share of 5-6 % against the logs' 22-23 %; the OU meander, a grid "
        "over 0.02-0.04 m/s and 1-4 s at 20 seeds, best at 0.025 m/s and 2 s (88 of 106 replay figures "
        "at seeds 0-19 and 20-39, against 86 and 86 with the Dryden floor of 0.04 m/s)"
    ),
)

TUNING_DAYS_2016_07_INTERMITTENT = dataclasses.replace(
    TUNING_DAYS_2016_07,  # the tuning days' drift and floor, in spells
    name="tuning-days-2016-07-intermittent",
    intermittency_calm_s=5.0,
    intermittency_gusty_s=7.0,
    intermittency_calm_scale=0.5,
    intermittency_ramp_s=1.0,
    evidence=(
        "the tuning days' tunnel with its slow unsteadiness in spells: the three 13 July step flights "
        "alternate calm spells (runs of PIV-ready windows 2.0-2.9 s on average, up to 6.8-11.5 s, i.e. calm "
        "spells of ~4-5 s, 2 s rms 15-19 mm in x and y) and wander (non-ready runs 3.3-7.0 s on average, up "
        "to 7.8-12.5 s; 2 s rms 26-57 mm in x, 40-84 mm in y), the wander in x and y together (their 2 s "
        "rms correlate by 0.14-0.48); the calm spells' intensity 0.5 against the gusty ones' 1.24 (the logs' "
        "calm 2 s rms 0.2-0.6 of the wander's); chosen among six sets of dwell times 4-8 s / 6-10 s and calm "
        "intensities 0.2-0.5 (python -m baselines.replay validate, 4 seeds: 77-81/100, the tuning days' "
        "78/100), 80/100 at 10 seeds (77 without the spells) on the 0.2 plant, 82/106 as without on 0.3; "
        "the 11 July hold flights show no calm spell "
        "(ready runs at most 2-3.3 s in 110 and 156 s), and their replays' PIV-ready shares rise above the logs'"
    ),
)

TUNNEL_CONDITIONS: dict[str, TunnelCondition] = {
    c.name: c for c in (PIV_DAYS, TUNING_DAYS_2016_07, TUNING_DAYS_2016_07_INTERMITTENT)
}


def tunnel_condition(name: str | TunnelCondition) -> TunnelCondition:
    """The condition called ``name`` (a condition itself is returned as it is); ``ValueError``
    naming the known ones otherwise."""
    if isinstance(name, TunnelCondition):
        return name
    try:
        return TUNNEL_CONDITIONS[name]
    except (KeyError, TypeError):
        raise ValueError(f"tunnel condition must be one of {sorted(TUNNEL_CONDITIONS)}, got {name!r}") from None
