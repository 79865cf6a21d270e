"""Waypoint CSV files: every bad input is a PathError that names the place; round trips."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from predictive_control.errors import PathError, PredictiveControlError
from predictive_control.task.path_files import read_path_csv, write_path_csv
from predictive_control.task.trajectory import WaypointPath

POSITION_TOL = 1e-12
"""The spline interpolates: at a waypoint only rounding error separates it from the data."""

JUMP_STEP_S = 1e-6
"""Half-width [s] of the window straddling a waypoint in the continuity checks."""

JUMP_TOL = 1e-4
"""Allowed change of velocity/acceleration across 2 * JUMP_STEP_S. With the test's data
acceleration and jerk stay below 50 (m/s^2, m/s^3), so a C2 spline changes by < 1e-4 there,
while a C1-only interpolant (e.g. PCHIP) jumps by ~40 m/s^2 in acceleration."""


def _write(tmp_path: Path, text: str, name: str = "path.csv") -> Path:
    file = tmp_path / name
    file.write_text(text, encoding="utf-8")
    return file


def _error(file: Path, **kwargs) -> PathError:
    with pytest.raises(PathError) as info:
        read_path_csv(file, **kwargs)
    return info.value


def _assert_names(err: PathError, file: Path, row: int | None, column: str | None) -> None:
    """The error carries and prints the file, the data row and the column."""
    message = str(err)
    assert err.file == str(file)
    assert str(file) in message
    assert err.row == row
    assert err.column == column
    if row is not None:
        assert f"row {row}" in message
    if column is not None:
        assert f"column '{column}'" in message


# --- the file itself -------------------------------------------------------------------


def test_missing_file_is_path_error(tmp_path):
    """A file that does not exist raises PathError naming it and saying 'not found'."""
    file = tmp_path / "absent.csv"
    err = _error(file)
    _assert_names(err, file, None, None)
    assert "not found" in str(err)


def test_directory_is_path_error(tmp_path):
    """A directory given as the waypoint file raises PathError saying it is a directory."""
    err = _error(tmp_path)
    assert "directory" in str(err)
    assert str(tmp_path) in str(err)


def test_binary_file_is_path_error(tmp_path):
    """A file that is not UTF-8 text raises PathError asking for UTF-8."""
    file = tmp_path / "path.csv"
    file.write_bytes(b"t,x,y\n\xff\xfe\x00\x81,1,2\n")
    err = _error(file)
    assert "UTF-8" in str(err)
    _assert_names(err, file, None, None)


@pytest.mark.parametrize("text", ["", "\n\n  \n", "# only a comment\n  # another\n"])
def test_empty_file_is_path_error(tmp_path, text):
    """A file without any content line raises PathError saying it is empty and what to write."""
    file = _write(tmp_path, text)
    err = _error(file)
    _assert_names(err, file, None, None)
    assert "empty" in str(err)
    assert "t,x,y" in str(err)


# --- the header ------------------------------------------------------------------------


def test_missing_header_is_path_error(tmp_path):
    """A file starting with numbers raises PathError asking for the header t,x,y(,z)."""
    file = _write(tmp_path, "0,1,2\n1,2,3\n")
    err = _error(file)
    _assert_names(err, file, None, None)
    assert "header" in str(err)
    assert "t,x,y" in str(err) and "t,x,y,z" in str(err)


@pytest.mark.parametrize(
    ("header", "missing"),
    [("t,x", "y"), ("x,y", "t"), ("t,y,z", "x"), ("t,x,z", "y"), ("t", "x")],
)
def test_missing_column_is_path_error(tmp_path, header, missing):
    """A header lacking a column raises PathError naming that column and the expected ones."""
    file = _write(tmp_path, f"{header}\n")
    err = _error(file)
    _assert_names(err, file, None, missing)
    assert "lacks" in str(err)
    assert "t,x,y" in str(err)


@pytest.mark.parametrize(("header", "unknown"), [("t,x,y,w", "w"), ("time,x,y", "time")])
def test_unknown_column_is_path_error(tmp_path, header, unknown):
    """A header with a column other than t, x, y, z raises PathError naming it."""
    file = _write(tmp_path, f"{header}\n0,1,2\n1,2,3\n")
    err = _error(file)
    _assert_names(err, file, None, unknown)
    assert "unknown column" in str(err)
    assert "t,x,y" in str(err)


def test_duplicate_column_is_path_error(tmp_path):
    """A header naming a column twice raises PathError naming that column."""
    file = _write(tmp_path, "t,x,x,y\n0,1,1,2\n1,2,2,3\n")
    err = _error(file)
    _assert_names(err, file, None, "x")
    assert "twice" in str(err)


# --- the cells -------------------------------------------------------------------------


def test_non_numeric_cell_is_path_error(tmp_path):
    """A cell that is not a number raises PathError naming data row, column and line."""
    file = _write(tmp_path, "# comment\nt,x,y\n\n0,1,2\n# comment\n1,abc,3\n")
    err = _error(file)
    _assert_names(err, file, 2, "x")
    assert "'abc' is not a number" in str(err)
    assert "line 6" in str(err)


def test_empty_cell_is_path_error(tmp_path):
    """An empty cell raises PathError naming data row and column."""
    file = _write(tmp_path, "t,x,y\n0,1,2\n1, ,3\n")
    err = _error(file)
    _assert_names(err, file, 2, "x")
    assert "empty cell" in str(err)


@pytest.mark.parametrize("cell", ["nan", "NaN", "inf", "-inf", "Infinity", "1e999"])
def test_non_finite_cell_is_path_error(tmp_path, cell):
    """NaN, infinity and overflowing numbers raise PathError naming data row and column."""
    file = _write(tmp_path, f"t,x,y\n0,1,2\n1,2,{cell}\n")
    err = _error(file)
    _assert_names(err, file, 2, "y")
    assert "not finite" in str(err)


@pytest.mark.parametrize("second_time", ["0", "-0.5"])
def test_time_not_increasing_is_path_error(tmp_path, second_time):
    """A time not after the previous row's raises PathError naming data row and column t."""
    file = _write(tmp_path, f"t,x,y\n0,1,2\n{second_time},2,3\n3,3,3\n")
    err = _error(file)
    _assert_names(err, file, 2, "t")
    assert "strictly increasing" in str(err)


