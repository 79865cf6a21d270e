"""Swept parameters and their grid: ``NAME=START:STOP:STEP`` or ``NAME=A,B,C``.

:func:`parse_parameter` reads one parameter (``STOP`` included when it lies on the grid,
whatever the float rounding); :func:`grid` spans the full grid of several. Float values
are rounded to :data:`VALUE_DIGITS` significant digits, so equal settings give equal run
keys however they were reached.
"""

from __future__ import annotations

import itertools
import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any

from ...errors import SettingsError

PARAMETERS: dict[str, type] = {
    "w_r": float,
    "w_tau": float,
    "dt_apply_s": float,
    "horizon_s": float,
    "segments": int,
    "method": str,
    "plant_stiffness": float,
    "plant_damping": float,
    "plant_mass": float,
}
"""Parameters a sweep can vary, with their type. ``plant_*`` are factors on the plant's
spring stiffness, damping and tip mass (model error; the controller's model is nominal)."""
PLANT_PARAMETERS = ("plant_stiffness", "plant_damping", "plant_mass")
"""The swept parameters that change the plant, not the controller."""
SWEEP_METHODS = ("vpc-paper", "vpc-multisegment")
"""Methods with settings to sweep."""
MAX_GRID_POINTS = 100_000
"""Largest grid accepted (guards against typos such as ``w_r=1:1e9:1``)."""
VALUE_DIGITS = 12
"""Significant digits grid values are rounded to, so 0.32 + 3 * 0.01 is 0.35 in every key."""
RANGE_TOLERANCE = 1e-9
"""Fraction of a step by which ``STOP`` may miss the grid and still be included."""
Point = Mapping[str, Any]


@dataclass(frozen=True)
class Parameter:
    """One swept parameter.

    Attributes:
        name: One of :data:`PARAMETERS`.
        values: Its values in sweep order (units of the setting, e.g. [s] for horizon_s).
    """

    name: str
    values: tuple[Any, ...]


def parse_parameter(spec: str) -> Parameter:
    """Read ``NAME=START:STOP:STEP`` or ``NAME=A,B,C`` (``NAME=A`` for one value).

    Raises:
        SettingsError: Unknown name, malformed numbers, empty or reversed range.
    """
    name, sep, text = spec.partition("=")
    name, text = name.strip(), text.strip()
    if not sep or not name or not text:
        raise SettingsError(
            "param",
            spec,
            f"write NAME=START:STOP:STEP or NAME=A,B,C; NAME one of {parameter_names()}",
        )
    if name not in PARAMETERS:
        raise SettingsError(
            "param", spec, f"unknown parameter {name!r}; use one of {parameter_names()}"
        )
    kind = PARAMETERS[name]
    if ":" in text:
        if kind is str:
            raise SettingsError("param", spec, f"{name} takes a list A,B,C, not a range")
        values = _parse_range(spec, name, text, kind)
    else:
        values = tuple(_parse_value(spec, name, item.strip(), kind) for item in text.split(","))
    if len(set(values)) != len(values):
        raise SettingsError("param", spec, "a value is listed twice")
    if kind is str and not set(values) <= set(SWEEP_METHODS):
        raise SettingsError("param", spec, f"methods to sweep: {SWEEP_METHODS}")
    return Parameter(name, values)


def grid(parameters: Sequence[Parameter]) -> list[dict[str, Any]]:
    """The full grid of several parameters (the last one varies fastest).

    Raises:
        SettingsError: A parameter appears twice or the grid has more than
            :data:`MAX_GRID_POINTS` points.
    """
    names = [p.name for p in parameters]
    for name in names:
        if names.count(name) > 1:
            raise SettingsError("param", name, "is given twice; list all its values in one")
    size = math.prod(len(p.values) for p in parameters)
    if size > MAX_GRID_POINTS:
        raise SettingsError("param", names, f"the grid has {size} points (max {MAX_GRID_POINTS})")
    return [dict(zip(names, combo)) for combo in itertools.product(*(p.values for p in parameters))]


def parameter_names() -> str:
    """The names of :data:`PARAMETERS`, comma separated (for messages)."""
    return ", ".join(PARAMETERS)


def round_value(x: float) -> float:
    """``x`` rounded to :data:`VALUE_DIGITS` significant digits."""
    return float(f"{x:.{VALUE_DIGITS}g}")


def format_value(value: Any) -> str:
    """A parameter value as text: floats to :data:`VALUE_DIGITS` digits, others ``str``."""
    return f"{value:.{VALUE_DIGITS}g}" if isinstance(value, float) else str(value)


def _parse_value(spec: str, name: str, text: str, kind: type) -> Any:
    if kind is str:
        if not text:
            raise SettingsError("param", spec, "an empty value")
        return text
    try:
        value = float(text)
    except ValueError:
        raise SettingsError("param", spec, f"{text!r} is not a number") from None
    if not math.isfinite(value):
        raise SettingsError("param", spec, f"{text!r} is not finite")
    if kind is int:
        if value != int(value):
            raise SettingsError("param", spec, f"{name} takes integers, not {text!r}")
        return int(value)
    return round_value(value)


def _parse_range(spec: str, name: str, text: str, kind: type) -> tuple[Any, ...]:
    parts = text.split(":")
    if len(parts) != 3:
        raise SettingsError("param", spec, "a range is START:STOP:STEP (three numbers)")
    start, stop, step = (_parse_value(spec, name, p.strip(), kind) for p in parts)
    if step <= 0:
        raise SettingsError("param", spec, "the step must be positive")
    if stop < start:
        raise SettingsError("param", spec, "STOP is below START")
    n = math.floor((stop - start) / step + RANGE_TOLERANCE) + 1
    if n > MAX_GRID_POINTS:
        raise SettingsError("param", spec, f"{n} values (max {MAX_GRID_POINTS})")
    if kind is int:
        return tuple(start + i * step for i in range(n))
    return tuple(round_value(start + i * step) for i in range(n))
