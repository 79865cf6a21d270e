"""Reference paths from CSV files of timed waypoints.

A waypoint file has a header naming its columns and one waypoint per line::

    # half a figure eight, 2 s
    t, x,   y
    0.0, 1.0, 0.0
    1.0, 0.6, 0.5
    2.0, 0.2, 0.0

The header is ``t,x,y`` (a path in a world plane, chosen with ``plane``, default ``xy``)
or ``t,x,y,z`` (a spatial path), columns in any order, names case-insensitive. Whitespace
around cells, blank lines and comment lines (first non-blank character ``#``) are allowed.
Times are in [s], coordinates in [m]. The waypoints are interpolated by the C2 cubic spline
of :class:`~predictive_control.trajectory.WaypointPath`.

Every problem with a file raises :class:`~predictive_control.errors.PathError` naming the
file, the data row (``PathError.row``: 1-based, counting data lines only, so the header,
blank and comment lines are not counted; the message adds the file's 1-based line number)
and the column, and saying how to fix it.
"""

from __future__ import annotations

import csv
import math
import os
import re
from collections.abc import Sequence
from pathlib import Path

import numpy as np

from ..errors import PathError
from .trajectory import PLANES, WaypointPath

PLANAR_COLUMNS = ("t", "x", "y")
"""Columns of a path in a world plane."""

SPATIAL_COLUMNS = ("t", "x", "y", "z")
"""Columns of a spatial path."""

_EXPECTED = "expected the header t,x,y (planar path) or t,x,y,z (spatial path)"
_LINE_BREAK = re.compile(r"\r\n|\r|\n")


def read_path_csv(path: str | os.PathLike[str], *, plane: str = "xy") -> WaypointPath:
    """Read a waypoint file into a C2 cubic-spline path.

    Args:
        path: CSV file with header ``t,x,y`` or ``t,x,y,z`` (see the module docstring).
        plane: World plane of a ``t,x,y`` file: ``"xy"``, ``"xz"`` or ``"yz"``; the
            columns ``x`` and ``y`` then hold the plane's first and second world
            coordinates [m]. Ignored for ``t,x,y,z`` files.

    Returns:
        The path r_d(t) through the waypoints, with ``source`` set to the file name.

    Raises:
        PathError: The file is missing, unreadable or empty; the header is missing, lacks
            columns or has unknown ones; a cell is empty, not a number, NaN or infinite;
            a row has too few or too many cells; time is not strictly increasing; fewer
            than two waypoints. ``row`` is the 1-based data row (header, blank and comment
            lines not counted); the message also gives the file's line number.
    """
    file = os.fspath(path)
    if plane not in PLANES:
        raise PathError(
            f"plane {plane!r} unknown", file=file, hint=f"use one of {', '.join(PLANES)}"
        )
    lines = _content_lines(_read_text(file), file)
    if not lines:
        raise PathError(
            "the file is empty (only blank or comment lines, if any)",
            file=file,
            hint=f"{_EXPECTED}, then one waypoint per line",
        )
    header_line, header_cells = lines[0]
    columns = _check_header(header_cells, header_line, file)
    width = len(columns)
    order = [columns.index(c) for c in (SPATIAL_COLUMNS if width == 4 else PLANAR_COLUMNS)]

    rows: list[list[float]] = []
    for row, (line_no, cells) in enumerate(lines[1:], start=1):
        _check_width(cells, columns, file, row, line_no)
        values = [
            _number(raw, col, file, row, line_no) for raw, col in zip(cells, columns, strict=True)
        ]
        rows.append([values[i] for i in order])
        if row > 1 and not rows[-1][0] > rows[-2][0]:
            raise PathError(
                f"time {rows[-1][0]!r} s is not after the previous row's {rows[-2][0]!r} s "
                f"(line {line_no})",
                file=file,
                row=row,
                column="t",
                hint="waypoint times must be strictly increasing; sort the rows or fix t",
            )
    if len(rows) < 2:
        raise PathError(
            f"needs at least two waypoints, found {len(rows)}",
            file=file,
            hint="add data rows below the header, one waypoint per line",
        )
    data = np.array(rows, dtype=float)
    return WaypointPath(times_s=data[:, 0], points=data[:, 1:], plane=plane, source=file)


