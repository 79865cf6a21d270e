"""A spatial arm from example-robot-data with two passive wrist springs, tracking in 3D.

The UR5's wrist_1 and wrist_2 joints are turned into spring-dampers (no motor) without
editing its URDF; the remaining four motors make the tool flange follow a half circle of
radius 0.15 m in a vertical plane (l = 3 outputs), with gravity. Writes the plots, the
result files and a self-contained replay page (stroboscopic view).

    python examples/spatial_ur5.py --out out/ur5
    python examples/spatial_ur5.py --duration 0.5 --no-viz --out /tmp/ur5   # quick check
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np

from predictive_control import HalfCircle, PassiveJoint, RobotSource, RunOptions, Start, track
from predictive_control.viz import plots

Q0 = np.array([0.0, -1.2, 1.5, -1.8, -1.57, 0.0])
"""Start configuration [rad]; the springs rest there (rest positions below)."""
PASSIVE = [
    PassiveJoint("wrist_1_joint", stiffness=20.0, damping=1.0, rest_position=-1.8),
    PassiveJoint("wrist_2_joint", stiffness=10.0, damping=0.5, rest_position=-1.57),
]


def main(argv: list[str] | None = None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", type=Path, default=Path("out/ur5"), help="output directory")
    parser.add_argument("--duration", type=float, default=4.0, help="simulated time [s]")
    parser.add_argument("--no-viz", action="store_true", help="skip the HTML replay page")
    args = parser.parse_args(argv)

    # The flange starts at (0.617, 0.109, 0.281) m; the circle starts there, in the x-z plane.
    path = HalfCircle(center=(0.467, 0.109, 0.281), radius=0.15, plane="xz", duration_s=3.0)
    result = track(
        RobotSource("ur5", passive=PASSIVE),
        path,
        start=Start(q0=Q0),
        run=RunOptions(duration_s=args.duration),
    )
    result.save(args.out)
    for p in plots.write_standard_plots({"vpc-multisegment": result}, args.out):
        print(f"wrote {p}")
    print(
        f"{result.status}: RMS |E_r| {1000 * result.rms_error():.3f} mm, "
        f"max {1000 * result.max_error():.3f} mm, max |tau| "
        + ", ".join(f"{x:.1f}" for x in result.max_abs_torque())
        + " N m"
    )
    if not args.no_viz:
        from predictive_control.model.robot import load_robot
        from predictive_control.viz import export_html

        page = export_html(load_robot("ur5", passive=PASSIVE), result, args.out / "replay.html")
        print(f"wrote {page}")
    return result


if __name__ == "__main__":
    main()
