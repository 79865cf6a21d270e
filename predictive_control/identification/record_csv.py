"""Motion records as CSV files, as a robot's log would be written.

One header row, then one row per sample; lines starting with ``#`` are comments. Each
header cell is a column name and its unit in brackets::

    t [s], q_A1 [rad], q_A2 [rad], q_A3 [rad], v_A1 [rad/s], v_A2 [rad/s], v_A3 [rad/s],
    tau_A1 [N m], tau_A2 [N m]

* ``t [s]``: the sample time, increasing with a uniform step;
* ``q_JOINT``: the joint's position, [rad] (a prismatic joint: [m]); a continuous joint's
  angle (not its cos, sin);
* ``v_JOINT``: its velocity, [rad/s] ([m/s]);
* ``a_JOINT`` (optional, for every joint or none): its measured acceleration [rad/s^2]
  ([m/s^2]); without it q'' is differentiated from the record;
* ``tau_JOINT``: the torque of the motor driving the joint, [N m] ([N]), for every
  motor-driven joint (one per column of the robot's H).

Columns may come in any order. A missing column, a unit that is not the one above (degrees
are refused, not converted), a cell that is not a number or a column of the ``q_``/``v_``/
``a_``/``tau_`` kind for a joint the robot does not have is refused, naming the column;
other columns are not used and are named in the record's notes.
"""

from __future__ import annotations

import csv
import io
import re
from pathlib import Path

import numpy as np

from ..errors import RecordError
from ..model.robot import Robot
from .records import (
    MotionRecord,
    actuator_names,
    column_names,
    configurations,
    joint_positions,
)

PREFIXES = ("q", "v", "a", "tau")
"""The kinds of per-joint columns."""

_CELL = re.compile(r"^\s*([A-Za-z_][^\[\]]*?)\s*(?:\[\s*([^\]]*?)\s*\])?\s*$")
_UNITS = {
    "revolute": {"q": "rad", "v": "rad/s", "a": "rad/s^2", "tau": "N m"},
    "prismatic": {"q": "m", "v": "m/s", "a": "m/s^2", "tau": "N"},
}
"""The unit of each column kind, by joint kind (continuous joints are revolute here)."""


def _canonical(unit: str) -> str:
    """A unit written as ``N m``, ``Nm``, ``N*m``, ``rad/s^2``, ``rad/s2`` -> one spelling."""
    text = unit.replace("·", " ").replace("*", " ").replace("²", "^2").strip()
    text = re.sub(r"\s+", " ", text)
    text = re.sub(r"/s2$", "/s^2", text)
    return {"Nm": "N m", "N.m": "N m"}.get(text, text)


def joint_kind(robot: Robot, joint: str) -> str:
    """``revolute`` (also continuous) or ``prismatic`` for a movable joint's units."""
    short = robot.model.joints[robot.model.getJointId(joint)].shortname()
    return "prismatic" if "Prismatic" in short else "revolute"


def expected_columns(robot: Robot, with_acceleration: bool = False) -> list[str]:
    """The header cells of a record of ``robot``, in the order :func:`write_record_csv`
    writes them."""
    joints = robot.joint_names
    kinds = {j: joint_kind(robot, j) for j in joints}
    cells = ["t [s]"]
    for prefix in ("q", "v", *(("a",) if with_acceleration else ())):
        cells += [f"{prefix}_{j} [{_UNITS[kinds[j]][prefix]}]" for j in joints]
    cells += [f"tau_{j} [{_UNITS[kinds[j]]['tau']}]" for j in actuator_names(robot)]
    return cells


