"""``predictive-control track ROBOT``: track a TCP path on any URDF with passive joints."""

from __future__ import annotations

import argparse
import math
import sys
import warnings
from pathlib import Path

import numpy as np

from ..errors import (
    ModelWarning,
    OutputError,
    OutputExistsError,
    PathError,
    SettingsError,
    SettingsNote,
    TaskWarning,
)
from ..experiments.options import RobotSource, RunOptions, Start
from ..experiments.registry import DEFAULT_METHOD, TRACKING_METHODS, suggest_fix
from ..experiments.scenario import TrackingProblem
from ..experiments.tracking import prepare_track
from ..model.joint_limits import parse_joint_limit
from ..model.passive_joints import parse_passive_spec
from ..sim.preflight import check_writable_dir, check_writable_file
from ..task.feasibility import START_TOLERANCE_M
from ..task.trajectory import PLANES, HalfCircle, StraightLine
from .options import (
    add_controller_options,
    add_plant_options,
    controller_settings,
    noise_settings,
    parse_joint_values,
    plant_spec,
    simulation_settings,
)
from .progress import progress_bar


def add_parser(sub) -> None:
    p = sub.add_parser(
        "track",
        help="track a TCP path on a URDF, a bundled robot or an example-robot-data robot",
        description="Simulate the closed loop of a predictive controller tracking a TCP "
        "path; write result.npz, summary.json and plots.",
    )
    p.add_argument("robot", help="URDF path, bundled robot name or example-robot-data name")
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
    g = p.add_argument_group("path")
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
    g.add_argument(
        "--max-error",
        type=float,
        default=None,
        help="max tracking error [m] above which the run ends 'poor' with exit code "
        f"{EXIT_POOR} (default 5%% of the path's extent, at least 1 mm)",
    )
    p.add_argument(
        "--method",
        choices=TRACKING_METHODS,
        default=DEFAULT_METHOD,
        help=f"controller (default: {DEFAULT_METHOD})",
    )
    add_controller_options(p)
    add_plant_options(p)
    o = p.add_argument_group("output")
    o.add_argument("--out", type=Path, help="write result.npz, summary.json and plots here")
    o.add_argument("--overwrite", action="store_true", help="replace results in --out")
    o.add_argument("--no-plots", action="store_true", help="do not write PNG plots")
    o.add_argument("--html", type=Path, help="also write a self-contained replay page")
    o.add_argument("--viz", action="store_true", help="replay in the browser (meshcat) after")
    o.add_argument("--quiet", action="store_true", help="no progress bar")
    p.set_defaults(run=run)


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


def build_path(args: argparse.Namespace, tcp_start: np.ndarray, planar: bool):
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


def describe_plant(plant, noise) -> str:
    """One line on the plant when it is not the controller's model."""
    parts = [f"plant: {plant.engine}"]
    if plant.robot_file is not None:
        parts.append(f"robot file {plant.robot_file}")
    if not plant.scale.is_identity:
        parts.append(f"model error {plant.scale.describe()}")
    if noise.active:
        parts.append(
            f"measurement noise {noise.q_std_rad:g} rad / {noise.v_std_rad_s:g} rad/s "
            f"(seed {noise.seed})"
        )
    return "; ".join(parts)


RESULT_FILES = ("summary.json", "result.npz")
"""Files whose presence in --out means it holds results."""

EXIT_DIVERGED = 7
EXIT_POOR = 11
"""Exit code of a finished run whose error exceeds --max-error (10 is the unavailable peer)."""
EXIT_LIMIT = 13
"""Exit code of a finished run whose motion left a joint's position or velocity range
(12 is identify's bad record)."""
EXIT_INTERRUPTED = 130


def check_output_dir(out: Path | None, overwrite: bool) -> None:
    """Refuse an --out that is a file, or that holds results unless ``overwrite``."""
    if out is None:
        return
    if out.exists() and not out.is_dir():
        raise OutputError(str(out), "exists and is not a directory", "choose another --out")
    if not overwrite and any((out / name).exists() for name in RESULT_FILES):
        raise OutputExistsError(str(out))


