"""Type checks shared by the plant's parameter dataclasses: every number a real number (Python or
numpy, not a bool), so that a string, None or True in a component's field is refused by name
before any arithmetic on it gives a message that names nothing."""

from __future__ import annotations

import dataclasses
import functools
import types
import typing
from typing import Any

import numpy as np

__all__ = ["check_number_fields", "is_real_number"]


def is_real_number(value: object) -> bool:
    """A Python or numpy int or float, not a bool."""
    return isinstance(value, (int, float, np.integer, np.floating)) and not isinstance(value, (bool, np.bool_))


_NUMBER, _OPTIONAL_NUMBER, _NUMBERS = "a number", "a number or None", "numbers"


@functools.cache
def _number_fields(cls: type) -> tuple[tuple[str, str], ...]:
    """``(field, kind)`` of the dataclass's fields declared as numbers: ``float`` / ``int``,
    either of them or None, or a tuple of them (resolved type hints, so the spelling of the
    annotation does not matter)."""
    hints = typing.get_type_hints(cls)
    out = []
    for f in dataclasses.fields(cls):
        hint = hints[f.name]
        origin, args = typing.get_origin(hint), typing.get_args(hint)
        if hint in (float, int):
            out.append((f.name, _NUMBER))
        elif origin in (typing.Union, types.UnionType) and set(args) <= {float, int, type(None)} and type(None) in args:
            out.append((f.name, _OPTIONAL_NUMBER))
        elif origin is tuple and args and set(a for a in args if a is not Ellipsis) <= {float, int}:
            out.append((f.name, _NUMBERS))
    return tuple(out)


def check_number_fields(params: Any) -> None:
    """Raise ``TypeError`` naming the field where a number field of the dataclass ``params``
    (:func:`_number_fields`) holds something else; a tuple field takes any sequence or 1-d array
    of numbers. The ranges are the dataclass's own checks, which may then compare safely."""
    cls = type(params)
    for name, kind in _number_fields(cls):
        value = getattr(params, name)
        if kind == _NUMBER:
            ok = is_real_number(value)
        elif kind == _OPTIONAL_NUMBER:
            ok = value is None or is_real_number(value)
        else:
            seq = value.tolist() if isinstance(value, np.ndarray) and value.ndim == 1 else value
            ok = isinstance(seq, (tuple, list)) and all(is_real_number(v) for v in seq)
        if not ok:
            raise TypeError(f"{cls.__name__}.{name} must be {kind}, got {value!r}")
