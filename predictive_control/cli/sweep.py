"""``predictive-control sweep``: controller-setting grids and stability edges (paper Sec. 3.5).

Grid: ``--param w_r=600:3700:100 [--param horizon_s=0.3,0.4]`` simulates every point;
edge: ``--boundary w_r --stable 700 --unstable 600 --resolution 10`` bisects. Rows go to
``--table`` as runs finish; running the same command again resumes where it stopped.

The runs are on a benchmark arm (``--arm``, the default) or on any robot with the robot,
path, passive-joint and start options of ``track`` (``sweep ur5 --passive ... --q0 ...``):
that command line is read into the same
:class:`~predictive_control.experiments.scenario.Scenario` a Python sweep holds
(``SweepBase(scenario=...)``), so both give the same runs under the same keys and either
resumes the other's table.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path
from typing import Any

from ..errors import SettingsError
from ..experiments.benchmark_arms import ARMS
from ..experiments.options import RunOptions
from ..experiments.scenario import Scenario, TrackingProblem
from ..experiments.sweeps import (
    DEFAULT_MAX_ERROR_M,
    PARAMETERS,
    SWEEP_METHODS,
    Execution,
    StabilityCriterion,
    SweepBase,
    find_boundary,
    parse_parameter,
    run_sweep,
    write_sweep_plots,
)
from ..experiments.warmup import load_kernels
from ..task.feasibility import check_path_feasible
from .options import (
    add_controller_options,
    add_plant_options,
    controller_settings,
    noise_settings,
    plant_spec,
    simulation_settings,
)
from .scenario_options import (
    add_path_options,
    add_robot_options,
    check_path_options,
    given_robot_options,
    load_with_warnings,
    path_and_start,
    robot_source,
    start_vectors,
)

FIXED_OPTIONS = {
    "w_r": "w_r",
    "w_tau": "w_tau",
    "dt_apply_s": "dt_apply",
    "horizon_s": "horizon",
    "segments": "segments",
}
"""Swept parameter -> the option that would also fix it."""


def add_parser(sub) -> None:
    p = sub.add_parser(
        "sweep",
        help="sweep controller settings on a benchmark arm or any robot; find stability edges",
        description="Simulate a grid of controller settings (paper Sec. 3.5, Table 6) or "
        "bisect for a stability edge, on a benchmark arm (--arm) or on any ROBOT with the "
        "path, passive-joint, start and plant options of track. Rows are appended to a CSV "
        "table as runs finish; run the same command again to resume an interrupted sweep.",
    )
    add_robot_options(p, required=False)
    add_path_options(p)
    p.add_argument(
        "--arm", choices=ARMS, default=None, help="benchmark arm when no ROBOT is given (3dof)"
    )
    p.add_argument(
        "--method",
        choices=SWEEP_METHODS,
        default=None,
        help="controller (default: vpc-paper on a benchmark arm, as in the paper's Table 6; "
        "vpc-multisegment on a ROBOT, as track)",
    )
    p.add_argument(
        "--param",
        action="append",
        metavar="NAME=SPEC",
        help=f"swept parameter, START:STOP:STEP or A,B,C (repeatable: full grid); NAME one "
        f"of {', '.join(PARAMETERS)}",
    )
    p.add_argument("--boundary", metavar="NAME", help="bisect for the stability edge of NAME")
    p.add_argument("--stable", type=float, help="a stable value of the --boundary parameter")
    p.add_argument("--unstable", type=float, help="an unstable value of it")
    p.add_argument("--resolution", type=float, help="bisect until the values are this close")
    p.add_argument("--table", type=Path, required=True, help="CSV table of the runs")
    where = p.add_mutually_exclusive_group()
    where.add_argument(
        "--workers", type=int, default=1, help="local worker processes (1; 0 = in this process)"
    )
    where.add_argument("--scheduler", help="address of a Dask scheduler, e.g. tcp://host:8786")
    p.add_argument(
        "--duration",
        type=float,
        help="simulated time [s] (the benchmark's 10 s; on a ROBOT --path-duration + --hold)",
    )
    p.add_argument(
        "--max-error",
        type=float,
        default=DEFAULT_MAX_ERROR_M,
        help=f"runs with max |E_r| above this [m] count as unstable ({DEFAULT_MAX_ERROR_M}); "
        "0 keeps only the simulator's divergence bounds",
    )
    p.add_argument("--plots", type=Path, help="write metric and overlay figures (PNG) here")
    p.add_argument("--save-runs", type=Path, help="save each run's result.npz in DIR/<key>/")
    p.add_argument(
        "--variant",
        choices=("ccw", "cw"),
        default="ccw",
        help="benchmark variant (docs/benchmark-spec.md)",
    )
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    add_controller_options(p)
    add_plant_options(p)
    p.set_defaults(run=run)


def run(args: argparse.Namespace) -> int:
    params = [parse_parameter(s) for s in args.param or []]
    swept = [p.name for p in params] + ([args.boundary] if args.boundary else [])
    _check_modes(args, swept)
    chosen = controller_settings(args)
    paper, multi = chosen["vpc-paper"], chosen["vpc-multisegment"]
    plant, noise = plant_spec(args), noise_settings(args)
    # On a robot the scenario has its own duration; the default plant settings then keep
    # the keys of a Python sweep on the same Scenario (SweepBase's defaults).
    simulation = simulation_settings(args, 10.0 if args.robot else args.duration or 10.0)
    scenario = scenario_from_args(args, simulation.dt_s)
    default_method = "vpc-paper" if scenario is None else "vpc-multisegment"
    base = SweepBase(
        arm=args.arm or "3dof",
        method=args.method or default_method,
        paper=paper,
        multisegment=multi,
        simulation=simulation,
        duration_s=args.duration,
        variant=args.variant,
        plant=plant,
        noise=noise,
        scenario=scenario,
    )
    _check_plant(base, swept)
    criterion = StabilityCriterion(args.max_error if args.max_error > 0 else None)
    execution = Execution(
        workers=args.workers,
        scheduler=args.scheduler,
        criterion=criterion,
        save_runs=args.save_runs,
        progress=not args.quiet,
    )
    print(f"stability: {criterion.describe(base.simulation.bounds)}")
    try:
        load_kernels()  # here, not inside the first runs (see there)
        if args.boundary:
            edge = find_boundary(
                args.boundary,
                args.stable,
                args.unstable,
                args.resolution,
                base,
                args.table,
                execution,
            )
            print(format_rows(edge.rows, [args.boundary]))
            print(
                f"edge of {args.boundary}: stable at {edge.stable_value:g}, unstable at "
                f"{edge.unstable_value:g} (resolution {edge.resolution:g})"
            )
            return 0
        report = run_sweep(base, params, args.table, execution)
    except KeyboardInterrupt:
        print(
            f"interrupted: the finished runs are in {args.table}; run the same command "
            "again to resume",
            file=sys.stderr,
        )
        return 130
    print(format_rows(report.rows, [p.name for p in params]))
    print(f"{report.ran} run(s) simulated, {report.skipped} found in {args.table}")
    if args.plots is not None:
        names = [p.name for p in params]
        written = write_sweep_plots(report.rows, names, args.plots, args.save_runs)
        print(f"plots: {', '.join(str(p) for p in written) or 'none (fewer than 2 values)'}")
    return 0


def scenario_from_args(args: argparse.Namespace, dt_s: float) -> Scenario | None:
    """The scenario of a ROBOT with its options (as ``track`` reads them), or None for a
    benchmark arm. The robot is loaded here and the path checked before any run.

    Raises:
        SettingsError: Robot options without a ROBOT, or a ROBOT with ``--arm`` or
            ``--variant``.
        ModelError, PathError: As ``track`` refuses the robot or the path.
    """
    if args.robot is None:
        given = given_robot_options(args)
        if given:
            raise SettingsError(
                "sweep",
                " ".join(given),
                "these options describe a robot's run: give the ROBOT (sweep ur5 ...), or "
                "drop them to sweep a benchmark --arm",
            )
        return None
    for option, value, default in (("--arm", args.arm, None), ("--variant", args.variant, "ccw")):
        if value != default:
            raise SettingsError(
                option, value, "applies to the benchmark arms: drop it or the ROBOT"
            )
    check_path_options(args)
    source = robot_source(args)
    q0, v0 = start_vectors(args)
    robot = load_with_warnings(source)
    trajectory, start = path_and_start(args, robot, q0, v0)
    run = RunOptions(duration_s=trajectory.duration_s + args.hold, dt_s=dt_s)
    scenario = Scenario(source, trajectory, start=start, run=run)
    problem = TrackingProblem.from_source(robot).with_trajectory(
        trajectory, q0=q0, v0=v0, balance_springs=start.balance_springs
    )
    check_path_feasible(problem.dynamics, trajectory, problem.q0, start.tolerance_m,
                        q0_given=q0 is not None)  # fmt: skip
    print(problem.describe(), flush=True)
    return scenario


def _check_modes(args: argparse.Namespace, swept: list[str]) -> None:
    if bool(args.param) == bool(args.boundary):
        raise SettingsError("sweep", "mode", "give either --param (a grid) or --boundary NAME")
    if args.boundary:
        missing = [n for n in ("stable", "unstable", "resolution") if getattr(args, n) is None]
        if missing:
            raise SettingsError(
                "boundary", args.boundary, f"also give {', '.join('--' + m for m in missing)}"
            )
    for name in swept:
        option = FIXED_OPTIONS.get(name)
        if option and getattr(args, option, None) is not None:
            raise SettingsError(
                name, "swept and fixed", f"drop --{option.replace('_', '-')} or the sweep of it"
            )


def _check_plant(base: SweepBase, swept: list[str]) -> None:
    """A swept plant factor must not also be fixed by --plant-scale."""
    scale = base.plant.scale
    fixed = {
        "plant_stiffness": scale.stiffness != 1.0,
        "plant_damping": scale.damping != 1.0,
        "plant_mass": any(name == "tip" for name, _ in scale.link_mass),
    }
    for name in swept:
        if fixed.get(name):
            raise SettingsError(
                name, "swept and fixed", "drop the --plant-scale item or the sweep of it"
            )


def format_rows(rows: list[dict[str, Any]], names: list[str]) -> str:
    """The rows as a fixed-width table: parameter values, verdict, errors [mm], torques."""
    head = " ".join(f"{n:>12}" for n in names)
    header = (
        f"{head} {'status':>9} {'stable':>6} {'RMS[mm]':>9} {'max[mm]':>9} "
        f"{'max|tau| [Nm]':>15} {'t_sim[s]':>8}"
    )
    lines = [header, "-" * len(header)]
    for r in rows:
        vals = " ".join(f"{r[n]!s:>12}" for n in names)
        tau = "/".join(
            f"{r[k]:.1f}" for k in sorted(r) if k.startswith("max_abs_torque_") and r[k] is not None
        )
        status = r["status"]
        if status == "diverged" and r.get("diverged_at_s") is not None:
            status = f"div@{r['diverged_at_s']:.2f}"
        lines.append(
            f"{vals} {status:>9} {'yes' if r['stable'] else 'no':>6} {_mm(r.get('rms_error_m'))} "
            f"{_mm(r.get('max_error_m'))} {tau or '-':>15} {_num(r.get('t_sim_s'))}"
        )
    return "\n".join(lines)


def _mm(x: float | None) -> str:
    return f"{'-':>9}" if x is None else f"{1000 * x:9.2f}"


def _num(x: float | None) -> str:
    return f"{'-':>8}" if x is None else f"{x:8.2f}"