@pytest.mark.parametrize("n_rows", [0, 1])
def test_fewer_than_two_rows_is_path_error(tmp_path, n_rows):
    """A file with fewer than two waypoints raises PathError saying how many it found."""
    file = _write(tmp_path, "t,x,y\n" + "0,1,2\n" * n_rows)
    err = _error(file)
    _assert_names(err, file, None, None)
    assert f"at least two waypoints, found {n_rows}" in str(err)


def test_short_row_is_path_error(tmp_path):
    """A row with too few cells raises PathError naming data row and first missing column."""
    file = _write(tmp_path, "t,x,y,z\n0,1,2,3\n1,2\n")
    err = _error(file)
    _assert_names(err, file, 2, "y")
    assert "2 cell(s) but the header has 4" in str(err)


def test_long_row_is_path_error(tmp_path):
    """A row with too many cells raises PathError naming data row and the last column."""
    file = _write(tmp_path, "t,x,y\n0,1,2,\n1,2,3\n")
    err = _error(file)
    _assert_names(err, file, 1, None)
    assert "4 cells but the header has 3" in str(err)
    assert "after column 'y'" in str(err)


def test_unknown_plane_is_path_error(tmp_path):
    """An unknown plane raises PathError listing the planes that exist."""
    file = _write(tmp_path, "t,x,y\n0,1,2\n1,2,3\n")
    err = _error(file, plane="xw")
    assert "'xw'" in str(err) and "xy, xz, yz" in str(err)


def test_path_error_is_a_toolkit_error():
    """PathError derives from the toolkit's root exception (the command line relies on it)."""
    assert issubclass(PathError, PredictiveControlError)


# --- valid files -----------------------------------------------------------------------


def test_whitespace_comments_and_crlf_are_accepted(tmp_path):
    """Spaces around cells, comments, blank lines, CRLF and a BOM do not change the numbers."""
    text = "\ufeff# waypoints\r\n  T , X ,Y \r\n\r\n 0 , 1.5, -2 \r\n  # mid\r\n1,2.5,  3e-1\r\n"
    path = read_path_csv(_write(tmp_path, text))
    np.testing.assert_array_equal(path.times_s, [0.0, 1.0])
    np.testing.assert_array_equal(path.points, [[1.5, -2.0], [2.5, 0.3]])


def test_column_order_is_free(tmp_path):
    """Columns may come in any order; points are ordered x, y, z."""
    path = read_path_csv(_write(tmp_path, "z,y,t,x\n3,2,0,1\n6,5,1,4\n"))
    np.testing.assert_array_equal(path.times_s, [0.0, 1.0])
    np.testing.assert_array_equal(path.points, [[1, 2, 3], [4, 5, 6]])


