"""``predictive-control track ROBOT``: track a TCP path on any URDF with passive joints."""

from __future__ import annotations

import argparse
import math
import sys
import warnings
from pathlib import Path

import numpy as np

from ..errors import OutputError, OutputExistsError, SettingsError, SettingsNote, TaskWarning
from ..experiments.options import RunOptions
from ..experiments.registry import DEFAULT_METHOD, TRACKING_METHODS, suggest_fix
from ..experiments.tracking import prepare_track
from ..sim.preflight import check_writable_dir, check_writable_file
from .options import (
    add_controller_options,
    add_plant_options,
    controller_settings,
    noise_settings,
    plant_spec,
    simulation_settings,
)
from .progress import progress_bar
from .scenario_options import (
    add_path_options,
    add_robot_options,
    check_path_options,
    load_with_warnings,
    path_and_start,
    robot_source,
    start_vectors,
)


def add_parser(sub) -> None:
    p = sub.add_parser(
        "track",
        help="track a TCP path on a URDF, a bundled robot or an example-robot-data robot",
        description="Simulate the closed loop of a predictive controller tracking a TCP "
        "path; write result.npz, summary.json and plots.",
    )
    add_robot_options(p)
    g = add_path_options(p)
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


def preflight(args: argparse.Namespace) -> None:
    """Every check that needs no robot: outputs writable, settings in range."""
    check_output_dir(args.out, args.overwrite)
    check_writable_dir(args.out, "--out")
    check_writable_file(args.html, "--html")
    check_path_options(args)
    if args.max_error is not None and not (args.max_error > 0 and math.isfinite(args.max_error)):
        raise SettingsError("--max-error", args.max_error, "must be a positive number in m")
    simulation_settings(args, 1.0)  # the plant step


def run(args: argparse.Namespace) -> int:
    """Track the path; exit 0 (ok), 11 (poor), 13 (limit), 7 (diverged) or 130
    (interrupted, partial result kept). Everything that can be checked before the run is
    checked first."""
    preflight(args)
    settings = controller_settings(args)[args.method]  # bad settings fail before loading
    plant, noise = plant_spec(args), noise_settings(args)
    source = robot_source(args)
    q0, v0 = start_vectors(args)
    robot = load_with_warnings(source)
    trajectory, start = path_and_start(args, robot, q0, v0)
    duration = trajectory.duration_s + args.hold
    sim = simulation_settings(args, duration)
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
    integration = result.meta.get("plant_integration")
    if integration is not None and not integration["plain"]:  # sub-steps or implicit
        print(f"predictive-control: note: {integration['description']}", file=sys.stderr)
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
    if result.status == "limit":
        left = result.meta.get("joint_limit_violations", [])
        names = ", ".join(f"{v['joint']} {v['kind']}" for v in left)
        line += f"; left the {names} limit"
    if args.out is not None:
        line += f"; results in {args.out}"
    print(line, flush=True)
    timing = solve_time_line(result, settings)
    if timing:
        print(timing, flush=True)
    if result.status == "diverged":
        tip = suggest_fix(settings, problem.start_warnings)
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
