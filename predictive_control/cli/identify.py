"""``predictive-control identify``: the springs and a payload from a record of motion.

``identify RECORD`` reads a ``track`` result directory (its model from the result) or a
CSV log (``--robot`` and ``--passive`` give the model), prints the identified stiffness,
damping and rest position of every passive joint (``--joints`` to choose), a link's mass
(``--mass LINK``) or all its inertial parameters (``--inertial LINK``), with 95 %
intervals, the differentiator and the fit, and writes ``--json``, a fit plot (``--plot``)
and the robot file with the identified values (``--write-urdf``). ``identify --excite
--robot ROBOT --out DIR`` first runs the excitation motion on the plant (the plant options
of ``track``) and saves its record in DIR.
"""

from __future__ import annotations

import argparse
import math
import sys
import warnings
from pathlib import Path

import numpy as np

from ..errors import ModelWarning, RecordError, SettingsError
from ..identification.excitation import ExcitationSettings, run_excitation
from ..identification.identify import identify
from ..identification.report import describe, summary
from ..identification.robot_file import write_identified_urdf
from ..identification.sources import robot_of_result
from ..model.passive_joints import parse_passive_spec
from ..model.robot import load_robot
from ..sim.preflight import check_writable_dir, check_writable_file
from ..sim.result import write_json
from .options import add_plant_options, noise_settings, parse_torque_limits, plant_spec
from .progress import progress_bar
from .scenario_options import check_length, parse_lock, parse_vector
from .track import check_output_dir, save_result


def add_parser(sub) -> None:
    p = sub.add_parser(
        "identify",
        help="identify the passive joints (k, c, q_rest) and a payload from recorded motion",
        description="Estimate the passive joints' stiffness, damping and rest position and "
        "a link's mass or inertia from a record of measured motion (a 'track --out' "
        "directory or a CSV log) by weighted least squares with 95 % intervals; or run an "
        "excitation motion on the plant first (--excite).",
    )
    p.add_argument(
        "record", nargs="?", type=Path, help="a track result directory, its result.npz or a CSV"
    )
    m = p.add_argument_group("model (default for a track result: the run's own)")
    m.add_argument("--robot", help="URDF path, bundled or example-robot-data robot name")
    m.add_argument(
        "--passive", action="append", default=[], metavar="JOINT:K:C[:Q_REST]",
        help="make a joint passive (the values are the nominal ones the table compares with)",
    )  # fmt: skip
    m.add_argument("--lock", action="append", default=[], metavar="JOINT=VALUE")
    m.add_argument("--tcp", help="TCP frame")
    m.add_argument("--no-gravity", action="store_true", help="switch gravity off")
    w = p.add_argument_group("what to identify")
    w.add_argument("--joints", help="passive joints to identify, comma separated (default: all)")
    w.add_argument(
        "--mass", action="append", default=[], metavar="LINK",
        help="identify a link's mass (the file's centre of mass and shape kept); repeatable",
    )  # fmt: skip
    w.add_argument(
        "--inertial", action="append", default=[], metavar="LINK",
        help="identify a link's mass, centre of mass and inertia; repeatable",
    )  # fmt: skip
    d = p.add_argument_group("differentiation")
    d.add_argument(
        "--smoothing", type=float, default=None, metavar="SIGMA_S",
        help="sigma of the equations' low-pass [s] (0: none; default: chosen from the noise)",
    )  # fmt: skip
    d.add_argument(
        "--differentiate", action="store_true",
        help="differentiate q'' even where the record holds it",
    )  # fmt: skip
    e = p.add_argument_group("excitation motion (--excite)")
    e.add_argument(
        "--excite", action="store_true",
        help="run the excitation on the plant first (needs --robot and --out)",
    )  # fmt: skip
    defaults = ExcitationSettings()
    e.add_argument("--duration", type=float, default=defaults.duration_s, help="[s]")
    e.add_argument(
        "--base-frequency", type=float, default=defaults.base_frequency_hz,
        help="f0 [Hz]: joint j moves at harmonics j+1, j+1+m, ... of it",
    )  # fmt: skip
    e.add_argument("--harmonics", type=int, default=defaults.harmonics, help="per joint")
    e.add_argument(
        "--amplitude", type=float, default=defaults.amplitude_rad,
        help="peak deviation of each motor-driven joint from q0 [rad]",
    )  # fmt: skip
    e.add_argument("--q0", help="start configuration, comma separated [rad or m]")
    e.add_argument("--torque-limit", action="append", default=[], metavar="JOINT=N")
    e.add_argument("--dt", type=float, default=1e-3, help="plant step [s]")
    e.add_argument("--out", type=Path, help="directory for the excitation's record")
    e.add_argument("--overwrite", action="store_true", help="replace results in --out")
    e.add_argument("--quiet", action="store_true", help="no progress bar")
    add_plant_options(p)
    o = p.add_argument_group("output")
    o.add_argument("--json", type=Path, help="write the estimates and the fit as JSON")
    o.add_argument(
        "--plot", type=Path,
        help="the fit plot (PNG; default identification_fit.png in the result directory, "
        "or NAME_fit.png beside a CSV)",
    )  # fmt: skip
    o.add_argument("--no-plot", action="store_true", help="write no fit plot")
    o.add_argument(
        "--write-urdf", type=Path, metavar="OUT.urdf",
        help="write the robot file with the identified values (track reads it as it is)",
    )  # fmt: skip
    p.add_argument("--seed-replay", type=int, default=0, help="seed of the noise-bias replay")
    p.set_defaults(run=run)