def write_path_csv(
    path: str | os.PathLike[str],
    times: Sequence[float] | np.ndarray,
    points: Sequence[Sequence[float]] | np.ndarray,
) -> Path:
    """Write waypoints as a CSV file that :func:`read_path_csv` reads back exactly.

    Numbers are written with ``repr`` (shortest round-tripping form), so reading the file
    gives the same floats bit for bit.

    Args:
        path: File to write (overwritten if it exists).
        times: Strictly increasing waypoint times [s], shape (N,), N >= 2.
        points: Waypoints [m], shape (N, 2) (header ``t,x,y``) or (N, 3) (``t,x,y,z``).

    Returns:
        The path of the written file.

    Raises:
        PathError: Wrong shapes, non-finite values or times not strictly increasing
            (checked before anything is written).
    """
    file = os.fspath(path)
    t = np.asarray(times, dtype=float)
    p = np.asarray(points, dtype=float)
    if t.ndim != 1 or p.ndim != 2 or p.shape[0] != t.size or p.shape[1] not in (2, 3):
        raise PathError(
            f"times must have shape (N,) and points (N, 2) or (N, 3), got {t.shape} and {p.shape}",
            file=file,
        )
    if t.size < 2:
        raise PathError(f"needs at least two waypoints, got {t.size}", file=file)
    bad = ~np.isfinite(t) | ~np.all(np.isfinite(p), axis=1)
    if np.any(bad):
        raise PathError("waypoint is not finite", file=file, row=int(np.argmax(bad)) + 1)
    if np.any(np.diff(t) <= 0):
        raise PathError(
            "time is not strictly increasing",
            file=file,
            row=int(np.argmax(np.diff(t) <= 0)) + 2,
            column="t",
        )
    header = SPATIAL_COLUMNS if p.shape[1] == 3 else PLANAR_COLUMNS
    with open(file, "w", newline="", encoding="utf-8") as fh:
        writer = csv.writer(fh, lineterminator="\n")
        writer.writerow(header)
        for ti, pi in zip(t, p, strict=True):
            writer.writerow([repr(float(ti)), *(repr(float(v)) for v in pi)])
    return Path(file)


def _read_text(file: str) -> str:
    p = Path(file)
    if not p.exists():
        raise PathError("file not found", file=file, hint="check the path of the waypoint file")
    if p.is_dir():
        raise PathError("is a directory, not a CSV file", file=file)
    try:
        return p.read_text(encoding="utf-8-sig")
    except UnicodeDecodeError:
        raise PathError(
            "not a text file (UTF-8 expected)", file=file, hint="save the file as UTF-8 CSV"
        ) from None
    except OSError as exc:
        raise PathError(f"cannot be read: {exc.strerror}", file=file) from None


def _content_lines(text: str, file: str) -> list[tuple[int, list[str]]]:
    """(1-based line number, stripped cells) of every line that is not blank or comment."""
    out = []
    for line_no, line in enumerate(_LINE_BREAK.split(text), start=1):
        stripped = line.strip()
        if not stripped or stripped.startswith("#"):
            continue
        try:
            cells = next(csv.reader([stripped], skipinitialspace=True))
        except csv.Error as exc:
            raise PathError(
                f"cannot be split into cells: {exc} (line {line_no})", file=file
            ) from None
        out.append((line_no, [c.strip() for c in cells]))
    return out


def _check_header(cells: list[str], line_no: int, file: str) -> list[str]:
    """Column names of the header line, validated; raises PathError naming the column."""
    names = [c.lower() for c in cells]
    if all(_is_number(c) for c in cells):
        raise PathError(
            f"the first line is data, not a header (line {line_no})",
            file=file,
            hint=f"{_EXPECTED}; add it as the first line",
        )
    seen: set[str] = set()
    for name in names:
        if name not in SPATIAL_COLUMNS:
            raise PathError(
                f"unknown column in the header (line {line_no})",
                file=file,
                column=name,
                hint=f"{_EXPECTED}; rename or remove the column",
            )
        if name in seen:
            raise PathError(
                f"column appears twice in the header (line {line_no})",
                file=file,
                column=name,
                hint=f"{_EXPECTED}; remove the duplicate",
            )
        seen.add(name)
    wanted = SPATIAL_COLUMNS if "z" in seen else PLANAR_COLUMNS
    missing = [c for c in wanted if c not in seen]
    if missing:
        raise PathError(
            f"header lacks column(s) {', '.join(missing)} (line {line_no})",
            file=file,
            column=missing[0],
            hint=f"{_EXPECTED}; add the missing column(s)",
        )
    return names


def _check_width(cells: list[str], columns: list[str], file: str, row: int, line_no: int) -> None:
    if len(cells) < len(columns):
        raise PathError(
            f"has {len(cells)} cell(s) but the header has {len(columns)} "
            f"({','.join(columns)}) (line {line_no})",
            file=file,
            row=row,
            column=columns[len(cells)],
            hint="give every row one value per header column",
        )
    if len(cells) > len(columns):
        raise PathError(
            f"has {len(cells)} cells but the header has {len(columns)} "
            f"({','.join(columns)}): extra cell after column '{columns[-1]}' (line {line_no})",
            file=file,
            row=row,
            hint="remove the extra cells (a trailing comma counts as one)",
        )


def _number(raw: str, column: str, file: str, row: int, line_no: int) -> float:
    if raw == "":
        raise PathError(
            f"empty cell (line {line_no})",
            file=file,
            row=row,
            column=column,
            hint="write a number",
        )
    try:
        value = float(raw)
    except ValueError:
        raise PathError(
            f"{raw!r} is not a number (line {line_no})",
            file=file,
            row=row,
            column=column,
            hint="write a decimal number such as 0.25 or 1e-3",
        ) from None
    if not math.isfinite(value):
        raise PathError(
            f"{raw!r} is not finite (line {line_no})",
            file=file,
            row=row,
            column=column,
            hint="NaN and infinity are not positions or times; write a finite number",
        )
    return value


def _is_number(text: str) -> bool:
    try:
        float(text)
    except ValueError:
        return False
    return True


__all__ = ["PLANAR_COLUMNS", "SPATIAL_COLUMNS", "read_path_csv", "write_path_csv"]
