"""``predictive-control replay DIR``: replay a saved result in the browser or as HTML."""

from __future__ import annotations

import argparse
import warnings
from pathlib import Path

from ..errors import ModelWarning, PredictiveControlError
from ..model.robot import load_robot
from ..sim.preflight import check_writable_file
from ..sim.result import SimulationResult


class ResultNotFoundError(PredictiveControlError):
    """The directory holds no result.npz."""

    exit_code = 9


def add_parser(sub) -> None:
    p = sub.add_parser(
        "replay",
        help="replay a saved result (meshcat in the browser, or a static HTML page)",
        description="Animate a result written by 'track --out DIR' or 'benchmark': robot, "
        "desired and realised TCP path, stroboscopic copies.",
    )
    p.add_argument("directory", type=Path, help="directory with result.npz")
    p.add_argument("--html", type=Path, help="write a self-contained page instead of serving")
    p.add_argument("--speed", type=float, default=1.0, help="playback speed (0.25: 4x slower)")
    p.add_argument("--strobe", type=int, default=8, help="number of stroboscopic copies")
    p.add_argument("--robot", help="robot to use when the result does not name a loadable one")
    p.set_defaults(run=run)


def load_for_replay(directory: Path, robot_source: str | None = None):
    """The result in ``directory`` and the robot that produced it."""
    path = directory / "result.npz" if directory.is_dir() else directory
    if not path.exists():
        raise ResultNotFoundError(
            f"{directory}: no result.npz", "pass the --out directory of a 'track' run"
        )
    result = SimulationResult.load(path)
    meta = result.meta
    source = robot_source or meta.get("robot_source") or meta.get("robot")
    locked = meta.get("locked_joints") or None
    with warnings.catch_warnings():  # track printed them already
        warnings.simplefilter("ignore", ModelWarning)
        robot = load_robot(
            source,
            tcp_frame=meta.get("tcp_frame"),
            locked_joints=locked,
            fixed_base=bool(meta.get("fixed_base", False)),
        )
    return robot, result


def run(args: argparse.Namespace) -> int:
    from ..viz import default_strobe_times, export_html, replay
    from ..viz.player import viewer_session

    check_writable_file(args.html, "--html")
    robot, result = load_for_replay(args.directory, args.robot)
    times = default_strobe_times(result.t, args.strobe) if args.strobe > 0 else ()
    if args.html is not None:
        export_html(robot, result, args.html, strobe_times=times)
        print(f"replay page written to {args.html}")
        return 0
    with viewer_session() as viewer:  # SIGTERM stops the server as Ctrl-C does
        replay(robot, result, viewer=viewer, speed=args.speed, strobe_times=times, loop=True)
    return 0
