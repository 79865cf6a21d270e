"""The rule the settings grids share (``flexible_settings.py``, ``acados_flexible_settings.py``):
of the grid points whose every case is admissible, the one whose slowest case is fastest."""

from __future__ import annotations

from collections.abc import Callable, Hashable, Iterable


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
