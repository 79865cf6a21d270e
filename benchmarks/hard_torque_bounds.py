"""Our torque-limited 3DoF rows (docs/guide/limits.md): penalty rows against hard bounds.

The 3DoF benchmark over 10 s (the paper's settings, 1 ms RK4 plant, re-plan 5 ms) with
|tau_1| <= L_1, |tau_2| <= L_2 at 33 / 26 and 30 / 24 N m, H 0.4 / 0.8 / 1.2 s, each row
with ``torque_bounds`` "penalty" and "hard": RMS and max error, the peak applied torques
(never beyond the limits: the applied torque is clipped) and the status with the robot
file's joint limits. acados' figures at the same horizon are in docs/results/peers.md.

    python benchmarks/hard_torque_bounds.py --json hard_torque_bounds.json
    python benchmarks/hard_torque_bounds.py --relinearise --json hard_torque_relinearised.json

``--relinearise``: the same rows (and K 48 at 30 / 24 N m, H 0.8 s) with
``limit_relinearisation`` and ``max_limit_iterations`` 8.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np

from predictive_control.control.multisegment import MultiSegmentSettings
from predictive_control.experiments import registry
from predictive_control.experiments.benchmark import machine_description
from predictive_control.experiments.benchmark_arms import load_benchmark
from predictive_control.sim.result import write_json
from predictive_control.sim.simulator import SimulationSettings, simulate

ROWS = (
    (0.4, 16, (33.0, 26.0)),
    (0.4, 16, (30.0, 24.0)),
    (0.8, 32, (33.0, 26.0)),
    (0.8, 48, (33.0, 26.0)),
    (0.8, 32, (30.0, 24.0)),
    (1.2, 48, (33.0, 26.0)),
    (1.2, 48, (30.0, 24.0)),
)
"""(H [s], K, (L_1, L_2) [N m]) of the guide's table."""
RELINEARISED_ROWS = ((0.8, 48, (30.0, 24.0)),)
"""Further rows of ``--relinearise`` (the benchmark's K of acados' floor comparison)."""
RELINEARISED_ITERATIONS = 8
"""``max_limit_iterations`` of ``--relinearise`` (with 3 the 30 / 24 N m row at H 0.8 s,
K 32 ends at 29.0 mm; docs/guide/limits.md)."""


def run(
    horizon_s: float, segments: int, limits, bounds: str, duration_s: float, relinearise=False
) -> dict:
    """One closed-loop run; its summary row plus the settings."""
    bench = load_benchmark("3dof")
    extra = {}
    if relinearise:
        extra = {"limit_relinearisation": True, "max_limit_iterations": RELINEARISED_ITERATIONS}
    settings = MultiSegmentSettings(
        horizon_s=horizon_s,
        segments=segments,
        torque_bounds=bounds,
        torque_limits={"A1": limits[0], "A2": limits[1]},
        **extra,
    )
    controller = registry.make_controller("vpc-multisegment", bench, settings)
    result = simulate(bench.dynamics, controller, bench.trajectory, bench.q0, np.zeros(3),
                      SimulationSettings(duration_s=duration_s), meta={"arm": "3dof"})  # fmt: skip
    result.apply_joint_limits(bench.robot.joint_limits)
    row = result.summary()
    row.update(horizon_s=horizon_s, segments=segments, torque_limits_Nm=list(limits),
               torque_bounds=bounds, limit_replans=controller.limit_replans,
               limit_relinearisation=relinearise)  # fmt: skip
    return row


def line(row: dict) -> str:
    tau = "/".join(f"{x:.4f}" for x in row["max_abs_torque_Nm"])
    lim = "/".join(f"{x:g}" for x in row["torque_limits_Nm"])
    return (
        f"H {row['horizon_s']:.1f} s K {row['segments']:2d} {lim} N m {row['torque_bounds']:7}: "
        f"{row['status']}, RMS {row['rms_error_m'] * 1e3:.3f} mm, "
        f"max {row['max_error_m'] * 1e3:.1f} mm, max |tau| {tau} N m, "
        f"t_opt mean {row['t_opt_mean_s'] * 1e3:.2f} ms"
    )


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--json", type=Path, default=None)
    parser.add_argument("--duration", type=float, default=10.0, help="simulated time [s]")
    parser.add_argument("--relinearise", action="store_true",
                        help="limit_relinearisation, 8 active-set iterations")  # fmt: skip
    args = parser.parse_args(argv)
    rows = []
    for horizon_s, segments, limits in ROWS + (RELINEARISED_ROWS if args.relinearise else ()):
        for bounds in ("penalty", "hard"):
            rows.append(run(horizon_s, segments, limits, bounds, args.duration, args.relinearise))
            print(line(rows[-1]), flush=True)
    if args.json is not None:
        write_json(args.json, {"machine": machine_description(), "rows": rows})
    return 0


if __name__ == "__main__":
    sys.exit(main())