def save_result(result, out: Path) -> None:
    """``result.save(out)`` with OS errors (permission, disk full) as OutputError."""
    try:
        result.save(out)
    except OSError as exc:
        raise OutputError(
            str(out), f"cannot write results ({exc.strerror or exc})", "choose another --out"
        ) from None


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


def preflight(args: argparse.Namespace) -> None:
    """Every check that needs no robot: outputs writable, settings in range."""
    check_output_dir(args.out, args.overwrite)
    check_writable_dir(args.out, "--out")
    check_writable_file(args.html, "--html")
    if not (args.hold >= 0 and math.isfinite(args.hold)):
        raise SettingsError("--hold", args.hold, "must be >= 0")
    if not (args.path_duration > 0 and math.isfinite(args.path_duration)):
        raise SettingsError("--path-duration", args.path_duration, "must be positive")
    if args.radius is not None and not (args.radius > 0 and math.isfinite(args.radius)):
        raise SettingsError("--radius", args.radius, "must be a positive number in m")
    if not (args.start_tolerance > 0 and math.isfinite(args.start_tolerance)):
        raise SettingsError("--start-tolerance", args.start_tolerance, "must be positive (m)")
    if args.max_error is not None and not (args.max_error > 0 and math.isfinite(args.max_error)):
        raise SettingsError("--max-error", args.max_error, "must be a positive number in m")
    simulation_settings(args, 1.0)  # the plant step


def load_with_warnings(source: RobotSource):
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


