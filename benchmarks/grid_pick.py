"""The rule and command line the settings grids share (``flexible_settings.py`` and
``acados_flexible_settings.py``): of the grid points whose every case is admissible, the
one whose slowest case is fastest."""

from __future__ import annotations

import argparse
from collections.abc import Callable, Hashable, Iterable


def grid_arguments(description: str, argv: list[str] | None) -> argparse.Namespace:
    """The flexible-suite grids' command line: --json, --repeats, --duration."""
    parser = argparse.ArgumentParser(description=description)
    parser.add_argument("--json", help="write the grid's rows and the pick here")
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--duration", type=float, default=None,
                        help="simulated time per run [s] (default: the case's 2.5 s)")  # fmt: skip
    return parser.parse_args(argv)


def fastest_admissible(
    rows: list[dict],
    points: Iterable[Hashable],
    point_of: Callable[[dict], Hashable],
    admissible: Callable[[dict], bool],
    time_key: str,
) -> Hashable | None:
    """The grid point whose rows (one per case) are all admissible and whose largest
    ``row[time_key]`` is the smallest; None when no point qualifies.

    Args:
        rows: The grid's rows, each with its point (``point_of``) and ``time_key`` [s].
        points: The grid's points, in the order ties are broken (the first wins).
        point_of: A row's grid point.
        admissible: Whether a row meets the floors.
        time_key: The row's time figure to compare.
    """
    best, best_time = None, float("inf")
    for point in points:
        mine = [r for r in rows if point_of(r) == point]
        if not mine or not all(admissible(r) for r in mine):
            continue
        slowest = max(r[time_key] for r in mine)
        if slowest < best_time:
            best, best_time = point, slowest
    return best