def _names(text: str | None) -> list[str] | None:
    if text is None:
        return None
    return [n.strip() for n in text.split(",") if n.strip()]


def _links(items: list[str]) -> list[str]:
    return [n.strip() for item in items for n in item.split(",") if n.strip()]


def default_plot(args: argparse.Namespace) -> Path | None:
    """Where the fit plot goes: ``--plot``, else beside the record (None: --no-plot)."""
    if args.no_plot:
        return None
    if args.plot is not None:
        return args.plot
    record = args.out if args.excite else args.record
    if record is None:
        return None
    if record.suffix.lower() == ".csv":
        return record.with_name(f"{record.stem}_fit.png")
    return (record if record.suffix.lower() != ".npz" else record.parent) / (
        "identification_fit.png"
    )


def preflight(args: argparse.Namespace) -> None:
    """Every check that needs no robot and no record: outputs, settings, the mode."""
    if not args.excite and args.record is not None and not args.record.exists():
        raise RecordError(
            "no such record", file=str(args.record),
            hint="give a 'track --out' directory, its result.npz or a CSV log",
        )  # fmt: skip
    args.plot = default_plot(args)
    for path, option in ((args.json, "--json"), (args.plot, "--plot"),
                         (args.write_urdf, "--write-urdf")):  # fmt: skip
        check_writable_file(path, option)
    if args.smoothing is not None and not (math.isfinite(args.smoothing) and args.smoothing >= 0):
        raise SettingsError("--smoothing", args.smoothing, "a sigma >= 0 in s")
    if args.excite:
        if args.record is not None:
            raise SettingsError(
                "--excite", args.record, "runs its own motion: give --robot and --out, no record"
            )
        if args.robot is None or args.out is None:
            raise SettingsError("--excite", "without --robot/--out", "needs --robot and --out")
        check_output_dir(args.out, args.overwrite)
        check_writable_dir(args.out, "--out")
        if not (math.isfinite(args.dt) and args.dt > 0):
            raise SettingsError("--dt", args.dt, "a positive plant step in s")
    elif args.record is None:
        raise RecordError(
            "no record given", hint="pass a track result directory or a CSV log, or --excite"
        )


