"""Checks of settings values, shared by every settings type (``__post_init__``).

Each raises :class:`~predictive_control.errors.SettingsError` (a ``ValueError``), or its
:class:`~predictive_control.errors.SettingsTypeError` (also a ``TypeError``) when the value
is not of the kind the field takes, naming the field and what it takes, so that
``SimulationSettings(dt_s="0.001")`` and ``DivergenceBounds(max_speed=-1)`` fail where they
are written, with the field's name.
"""

from __future__ import annotations

import math
import numbers

from .errors import SettingsError, SettingsTypeError


def real(name: str, value: object, unit: str = "") -> float:
    """``value`` as a float; a bool, a string or None is a type error."""
    if isinstance(value, bool) or not isinstance(value, numbers.Real):
        what = f"a number{f' in {unit}' if unit else ''}"
        raise SettingsTypeError(name, value, f"{what}, not {type(value).__name__}")
    return float(value)


def positive(name: str, value: object, unit: str = "", allow_inf: bool = False) -> float:
    """A finite (or, with ``allow_inf``, infinite) number > 0."""
    x = real(name, value, unit)
    if not (x > 0 and (allow_inf or math.isfinite(x))):
        bound = "> 0" + ("" if allow_inf else " and finite")
        raise SettingsError(name, value, f"must be {bound}{f' [{unit}]' if unit else ''}")
    return x


def non_negative(name: str, value: object, unit: str = "") -> float:
    """A finite number >= 0."""
    x = real(name, value, unit)
    if not (x >= 0 and math.isfinite(x)):
        raise SettingsError(name, value, f"must be >= 0 and finite{f' [{unit}]' if unit else ''}")
    return x


def integer(name: str, value: object, minimum: int | None = None) -> int:
    """An integer (not a bool) >= ``minimum``."""
    if isinstance(value, bool) or not isinstance(value, numbers.Integral):
        raise SettingsTypeError(name, value, f"an integer, not {type(value).__name__}")
    if minimum is not None and value < minimum:
        raise SettingsError(name, value, f"must be >= {minimum}")
    return int(value)


def boolean(name: str, value: object) -> bool:
    """True or False (not 0, 1 or a string)."""
    if value is not True and value is not False:
        raise SettingsTypeError(name, value, "True or False")
    return value


def one_of(name: str, value: object, allowed: tuple) -> object:
    """One of ``allowed`` (the message lists them)."""
    if value not in allowed:
        raise SettingsError(name, value, f"use one of {', '.join(map(repr, allowed))}")
    return value


__all__ = ["boolean", "integer", "non_negative", "one_of", "positive", "real"]
