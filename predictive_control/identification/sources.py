"""Where a record comes from: a ``track`` result (and the model it names) or a CSV log."""

from __future__ import annotations

from pathlib import Path

from ..errors import RecordError
from ..model.passive_joints import PassiveJoint
from ..model.robot import Robot, load_robot
from ..sim.result import SimulationResult
from .record_csv import read_record_csv
from .records import MotionRecord, record_from_result


def read_record(path: str | Path, robot: Robot, *, use_acceleration: bool = True) -> MotionRecord:
    """A record from a ``track`` result (its directory or ``result.npz``) or a CSV log.

    Raises:
        RecordError: No such file, an unreadable one, or one that fails the checks.
    """
    p = Path(path)
    if p.is_dir():
        p = p / "result.npz"
    if not p.exists():
        raise RecordError(
            "no such record",
            file=str(path),
            hint="give a 'track --out' directory, its result.npz or a CSV log",
        )
    if p.suffix.lower() == ".csv":
        return read_record_csv(p, robot, use_acceleration=use_acceleration)
    try:
        result = SimulationResult.load(p)
    except (OSError, ValueError, KeyError) as exc:
        raise RecordError(
            f"cannot be read as a result ({type(exc).__name__}: {exc})", file=str(p)
        ) from None
    return record_from_result(result, robot, str(p), use_acceleration=use_acceleration)


def robot_of_result(path: str | Path) -> Robot:
    """The controller's model of a ``track`` result (its meta: the robot file, the passive
    joints with their values, locked joints, TCP frame, gravity).

    Raises:
        RecordError: No result there, or its meta names no robot.
    """
    p = Path(path)
    npz = p / "result.npz" if p.is_dir() else p
    if not npz.exists() or npz.suffix.lower() != ".npz":
        raise RecordError(
            "is not a track result, so it names no robot",
            file=str(path),
            hint="give the robot with --robot (and --passive as in the run)",
        )
    meta = SimulationResult.load(npz).meta
    source = meta.get("robot_source") or meta.get("robot")
    if not source:
        raise RecordError(
            "the result's meta names no robot", file=str(npz), hint="give it with --robot"
        )
    passive = [
        PassiveJoint(
            str(p["name"]), float(p["stiffness"]), float(p["damping"]),
            float(p.get("rest_position", 0.0)), source=f"the run's model ({npz})",
        )
        for p in meta.get("passive_joints") or []
    ]  # fmt: skip
    gravity = meta.get("gravity_m_s2")
    return load_robot(
        source,
        tcp_frame=meta.get("tcp_frame"),
        passive=passive,
        locked_joints=meta.get("locked_joints") or None,
        gravity=gravity,
        fixed_base=bool(meta.get("fixed_base", False)),
        load_visuals=False,
    )
