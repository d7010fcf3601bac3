"""Type checks shared by the plant's parameter dataclasses: every number a real number (Python or
numpy, not a bool), so that a string, None or True in a component's field is refused by name
before any arithmetic on it gives a message that names nothing."""

from __future__ import annotations

import dataclasses
from typing import Any

import numpy as np

__all__ = ["check_number_fields", "is_real_number"]


def is_real_number(value: object) -> bool:
    """A Python or numpy int or float, not a bool."""
    return isinstance(value, (int, float, np.integer, np.floating)) and not isinstance(value, (bool, np.bool_))


def check_number_fields(params: Any) -> None:
    """Raise ``TypeError`` naming the field where a field of the dataclass ``params`` declared
    ``float`` or ``int`` (or ``float | None``, or a tuple of floats) holds something else; the
    ranges are the dataclass's own checks, which may then compare safely."""
    cls = type(params).__name__
    for f in dataclasses.fields(params):
        kind = str(f.type).replace(" ", "")
        value = getattr(params, f.name)
        if kind in ("float", "int"):
            ok = is_real_number(value)
        elif kind in ("float|None", "int|None", "Optional[float]"):
            ok = value is None or is_real_number(value)
        elif kind.startswith("tuple[float"):
            ok = isinstance(value, (tuple, list)) and all(is_real_number(v) for v in value)
        else:
            continue  # switches and other kinds are checked by their dataclass
        if not ok:
            raise TypeError(
                f"{cls}.{f.name} must be {'numbers' if kind.startswith('tuple') else 'a number'}, got {value!r}"
            )
