"""The robot, path and start options shared by ``track`` and ``sweep``.

One parser piece per option group (:mod:`~predictive_control.experiments.options`):
:func:`add_robot_options` fills a :class:`RobotSource` (:func:`robot_source`),
:func:`add_path_options` a reference path and a :class:`Start` (:func:`path_and_start`).
``track`` runs the scenario once; ``sweep`` hands the same scenario to every grid point,
so a robot option means the same on both commands.
"""

from __future__ import annotations

import argparse
import math
import sys
import warnings
from pathlib import Path

import numpy as np

from ..errors import ModelWarning, PathError, SettingsError
from ..experiments.options import RobotSource, Start
from ..experiments.scenario import TrackingProblem
from ..model.joint_limits import parse_joint_limit
from ..model.passive_joints import parse_passive_spec
from ..model.robot import Robot
from ..task.feasibility import START_TOLERANCE_M
from ..task.trajectory import PLANES, HalfCircle, StraightLine, Trajectory
from .options import parse_joint_values


def add_robot_options(p: argparse.ArgumentParser, required: bool = True) -> None:
    """The robot (positional) and its loading options.

    Args:
        p: The subcommand's parser.
        required: Whether the robot must be given (``sweep`` falls back to ``--arm``).
    """
    p.add_argument(
        "robot",
        nargs=None if required else "?",
        help="URDF or MJCF path, bundled robot name or example-robot-data name",
    )
    p.add_argument(
        "--tcp",
        metavar="FRAME[:X,Y,Z]",
        help="TCP frame (default: 'tcp' if present, else the last frame), optionally with a "
        "tool offset X,Y,Z [m] in that frame's axes (a point fixed on its link)",
    )
    p.add_argument(
        "--joint-limit",
        action="append",
        default=[],
        metavar="JOINT=LO:HI[:VMAX]",
        help="replace a joint's position range [rad or m] (and speed limit [rad/s]) from the "
        "robot file",
    )
    p.add_argument(
        "--ignore-joint-limits",
        action="store_true",
        help="do not keep the robot file's joint position and velocity limits",
    )
    p.add_argument(
        "--passive",
        action="append",
        default=[],
        metavar="JOINT:K:C[:Q_REST]",
        help="make a joint passive: stiffness K [N m/rad] (prismatic: [N/m]), damping C "
        "[N m s/rad] ([N s/m]), rest position Q_REST [rad] ([m])",
    )
    p.add_argument(
        "--lock",
        action="append",
        default=[],
        metavar="JOINT=VALUE",
        help="freeze a joint at VALUE [rad or m] (Pinocchio reduced model)",
    )
    p.add_argument("--no-gravity", action="store_true", help="switch gravity off")
    p.add_argument(
        "--fixed-base",
        action="store_true",
        help="weld the base of a floating-base robot (legged, humanoid) to the world",
    )


def add_path_options(p: argparse.ArgumentParser) -> argparse._ArgumentGroup:
    """The path and start options; returns their group (``track`` adds ``--max-error``)."""
    g = p.add_argument_group("path and start")
    g.add_argument("--path-csv", type=Path, help="CSV of waypoints with columns t,x,y[,z]")
    g.add_argument(
        "--shape",
        choices=("half-circle", "line"),
        default="half-circle",
        help="built-in path when no CSV is given",
    )
    g.add_argument("--center", help="half circle centre x,y[,z] [m] (default: from the TCP)")
    g.add_argument("--radius", type=float, default=None, help="half circle radius [m]")
    g.add_argument("--start", help="line start x,y[,z] [m] (default: the TCP position)")
    g.add_argument("--end", help="line end x,y[,z] [m]")
    g.add_argument("--plane", choices=sorted(PLANES), default="xy", help="plane of 2D paths")
    g.add_argument("--path-duration", type=float, default=5.0, help="travel time T [s]")
    g.add_argument("--hold", type=float, default=2.0, help="time the end point is held [s]")
    g.add_argument("--q0", help="initial joint positions, comma separated [rad or m]")
    g.add_argument("--v0", help="initial joint velocities, comma separated [rad/s or m/s]")
    g.add_argument(
        "--balance-springs",
        action="store_true",
        help="set the passive joints' rest positions so that --q0 is in static equilibrium",
    )
    g.add_argument(
        "--start-tolerance",
        type=float,
        default=START_TOLERANCE_M,
        help="largest distance between the path start and the TCP at q0 [m] (0.01)",
    )
    return g


