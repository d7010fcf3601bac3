"""Plant parameters changed from the command line: ``--set COMPONENT.FIELD=VALUE`` of
``python -m baselines.replay validate`` and ``python -m agents.evaluate``, to fly a parameter
hypothesis against the logs or the paper's table without editing the package."""

from __future__ import annotations

import argparse
import dataclasses
import math
from collections.abc import Callable, Sequence
from typing import Any

from .actuators import AirframeParams, ServoParams
from .aero import AeroParams
from .checks import is_real_number
from .sensors import AhrsParams

__all__ = ["AIRFRAME_FLOWN", "PLANT_COMPONENTS", "add_set_argument", "plant_overrides"]

#: The plant components ``--set`` reaches, with the instance each override starts from.
PLANT_COMPONENTS: dict[str, Callable[[], Any]] = {
    "aero": AeroParams.fitted,
    "airframe": AirframeParams,
    "ahrs": AhrsParams,
    "servo": ServoParams,
}


#: Aero fields the plant takes from the airframe instead (``simulator.aero_vector``).
AIRFRAME_FLOWN = ("roll_moment_bias_nm", "yaw_moment_bias_nm")


def plant_overrides(settings: Sequence[str]) -> dict[str, Any]:
    """Env arguments from ``COMPONENT.FIELD=VALUE`` strings (``--set``): each component of
    :data:`PLANT_COMPONENTS` (aero from the shipped fit, the others from their defaults) with its
    named numeric fields replaced: env arguments of the same names (``aero``, ``airframe``,
    ``ahrs``, ``servo``). In a replay an ``ahrs`` keeps each flight's firmware heading mode, rate
    low-pass and start-up error (``baselines.replay.Scenario.env_kwargs``).

    Raises:
        ValueError: a malformed setting, an unknown component or field, a non-finite value, or
            one the component rejects; the message names it.
    """
    changes: dict[str, dict[str, float]] = {}
    for text in settings:
        key, sep, raw = str(text).partition("=")
        component, dot, name = key.strip().partition(".")
        if not (sep and dot and name):
            raise ValueError(
                f"--set takes COMPONENT.FIELD=VALUE (e.g. aero.rock_pitch_phase_rad=-1.5708), got {text!r}"
            )
        if component not in PLANT_COMPONENTS:
            raise ValueError(f"--set {text!r}: the component must be one of {sorted(PLANT_COMPONENTS)}")
        base = PLANT_COMPONENTS[component]()
        fields = {f.name: getattr(base, f.name) for f in dataclasses.fields(base)}
        if component == "aero" and name in AIRFRAME_FLOWN:
            raise ValueError(
                f"--set {text!r}: the plant flies the airframe's {name} (set airframe.{name}; "
                "AirframeParams carries the built-in imperfections)"
            )
        if name not in fields or isinstance(fields[name], bool) or not is_real_number(fields[name]):
            numeric = sorted(k for k, v in fields.items() if is_real_number(v) and not isinstance(v, bool))
            raise ValueError(f"--set {text!r}: {component} has no numeric field {name!r} (its fields: {numeric})")
        try:
            value = float(raw)
        except ValueError:
            value = math.nan
        if not math.isfinite(value):
            raise ValueError(f"--set {text!r}: the value must be a finite number")
        changes.setdefault(component, {})[name] = value
    out: dict[str, Any] = {}
    for component, values in changes.items():
        try:
            out[component] = dataclasses.replace(PLANT_COMPONENTS[component](), **values)
        except (TypeError, ValueError) as exc:
            raise ValueError(f"--set {component}: {exc}") from exc
    return out


def add_set_argument(parser: argparse.ArgumentParser) -> None:
    """Give ``parser`` the repeatable ``--set COMPONENT.FIELD=VALUE`` option (into
    ``args.set``, a list of strings for :func:`plant_overrides`)."""
    parser.add_argument(
        "--set",
        action="append",
        default=[],
        metavar="COMPONENT.FIELD=VALUE",
        help="fly a changed plant parameter (repeatable; SI units): COMPONENT is "
        f"{', '.join(sorted(PLANT_COMPONENTS))} (aero from the shipped fit, the others from their defaults), "
        "e.g. --set aero.rock_pitch_phase_rad=-1.5708; named in the tables and the JSON",
    )
