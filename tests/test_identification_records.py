"""Motion records: what the identification reads, and what it refuses with one line.

A CSV log written from a record reads back to the same numbers; a log with a missing
column, a wrong unit, a cell that is not a number, a time that does not increase or is not
uniform, or too few samples is refused, naming the file, the column or row and the fix. A
noisy ``track`` result gives the sensor's readings, not the plant's state.
"""

from __future__ import annotations

import numpy as np
import pytest

from predictive_control import load_robot
from predictive_control.errors import RecordError
from predictive_control.experiments.benchmark_arms import load_benchmark
from predictive_control.identification import (
    MotionRecord,
    read_record,
    read_record_csv,
    record_from_result,
    write_record_csv,
)
from predictive_control.identification.excitation import ExcitationSettings, run_excitation
from predictive_control.identification.record_csv import expected_columns
from predictive_control.sim.result import SimulationResult


@pytest.fixture(scope="module")
def robot():
    return load_robot("planar_3dof", load_visuals=False)


@pytest.fixture(scope="module")
def noisy_result(robot):
    """A 0.5 s excitation with a noisy sensor (its readings saved with the result)."""
    q0 = load_benchmark("3dof").q0
    return run_excitation(
        robot, q0, ExcitationSettings(duration_s=0.5, ramp_s=0.1), noise_q=1e-3, noise_v=1e-2
    )


def write_csv(path, header, rows) -> str:
    text = ",".join(header) + "\n" + "\n".join(",".join(str(x) for x in r) for r in rows) + "\n"
    path.write_text(text)
    return str(path)


def good_rows(n: int = 40, dt: float = 1e-3) -> list[list[float]]:
    t = np.arange(n) * dt
    return [[ti, 0.1, 0.2, 0.3 + ti, 0.0, 0.0, 1.0, 0.5, -0.5] for ti in t]


HEADER = ["t [s]", "q_A1 [rad]", "q_A2 [rad]", "q_A3 [rad]", "v_A1 [rad/s]", "v_A2 [rad/s]",
          "v_A3 [rad/s]", "tau_A1 [N m]", "tau_A2 [N m]"]  # fmt: skip


def test_header_is_the_documented_one(robot):
    """A record of the 3DoF arm has t, q and v per joint and tau per motor, with units."""
    assert expected_columns(robot) == HEADER


def test_csv_round_trip_keeps_every_number(robot, noisy_result, tmp_path):
    """A record written as CSV reads back to the same arrays (17 significant digits)."""
    record = record_from_result(noisy_result, robot, "run")
    path = write_record_csv(record, robot, tmp_path / "log.csv")
    back = read_record_csv(path, robot)
    for name in ("t", "q", "v", "tau"):
        assert np.array_equal(getattr(back, name), getattr(record, name)), name
    assert back.a is None


def test_noisy_result_gives_the_sensor_readings(robot, noisy_result):
    """A noisy run's record holds what the controller measured, and no q''."""
    record = record_from_result(noisy_result, robot)
    assert np.array_equal(record.q, noisy_result.q_measured)
    assert not np.array_equal(record.q, noisy_result.q)
    assert record.a is None and record.noise["q_std_rad"] == 1e-3


def test_readings_survive_save_and_load(noisy_result, tmp_path):
    """result.npz keeps the sensor's readings."""
    noisy_result.save(tmp_path)
    back = SimulationResult.load(tmp_path)
    assert np.array_equal(back.q_measured, noisy_result.q_measured)
    assert np.array_equal(back.v_measured, noisy_result.v_measured)


def test_noisy_result_without_readings_is_refused(robot, noisy_result, tmp_path):
    """A noisy run saved without its readings (an older file) is refused, not read as if
    the plant's true state had been measured."""
    noisy_result.q_measured = None
    noisy_result.save(tmp_path)
    with pytest.raises(RecordError, match="holds no readings"):
        read_record(tmp_path, robot)


def _set(rows, row: int, column: int, value):
    """The rows with one cell replaced."""
    out = [list(r) for r in rows]
    out[row][column] = value
    return out


def _shift_time(rows, first: int, by: float):
    """The rows with the time of every row from ``first`` on shifted by ``by``."""
    return [[r[0] + (by if i >= first else 0.0), *r[1:]] for i, r in enumerate(rows)]


BAD_CSV = {
    "missing column": (HEADER[:-1], lambda r: [x[:-1] for x in r], "missing column(s) tau_A2"),
    "degrees": ([c.replace("q_A2 [rad]", "q_A2 [deg]") for c in HEADER], None, "[deg]"),
    "no unit": ([c.replace(" [rad/s]", "") for c in HEADER], None, "unit must be [rad/s]"),
    "unknown joint": ([*HEADER, "q_A9 [rad]"], lambda r: [[*x, 0] for x in r], "no joint 'A9'"),
    "not a number": (HEADER, lambda r: _set(r, 5, 2, "abc"),
                     "row 6, column 'q_A2 [rad]': 'abc' is not a number"),
    "nan": (HEADER, lambda r: _set(r, 7, 4, "nan"), "row 8, column 'v_A1': nan is not a finite"),
    "time repeats": (HEADER, lambda r: _set(r, 4, 0, r[3][0]),
                     "row 5, column 't': time 0.003 s does not increase"),
    "time jitters": (HEADER, lambda r: _shift_time(r, 10, 5e-4), "not uniform"),
    "too short": (HEADER, lambda r: r[:5], "5 samples are too few"),
}  # fmt: skip
"""Broken logs: (header, how the rows are broken, what the error says)."""


@pytest.mark.parametrize("case", sorted(BAD_CSV))
def test_bad_csv_is_refused_naming_what_is_wrong(robot, tmp_path, case):
    """Each broken log is one RecordError that names the file and the column or row."""
    header, edit, needle = BAD_CSV[case]
    rows = good_rows() if edit is None else edit(good_rows())
    path = write_csv(tmp_path / "log.csv", header, rows)
    with pytest.raises(RecordError) as info:
        read_record_csv(path, robot)
    assert needle in str(info.value)
    assert str(path) in str(info.value)
    assert info.value.exit_code == 12


def test_unknown_columns_are_named_in_a_note(robot, tmp_path):
    """A column the identification does not use is named, not silently dropped."""
    path = write_csv(tmp_path / "log.csv", [*HEADER, "current_A1 [A]"],
                     [[*r, 1.0] for r in good_rows()])  # fmt: skip
    record = read_record_csv(path, robot)
    assert record.notes == ("columns not used: current_A1 [A]",)


def test_accelerations_for_some_joints_only_are_refused(robot, tmp_path):
    """a_JOINT for some joints but not all: refused (all or none)."""
    path = write_csv(tmp_path / "log.csv", [*HEADER, "a_A1 [rad/s^2]"],
                     [[*r, 0.0] for r in good_rows()])  # fmt: skip
    with pytest.raises(RecordError, match="not for a_A2, a_A3"):
        read_record_csv(path, robot)


def test_record_of_another_robot_is_refused(robot):
    """A record whose sizes are not the robot's is refused with the robot's joints."""
    n = 30
    record = MotionRecord(np.arange(n) * 1e-3, np.zeros((n, 4)), np.zeros((n, 4)), None,
                          np.zeros((n, 2)), "other")  # fmt: skip
    with pytest.raises(RecordError, match="joints: A1, A2, A3"):
        record.check_robot(robot)


def test_missing_record_file_is_refused(robot, tmp_path):
    """A path that holds no record: one line naming it."""
    with pytest.raises(RecordError, match="no such record"):
        read_record(tmp_path / "nothing", robot)