def load_model(args: argparse.Namespace):
    """The model: ``--robot`` with its options, or the record's own (a track result)."""
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always", ModelWarning)
        if args.robot is not None:
            robot = load_robot(
                args.robot,
                tcp_frame=args.tcp,
                passive=[parse_passive_spec(s) for s in args.passive],
                locked_joints=parse_lock(args.lock),
                gravity=(0.0, 0.0, 0.0) if args.no_gravity else None,
                load_visuals=False,
            )
        else:
            if args.passive or args.lock or args.tcp or args.no_gravity:
                raise SettingsError(
                    "--passive/--lock/--tcp/--no-gravity", "without --robot",
                    "the model comes from the record; give --robot to set these",
                )  # fmt: skip
            if args.record.suffix.lower() == ".csv":
                raise RecordError(
                    "a CSV log names no robot", file=str(args.record),
                    hint="give --robot (and --passive as on the robot)",
                )  # fmt: skip
            robot = robot_of_result(args.record)
    for w in caught:
        if issubclass(w.category, ModelWarning):
            print(f"predictive-control: warning: {w.message}", file=sys.stderr, flush=True)
    return robot


def excite(args: argparse.Namespace, robot) -> Path:
    """Run the excitation on the plant; its record is saved in ``--out``."""
    settings = ExcitationSettings(
        duration_s=args.duration, base_frequency_hz=args.base_frequency,
        harmonics=args.harmonics, amplitude_rad=args.amplitude,
    )  # fmt: skip
    q0 = parse_vector(args.q0, "--q0", "rad or m")
    check_length(q0, robot.nq, "--q0", robot.joint_names)
    plant, noise = plant_spec(args), noise_settings(args)
    with progress_bar(f"excite {robot.name}", settings.duration_s, disable=args.quiet) as bar:
        result = run_excitation(
            robot, q0, settings, torque_limits=parse_torque_limits(args.torque_limit),
            dt_s=args.dt, progress=bar, plant=plant.engine, plant_robot=plant.robot_file,
            plant_scale=plant.scale, noise_q=noise.q_std_rad, noise_v=noise.v_std_rad_s,
            seed=noise.seed,
        )  # fmt: skip
    result.meta["locked_joints"] = parse_lock(args.lock) or None
    save_result(result, args.out)
    if result.status != "ok":
        raise RecordError(
            f"the excitation ended '{result.status}' at t = {result.t[-1]:.3f} s: "
            f"{result.message}", file=str(args.out),
            hint="a smaller --amplitude or --base-frequency",
        )  # fmt: skip
    peaks = ", ".join(f"{x:.3g}" for x in np.abs(result.tau).max(axis=0))
    swing = ", ".join(f"{x:.2f}" for x in np.ptp(result.q, axis=0))
    print(f"excitation: {settings.duration_s:g} s on the {plant.engine} plant; max |tau| "
          f"{peaks} N m (clipped to the limits); joint ranges {swing} rad; record in "
          f"{args.out}", flush=True)  # fmt: skip
    return args.out


def run(args: argparse.Namespace) -> int:
    """Identify; exit 0, or the error's code (12: the record cannot be used)."""
    preflight(args)
    robot = load_model(args)
    record = excite(args, robot) if args.excite else args.record
    found = identify(
        record, robot, passive=_names(args.joints), masses=_links(args.mass),
        inertials=_links(args.inertial), smoothing_s=args.smoothing,
        differentiate=args.differentiate, seed=args.seed_replay,
    )  # fmt: skip
    print(describe(found), flush=True)
    if args.json is not None:
        write_json(args.json, summary(found))
        print(f"estimates: {args.json}")
    if args.plot is not None:
        from ..viz.identification_plot import plot_identification_fit

        plot_identification_fit(found.series, args.plot, f"{robot.name}: {record}")
        print(f"fit plot: {args.plot}")
    if args.write_urdf is not None:
        links = found.link_inertias()
        write_identified_urdf(
            robot, args.write_urdf, found.passive_joints(), links,
            note=f"k, c, q_rest of {', '.join(found.regressor.parameters.passive) or 'none'}"
            + (f" and the inertial of {', '.join(links)}" if links else "")
            + f" identified by predictive-control from {record}",
        )  # fmt: skip
        locked = f" (with --lock as in the run: {', '.join(args.lock)})" if args.lock else ""
        print(f"robot file with the identified values: {args.write_urdf}; "
              f"'track {args.write_urdf}' plans with them{locked}")  # fmt: skip
    return 0
