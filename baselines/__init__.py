"""Classical controllers for ``DelFly-PositionHold-v0``, starting with the source paper's.

* :class:`CascadeController`: the paper's cascade (guidance, speed-thrust with semi-adaptation,
  the vehicle's own attitude loop) with the paper's gains;
* ``paper_tables``: the paper's gains and its clamped-airframe force model as data;
* ``tuning``: the same cascade with gains optimised on the simulator per tunnel speed
  (:func:`tuned_cascade`, :func:`tuned_gains`; ``python -m baselines.tuning``).
"""

from typing import Any

from delfly_gym.kernel_cache import use_source_keyed_cache

# the cascade's kernel reads the env's layouts: its cache is keyed by both packages' source
use_source_keyed_cache(["delfly_gym", "baselines"])

from .cascade import (  # noqa: E402
    CascadeController,
    SwitchRule,
    guidance_forward,
    guidance_lateral,
    guidance_vertical,
    speed_thrust_inverse,
)
from .paper_tables import CascadeGains, ClampedModel, clamped_model, paper_gains  # noqa: E402


def __getattr__(name: str) -> Any:
    """``tuned_cascade`` and ``tuned_gains`` from :mod:`baselines.tuning`, imported on first use
    (the tuner imports the evaluation harness, which the controller itself does not need)."""
    if name in ("tuned_cascade", "tuned_gains"):
        from . import tuning

        return getattr(tuning, name)
    raise AttributeError(f"module 'baselines' has no attribute {name!r}")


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