@pytest.mark.parametrize(("plane", "axes"), [("xy", (0, 1)), ("xz", (0, 2)), ("yz", (1, 2))])
def test_plane_sets_axes_of_planar_file(tmp_path, plane, axes):
    """A t,x,y file lives in the plane given by ``plane``."""
    path = read_path_csv(_write(tmp_path, "t,x,y\n0,1,2\n1,2,3\n"), plane=plane)
    assert path.axes == axes


def test_spatial_file_prescribes_three_axes(tmp_path):
    """A t,x,y,z file prescribes all three world axes whatever ``plane`` says."""
    path = read_path_csv(_write(tmp_path, "t,x,y,z\n0,1,2,3\n1,2,3,4\n"), plane="yz")
    assert path.axes == (0, 1, 2)
    assert path.source == str(tmp_path / "path.csv")


def _sample_waypoints(dim: int) -> tuple[np.ndarray, np.ndarray]:
    rng = np.random.default_rng(7)
    times = np.cumsum(rng.uniform(0.5, 1.5, size=8)) - 0.5
    points = rng.uniform(-1.0, 1.0, size=(8, dim))
    return times, points


@pytest.mark.parametrize("dim", [2, 3])
def test_round_trip_is_bit_exact(tmp_path, dim):
    """write_path_csv then read_path_csv gives back the same floats bit for bit."""
    times, points = _sample_waypoints(dim)
    file = write_path_csv(tmp_path / "w.csv", times, points)
    path = read_path_csv(file)
    assert isinstance(path, WaypointPath)
    np.testing.assert_array_equal(path.times_s, times)
    np.testing.assert_array_equal(path.points, points)


@pytest.mark.parametrize("dim", [2, 3])
def test_spline_passes_through_waypoints(tmp_path, dim):
    """The path read from a file is at each waypoint at its time (to POSITION_TOL)."""
    times, points = _sample_waypoints(dim)
    path = read_path_csv(write_path_csv(tmp_path / "w.csv", times, points))
    np.testing.assert_allclose(path.position(times), points, rtol=0, atol=POSITION_TOL)


@pytest.mark.parametrize("order", [1, 2])
def test_spline_is_c2_across_waypoints(tmp_path, order):
    """Velocity (order 1) and acceleration (order 2) do not jump at interior waypoints."""
    times, points = _sample_waypoints(3)
    path = read_path_csv(write_path_csv(tmp_path / "w.csv", times, points))
    interior = times[1:-1]
    before = path.evaluate(interior - JUMP_STEP_S)[order]
    after = path.evaluate(interior + JUMP_STEP_S)[order]
    scale = np.max(np.abs(path.evaluate(np.linspace(times[0], times[-1], 400))[order]))
    assert scale > 0.1, "the test data must move, else continuity is trivial"
    np.testing.assert_allclose(after, before, rtol=0, atol=JUMP_TOL)


def test_spline_derivatives_match_finite_differences(tmp_path):
    """Velocity and acceleration are the time derivatives of position (central differences)."""
    times, points = _sample_waypoints(2)
    path = read_path_csv(write_path_csv(tmp_path / "w.csv", times, points))
    t = np.linspace(times[0] + 0.01, times[-1] - 0.01, 57)
    h = 1e-5
    p_minus, v_minus, _ = path.evaluate(t - h)
    p_plus, v_plus, _ = path.evaluate(t + h)
    _, v, a = path.evaluate(t)
    # central differences with h = 1e-5 s: truncation h^2 / 6 x the third (fourth)
    # derivative, < 1e-9 for jerks below 50, plus rounding eps |p| / h ~ 1e-11; the
    # tolerances also cover the spline's jumps of the third derivative at the waypoints
    np.testing.assert_allclose((p_plus - p_minus) / (2 * h), v, atol=1e-6)
    np.testing.assert_allclose((v_plus - v_minus) / (2 * h), a, atol=1e-5)


@pytest.mark.parametrize(
    ("times", "points", "needle"),
    [
        ([0.0, 1.0], [[0.0, 0.0, 0.0, 0.0]] * 2, "shape"),
        ([0.0], [[0.0, 0.0]], "at least two"),
        ([0.0, 1.0], [[0.0, np.nan], [1.0, 1.0]], "not finite"),
        ([0.0, 0.0], [[0.0, 0.0], [1.0, 1.0]], "strictly increasing"),
    ],
)
def test_write_rejects_bad_waypoints(tmp_path, times, points, needle):
    """write_path_csv refuses waypoints read_path_csv would refuse, and writes nothing."""
    file = tmp_path / "w.csv"
    with pytest.raises(PathError, match=needle):
        write_path_csv(file, times, points)
    assert not file.exists()