ROBOT_ONLY_OPTIONS = {
    "tcp": "--tcp", "passive": "--passive", "lock": "--lock", "no_gravity": "--no-gravity",
    "joint_limit": "--joint-limit", "ignore_joint_limits": "--ignore-joint-limits",
    "fixed_base": "--fixed-base", "path_csv": "--path-csv", "center": "--center",
    "radius": "--radius", "start": "--start", "end": "--end", "q0": "--q0", "v0": "--v0",
    "balance_springs": "--balance-springs",
}  # fmt: skip
"""Options (argparse dest -> flag) that describe a robot's scenario and mean nothing
without one (``sweep`` on a benchmark arm refuses them rather than ignore them)."""


def given_robot_options(args: argparse.Namespace) -> list[str]:
    """The flags of :data:`ROBOT_ONLY_OPTIONS` set on the command line."""
    return [flag for dest, flag in ROBOT_ONLY_OPTIONS.items() if getattr(args, dest, None)]


def check_path_options(args: argparse.Namespace) -> None:
    """The path and start numbers in range (before any robot is loaded)."""
    if not (args.hold >= 0 and math.isfinite(args.hold)):
        raise SettingsError("--hold", args.hold, "must be >= 0")
    if not (args.path_duration > 0 and math.isfinite(args.path_duration)):
        raise SettingsError("--path-duration", args.path_duration, "must be positive")
    if args.radius is not None and not (args.radius > 0 and math.isfinite(args.radius)):
        raise SettingsError("--radius", args.radius, "must be a positive number in m")
    if not (args.start_tolerance > 0 and math.isfinite(args.start_tolerance)):
        raise SettingsError("--start-tolerance", args.start_tolerance, "must be positive (m)")


def parse_point(text: str | None, option: str) -> list[float] | None:
    """``"0.2,0.4"`` -> [0.2, 0.4]; errors name the option."""
    if text is None:
        return None
    try:
        values = [float(x) for x in text.split(",")]
    except ValueError:
        raise PathError(
            f"{option} {text!r} is not a list of numbers", hint="write x,y or x,y,z"
        ) from None
    if len(values) not in (2, 3) or not all(math.isfinite(v) for v in values):
        raise PathError(f"{option} {text!r} needs 2 or 3 finite coordinates")
    return values


def parse_lock(items: list[str]) -> dict[str, float]:
    """``["A1=0.5"]`` -> {"A1": 0.5}."""
    return parse_joint_values(
        items, "--lock", "write JOINT=VALUE with a finite VALUE in rad or m", math.isfinite
    )


def parse_vector(text: str | None, option: str, unit: str) -> np.ndarray | None:
    """``"0.1,-0.2"`` -> array; a value that is not a finite number is a SettingsError."""
    if text is None:
        return None
    try:
        values = np.array([float(x) for x in text.split(",")])
    except ValueError:
        raise SettingsError(option, text, f"comma-separated numbers in {unit}") from None
    if not np.all(np.isfinite(values)):
        raise SettingsError(option, text, f"every value must be a finite number in {unit}")
    return values


def check_length(values: np.ndarray | None, size: int, option: str, names: list[str]) -> None:
    """Refuse a --q0/--v0 whose length is not the robot's."""
    if values is not None and values.shape != (size,):
        raise SettingsError(
            option,
            ",".join(f"{v:g}" for v in values),
            f"needs {size} values (one per coordinate: {', '.join(names)}), got {values.size}",
        )