def run(args: argparse.Namespace) -> int:
    """Track the path; exit 0 (ok), 11 (poor), 13 (limit), 7 (diverged) or 130
    (interrupted, partial result kept). Everything that can be checked before the run is
    checked first."""
    preflight(args)
    settings = controller_settings(args)[args.method]  # bad settings fail before loading
    plant, noise = plant_spec(args), noise_settings(args)
    source = robot_source(args)
    q0 = parse_vector(args.q0, "--q0", "rad or m")
    v0 = parse_vector(args.v0, "--v0", "rad/s or m/s")
    robot = load_with_warnings(source)
    q_start = None if q0 is None else robot.configuration(q0, "--q0")
    check_length(v0, robot.nv, "--v0", robot.joint_names_by_velocity)
    problem = TrackingProblem.from_source(robot)
    trajectory = build_path(args, problem.tcp_position(q_start), problem.is_planar(args.plane))
    duration = trajectory.duration_s + args.hold
    sim = simulation_settings(args, duration)
    start = Start(
        q0=None if q0 is None else tuple(q0),
        v0=None if v0 is None else tuple(v0),
        balance_springs=args.balance_springs,
        tolerance_m=args.start_tolerance,
    )
    run_options = RunOptions(duration_s=duration, dt_s=sim.dt_s, max_error_m=args.max_error,
                             adapt_segments=args.segments is None)  # fmt: skip
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always", SettingsNote)
        warnings.simplefilter("always", TaskWarning)
        prepared = prepare_track(
            source, trajectory, method=args.method, settings=settings, start=start,
            run=run_options, plant=plant, noise=noise, loaded=robot,
        )  # fmt: skip
    for w in caught:
        if issubclass(w.category, SettingsNote):
            print(f"predictive-control: note: {w.message}", file=sys.stderr, flush=True)
        elif issubclass(w.category, TaskWarning):
            print(f"predictive-control: warning: {w.message}", file=sys.stderr, flush=True)
        else:
            warnings.warn_explicit(w.message, w.category, w.filename, w.lineno)
    problem, controller = prepared.problem, prepared.controller
    settings = controller.settings or settings
    print(problem.describe(), flush=True)
    limits = controller.limits
    if limits is not None and limits.any:
        print(f"torque limits: {limits.describe()}", flush=True)
    joint_limits = problem.robot.joint_limits
    if joint_limits is not None and joint_limits.any:
        print(f"joint limits: {joint_limits.describe()}", flush=True)
    if not plant.is_default or noise.active:
        print(describe_plant(plant, noise), flush=True)
    with progress_bar(f"track {robot.name}", duration, disable=args.quiet) as bar:
        result = prepared.run(progress=bar)
    # What replay needs to rebuild the same model, and where each spring came from:
    result.meta.update(
        {
            "locked_joints": dict(source.locked_joints) or None,
            "fixed_base": bool(args.fixed_base),
            "model_notes": list(problem.robot.notes),
        }
    )
    poor = result.status == "poor"
    tolerance_m = result.meta["max_error_tolerance_m"]
    summary = result.summary()
    interrupted = result.status == "interrupted"
    if args.out is not None:
        save_result(result, args.out)  # first, so that nothing computed is lost
        if not args.no_plots and not interrupted and result.t.size > 1:
            from ..viz import plots

            written = plots.write_standard_plots({args.method: result}, args.out)
            print(f"plots: {', '.join(str(p) for p in written)}")
    if not interrupted and (args.html is not None or args.viz):
        from ..viz import export_html, replay
        from ..viz.player import viewer_session

        if args.html is not None:
            export_html(problem.robot, result, args.html)
            print(f"replay page: {args.html}")
        if args.viz:
            with viewer_session() as viewer:  # its server ends with the command
                replay(problem.robot, result, viewer=viewer)
    line = (
        f"{result.status}: RMS |E_r| {1000 * summary['rms_error_m']:.3f} mm, "
        f"max {1000 * summary['max_error_m']:.3f} mm over [0, {result.t[-1]:.2f}] s"
        if summary["rms_error_m"] is not None
        else f"{result.status}: no samples"
    )
    if poor:
        line += f" > tolerance {1000 * tolerance_m:.3f} mm (--max-error)"
    if args.out is not None:
        line += f"; results in {args.out}"
    print(line, flush=True)
    timing = solve_time_line(result, settings)
    if timing:
        print(timing, flush=True)
    if result.status == "diverged":
        tip = suggest_fix(settings)
        print(
            f"predictive-control: diverged at t = {result.diverged_at_s:.3f} s: "
            f"{result.message}.\n{tip}",
            file=sys.stderr,
        )
        return EXIT_DIVERGED
    if interrupted:
        kept = f"; the partial result is in {args.out}" if args.out is not None else ""
        t_end = f" at t = {result.t[-1]:.3f} s" if result.t.size else ""
        print(f"predictive-control: interrupted{t_end}{kept}", file=sys.stderr)
        return EXIT_INTERRUPTED
    if result.status == "limit":
        print(f"predictive-control: limit: {result.message}", file=sys.stderr)
        return EXIT_LIMIT
    if poor:
        print(f"predictive-control: poor: {result.message}", file=sys.stderr)
        return EXIT_POOR
    return 0


def solve_time_line(result, settings) -> str:
    """``solve time t_opt mean / max ...`` and whether re-planning kept up with real time."""
    if result.t_opt.size == 0 or settings is None:
        return ""
    mean, worst = float(np.mean(result.t_opt)), float(np.max(result.t_opt))
    interval = settings.dt_apply_s
    line = (
        f"solve time t_opt mean {1000 * mean:.2f} ms / max {1000 * worst:.2f} ms over "
        f"{result.t_opt.size} sections, re-planning every {1000 * interval:g} ms"
    )
    late = int(np.sum(result.t_opt > interval))
    if mean > interval:
        line += (
            "; NOT real-time: the mean solve time exceeds the re-planning interval "
            "(try a shorter --horizon, a longer --dt-apply, fewer --segments where the arm's "
            "fast modes allow them, or a larger --w-tau)"
        )
    elif late:
        took = "1 section took" if late == 1 else f"{late} sections took"
        line += f"; real-time on average ({took} longer than the interval)"
    else:
        line += "; real-time"
    return line
