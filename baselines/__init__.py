"""Classical controllers for ``DelFly-PositionHold-v0``, starting with the source paper's.

* :class:`CascadeController`: the paper's cascade (guidance, speed-thrust with semi-adaptation,
  the vehicle's own attitude loop) with the paper's gains;
* ``paper_tables``: the paper's gains and its clamped-airframe force model as data;
* ``tuning``: the same cascade with gains optimised on the simulator per tunnel speed
  (:func:`tuned_cascade`, :func:`tuned_gains`; ``python -m baselines.tuning``).
"""

from .cascade import (
    CascadeController,
    SwitchRule,
    guidance_forward,
    guidance_lateral,
    guidance_vertical,
    speed_thrust_inverse,
)
from .paper_tables import CascadeGains, ClampedModel, clamped_model, paper_gains
from .tuning import tuned_cascade, tuned_gains

__all__ = [
    "CascadeController",
    "CascadeGains",
    "ClampedModel",
    "SwitchRule",
    "clamped_model",
    "guidance_forward",
    "guidance_lateral",
    "guidance_vertical",
    "paper_gains",
    "speed_thrust_inverse",
    "tuned_cascade",
    "tuned_gains",
]