def build_path(args: argparse.Namespace, tcp_start: np.ndarray, planar: bool) -> Trajectory:
    """The reference path from the options (CSV or built-in shape).

    Without explicit points the shape starts at the TCP's initial position; for a robot
    that moves in the chosen plane only (``planar``) the path has 2 coordinates, else 3.
    """
    if args.path_csv is not None:
        from ..task.path_files import read_path_csv

        return read_path_csv(args.path_csv, plane=args.plane)
    if not (args.path_duration > 0 and math.isfinite(args.path_duration)):
        raise SettingsError("--path-duration", args.path_duration, "must be positive")
    i, j = PLANES[args.plane]

    def default_point(p: np.ndarray) -> list[float]:
        return [float(p[i]), float(p[j])] if planar else [float(x) for x in p]

    if args.shape == "half-circle":
        radius = 0.1 if args.radius is None else args.radius
        center = parse_point(args.center, "--center")
        if center is None:
            shifted = tcp_start.copy()
            shifted[i] -= radius
            center = default_point(shifted)
        return HalfCircle(
            center=center, radius=radius, duration_s=args.path_duration, plane=args.plane
        )
    start = parse_point(args.start, "--start")
    end = parse_point(args.end, "--end")
    if end is None:
        raise PathError("--shape line needs --end", hint="e.g. --end 0.4,0.2,0.5")
    if start is None:
        start = default_point(tcp_start)
    return StraightLine(start=start, end=end, duration_s=args.path_duration, plane=args.plane)


def robot_source(args: argparse.Namespace) -> RobotSource:
    """The robot and its loading options from the command line."""
    frame, offset = parse_tcp(args.tcp)
    return RobotSource(
        args.robot,
        passive=tuple(parse_passive_spec(s) for s in args.passive),
        tcp_frame=frame,
        locked_joints=parse_lock(args.lock),
        gravity=(0.0, 0.0, 0.0) if args.no_gravity else None,
        fixed_base=args.fixed_base,
        joint_limits=not args.ignore_joint_limits,
        joint_limit_overrides=tuple(parse_joint_limit(s) for s in args.joint_limit),
        tcp_offset=offset,
    )


def parse_tcp(text: str | None) -> tuple[str | None, tuple[float, float, float] | None]:
    """``FRAME`` or ``FRAME:X,Y,Z`` (``--tcp``) as (frame, offset [m] or None).

    Raises:
        SettingsError: The offset is not three numbers.
    """
    if text is None or ":" not in text:
        return text, None
    frame, _, xyz = text.rpartition(":")
    try:
        offset = tuple(float(x) for x in xyz.split(","))
    except ValueError:
        offset = ()
    if len(offset) != 3 or not frame:
        raise SettingsError("--tcp", text, "use FRAME or FRAME:X,Y,Z with the offset in metres")
    return frame, offset  # type: ignore[return-value]


def load_with_warnings(source: RobotSource) -> Robot:
    """The robot, with each ModelWarning printed once as a one-line warning."""
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always", ModelWarning)
        robot = source.load()
    for w in caught:
        if issubclass(w.category, ModelWarning):
            print(f"predictive-control: warning: {w.message}", file=sys.stderr, flush=True)
        else:
            warnings.warn_explicit(w.message, w.category, w.filename, w.lineno)
    return robot


def start_vectors(args: argparse.Namespace) -> tuple[np.ndarray | None, np.ndarray | None]:
    """``--q0`` and ``--v0`` as arrays (their format checked before the robot loads)."""
    return (
        parse_vector(args.q0, "--q0", "rad or m"),
        parse_vector(args.v0, "--v0", "rad/s or m/s"),
    )


def path_and_start(
    args: argparse.Namespace,
    robot: Robot,
    q0: np.ndarray | None,
    v0: np.ndarray | None,
) -> tuple[Trajectory, Start]:
    """The path (placed from the TCP at q0 where no point is given) and the start.

    Raises:
        SettingsError: A q0 or v0 of the wrong length (the joints named).
        PathError: A malformed path option or CSV file.
    """
    q_start = None if q0 is None else robot.configuration(q0, "--q0")
    check_length(v0, robot.nv, "--v0", robot.joint_names_by_velocity)
    problem = TrackingProblem.from_source(robot)
    trajectory = build_path(args, problem.tcp_position(q_start), problem.is_planar(args.plane))
    start = Start(
        q0=None if q0 is None else tuple(q0),
        v0=None if v0 is None else tuple(v0),
        balance_springs=args.balance_springs,
        tolerance_m=args.start_tolerance,
    )
    return trajectory, start
