"""The stability edge of one parameter, found by bisection (the paper's Table 6).

:func:`find_boundary` bisects between a stable and an unstable value of one parameter,
on the grid ``stable + k * resolution``; with several runs in flight each round tries that
many values (a multisection). Every run goes to the sweep's table and is reused from it.
"""

from __future__ import annotations

import math
import os
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

from ...errors import BracketError, SettingsError
from .driver import run_all
from .execution import DEFAULT_EXECUTION, Execution
from .grid import PARAMETERS, RANGE_TOLERANCE, parameter_names, round_value
from .runs import SweepBase, plan_runs
from .table import ResultTable


@dataclass(frozen=True)
class Boundary:
    """A stability edge of one parameter, found to a resolution.

    Attributes:
        parameter: The parameter.
        stable_value: The stable value closest to the edge (on the grid
            ``stable + k * resolution`` started at the given stable value).
        unstable_value: The nearest unstable value beyond it (|difference| <= resolution).
        resolution: Requested resolution (units of the parameter).
        rows: Rows of every run the search used, in parameter order.
    """

    parameter: str
    stable_value: float
    unstable_value: float
    resolution: float
    rows: tuple[dict[str, Any], ...]


def find_boundary(
    parameter: str,
    stable_value: float,
    unstable_value: float,
    resolution: float,
    base: SweepBase,
    table: str | os.PathLike[str],
    execution: Execution = DEFAULT_EXECUTION,
) -> Boundary:
    """Bisect between a stable and an unstable value until they are ``resolution`` apart.

    The values tried lie on the grid ``stable_value + k * resolution`` (the paper's Table 6
    reads "600 unstable, 700 first stable" on a grid of 100), so the result names the last
    stable grid value and the first unstable one. With several slots in flight, each
    round tries that many evenly spaced values (a multisection). If stability is not
    monotonic in the bracket, the edge nearest the stable value is returned. Every run is
    appended to the table (``kind = "boundary"``) and runs already there are reused.

    Raises:
        SettingsError: Not a numeric parameter, or resolution not positive.
        BracketError: ``stable_value`` is unstable or ``unstable_value`` is stable.
    """
    kind = PARAMETERS.get(parameter)
    if kind not in (int, float):
        raise SettingsError("boundary", parameter, f"a numeric parameter of {parameter_names()}")
    if not (math.isfinite(resolution) and resolution > 0):
        raise SettingsError("resolution", resolution, "must be positive")
    s0, u0 = (
        int(v) if kind is int else round_value(float(v)) for v in (stable_value, unstable_value)
    )
    if s0 == u0:
        raise BracketError("unstable", unstable_value, "must differ from the stable value")
    direction = 1.0 if u0 > s0 else -1.0
    n = max(1, math.ceil(abs(u0 - s0) / resolution - RANGE_TOLERANCE))

    def value(k: int) -> Any:
        if k >= n:
            return u0
        x = s0 + direction * k * resolution
        return int(round(x)) if kind is int else round_value(x)

    seen: dict[int, dict[str, Any]] = {}
    with ResultTable(table) as tab:

        def evaluate(indices: list[int]) -> None:
            runs = plan_runs(base, [{parameter: value(k)} for k in indices], kind="boundary")
            rows, _ = run_all(runs, tab, execution, label=f"edge {parameter}")
            seen.update(zip(indices, rows))

        evaluate([0, n])
        if not seen[0]["stable"]:
            raise BracketError(
                "stable", stable_value, f"that {parameter} is unstable ({_verdict(seen[0])})"
            )
        if seen[n]["stable"]:
            raise BracketError(
                "unstable",
                unstable_value,
                f"that {parameter} is stable ({_verdict(seen[n])}); give one beyond the edge",
            )
        lo, hi = 0, n
        slots = _slots(execution)
        while hi - lo > 1:
            p = min(slots, hi - lo - 1)
            inner = sorted({lo + max(1, round(j * (hi - lo) / (p + 1))) for j in range(1, p + 1)})
            evaluate([k for k in inner if lo < k < hi])
            for k in [k for k in inner if lo < k < hi]:
                if not seen[k]["stable"]:
                    hi = k
                    break
                lo = k
    rows = tuple(seen[k] for k in sorted(seen, key=value))
    return Boundary(parameter, value(lo), value(hi), resolution, rows)


def _slots(execution: Execution) -> int:
    if execution.executor is not None:
        return max(1, execution.slots)
    if execution.scheduler is not None:
        return 2
    return max(1, execution.workers)


def _verdict(row: Mapping[str, Any]) -> str:
    e = row.get("max_error_m")
    err = f", max |E_r| = {e:.3g} m" if isinstance(e, (int, float)) else ""
    return f"status {row.get('status')}{err}"