def read_record_csv(
    path: str | Path, robot: Robot, *, use_acceleration: bool = True
) -> MotionRecord:
    """Read a CSV log of ``robot``'s motion (format in the module docstring).

    Args:
        path: The CSV file.
        robot: The robot the log is of (its joint names and kinds give the columns).
        use_acceleration: Use ``a_`` columns when present (False: differentiate q'').

    Raises:
        RecordError: Naming the file, the column or row, and the fix.
    """
    file = str(path)
    try:
        text = Path(path).read_text(encoding="utf-8")
    except UnicodeDecodeError:
        raise RecordError("not a text file (UTF-8 expected)", file=file) from None
    except OSError as exc:
        raise RecordError(f"cannot be read: {exc.strerror}", file=file) from None
    lines = [line for line in text.splitlines() if line.strip() and not line.startswith("#")]
    if not lines:
        raise RecordError("no header row", file=file, hint=_format_hint(robot))
    rows = list(csv.reader(io.StringIO("\n".join(lines))))
    header, body = rows[0], rows[1:]
    columns, notes = _columns(header, robot, file)
    joints = robot.joint_names
    needed = ["t"] + [f"{p}_{j}" for p in ("q", "v") for j in joints]
    needed += [f"tau_{j}" for j in actuator_names(robot)]
    missing = [name for name in needed if name not in columns]
    if missing:
        raise RecordError(
            f"missing column(s) {', '.join(missing)}", file=file, hint=_format_hint(robot)
        )
    accel = [f"a_{j}" for j in joints]
    given = [name for name in accel if name in columns]
    if given and len(given) != len(accel):
        absent = [name for name in accel if name not in columns]
        raise RecordError(
            f"accelerations are given for some joints but not for {', '.join(absent)}",
            file=file,
            hint="give a_JOINT for every joint or for none (then q'' is differentiated)",
        )
    data = np.empty((len(body), len(header)))
    for r, row in enumerate(body):
        if len(row) != len(header):
            raise RecordError(
                f"{len(row)} cells, the header has {len(header)}", file=file, row=r + 1
            )
        for c, cell in enumerate(row):
            try:
                data[r, c] = float(cell)
            except ValueError:
                raise RecordError(
                    f"{cell.strip()!r} is not a number", file=file, row=r + 1, column=header[c]
                ) from None
    if given and not use_acceleration:
        notes.append("the a_ columns are not used: q'' is differentiated (as asked)")

    def take(names: list[str]) -> np.ndarray:
        return data[:, [columns[n] for n in names]] if names else np.zeros((len(body), 0))

    q_angles = take([f"q_{j}" for j in joints])
    return MotionRecord(
        t=data[:, columns["t"]].copy(),
        q=configurations(robot, q_angles),
        v=take([f"v_{j}" for j in joints]),
        a=take(accel) if given and use_acceleration else None,
        tau=take([f"tau_{j}" for j in actuator_names(robot)]),
        source=file,
        names=_csv_names(robot),
        notes=tuple(notes),
    )


def _columns(header: list[str], robot: Robot, file: str) -> tuple[dict[str, int], list[str]]:
    """Column name -> index for the columns used; notes on the others.

    Raises:
        RecordError: A cell without unit, a wrong unit, a repeated column, or a per-joint
            column for a joint the robot does not have.
    """
    joints = set(robot.joint_names)
    motors = set(actuator_names(robot))
    columns: dict[str, int] = {}
    unused: list[str] = []
    for index, cell in enumerate(header):
        match = _CELL.match(cell)
        if match is None:
            raise RecordError(
                f"cannot read the header cell {cell!r}", file=file, hint=_format_hint(robot)
            )
        name, unit = match.group(1), match.group(2)
        prefix, _, joint = name.partition("_")
        if name == "t":
            kind_units = {"t": "s"}
        elif prefix in PREFIXES and joint:
            pool = motors if prefix == "tau" else joints
            if joint not in pool:
                what = "motor-driven joints" if prefix == "tau" else "joints"
                raise RecordError(
                    f"robot {robot.name} has no {what[:-1]} '{joint}'",
                    file=file,
                    column=cell.strip(),
                    hint=f"its {what}: {', '.join(sorted(pool, key=robot.joint_names.index))}",
                )
            kind_units = {name: _UNITS[joint_kind(robot, joint)][prefix]}
        else:
            unused.append(cell.strip())
            continue
        expected = kind_units[name]
        if unit is None or _canonical(unit) != expected:
            raise RecordError(
                f"the unit must be [{expected}], got {'none' if unit is None else f'[{unit}]'}",
                file=file,
                column=cell.strip(),
                hint=f"write '{name} [{expected}]' and convert the values (degrees are not "
                "converted for you)",
            )
        if name in columns:
            raise RecordError("the column is given twice", file=file, column=cell.strip())
        columns[name] = index
    notes = [f"columns not used: {', '.join(unused)}"] if unused else []
    return columns, notes


def _csv_names(robot: Robot) -> tuple[tuple[str, ...], tuple[str, ...], tuple[str, ...]]:
    q_names, v_names, tau_names = column_names(robot)
    if robot.nq != robot.nv:
        q_names = tuple(f"q_{j}" for j in robot.joint_names)
    return q_names, v_names, tau_names


def _format_hint(robot: Robot) -> str:
    return (
        f"a record of {robot.name} has the header {', '.join(expected_columns(robot))} "
        "(a_JOINT [rad/s^2] columns optional)"
    )


def write_record_csv(record: MotionRecord, robot: Robot, path: str | Path) -> Path:
    """Write ``record`` as a CSV log (the format :func:`read_record_csv` reads).

    Returns:
        The path written.
    """
    record.check_robot(robot)
    with_a = record.a is not None
    header = expected_columns(robot, with_acceleration=with_a)
    blocks = [record.t[:, None], joint_positions(robot, record.q), record.v]
    if with_a:
        blocks.append(record.a)
    blocks.append(record.tau)
    table = np.hstack(blocks)
    out = Path(path)
    out.parent.mkdir(parents=True, exist_ok=True)
    buffer = io.StringIO()
    buffer.write(f"# motion record of {robot.name} ({record.source or 'predictive-control'})\n")
    buffer.write(",".join(header) + "\n")
    np.savetxt(buffer, table, delimiter=",", fmt="%.17g")
    out.write_text(buffer.getvalue(), encoding="utf-8")
    return out
