"""Box-FDDP MPC on the 3DoF benchmark with torque limits (issue 13), over the horizon.

The Crocoddyl peer with |u_1| <= L_1, |u_2| <= L_2 (``torque_limits``: ``SolverBoxFDDP``
with control bounds, the applied torque clipped): Euler 40 x 10 ms nodes, H = 0.4 s,
1 iteration, re-plan 5 ms, the benchmark's cost; the unconstrained peaks are 36.4 / 28.4
N m. Then the front over the horizon (0.4, 0.8, 1.2 s, 10 ms nodes) at 33 / 26 and
30 / 24 N m.

    python benchmarks/peer_torque_limits.py --json docs/peer_torque_limits.json

Needs the ``[peer]`` extra.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np

from predictive_control.experiments.benchmark import machine_description
from predictive_control.experiments.benchmark_arms import load_benchmark
from predictive_control.experiments.peers import (
    CrocoddylMPC,
    CrocoddylMPCSettings,
    PeerUnavailableError,
)
from predictive_control.model.dynamics import PartitionedDynamics
from predictive_control.sim.result import write_json
from predictive_control.sim.simulator import SimulationSettings, simulate

LIMITS = ((34.0, 27.0), (33.0, 26.0), (30.0, 24.0))
HORIZONS_S = (0.4, 0.8, 1.2)
HORIZON_LIMITS = ((33.0, 26.0), (30.0, 24.0))


def run(limits, horizon_s: float, actuation: str, duration_s: float) -> dict:
    """One 3DoF run of the Box-FDDP peer; its summary row plus the settings."""
    bench = load_benchmark("3dof")
    settings = CrocoddylMPCSettings(
        horizon_s=horizon_s,
        integrator="euler",
        terminal_weight_s=0.01,
        torque_limits=None if limits is None else tuple(limits),
        actuation=actuation,
    )
    controller = CrocoddylMPC(bench.robot, bench.trajectory, settings)
    meta = {"arm": "3dof", "method": "crocoddyl-boxfddp", "w_r": 2000.0, "w_tau": 1.0}
    result = simulate(
        PartitionedDynamics(bench.robot),
        controller,
        bench.trajectory,
        bench.q0,
        np.zeros(3),
        SimulationSettings(duration_s=duration_s),
        meta=meta,
    )
    row = result.summary()
    row.update(horizon_s=horizon_s, torque_limits_Nm=limits, label=settings.describe())
    return row


def line(row: dict) -> str:
    tau = "/".join(f"{x:.1f}" for x in row["max_abs_torque_Nm"])
    return (
        f"{row['label']:44} H {row['horizon_s']:.1f} s: {row['status']}, RMS "
        f"{row['rms_error_m'] * 1e3:.2f} mm, max {row['max_error_m'] * 1e3:.2f} mm, "
        f"J {row.get('achieved_cost') or float('nan'):.0f}, max |tau| {tau} N m, t_opt mean "
        f"{row['t_opt_mean_s'] * 1e3:.2f} ms"
    )


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--json", type=Path, default=None)
    parser.add_argument("--duration", type=float, default=10.0, help="simulated time [s]")
    parser.add_argument("--actuation", choices=("python", "native"), default="native")
    args = parser.parse_args(argv)
    cases = [(None, 0.4)] + [(lim, 0.4) for lim in LIMITS]
    cases += [(lim, h) for lim in HORIZON_LIMITS for h in HORIZONS_S if h != 0.4]
    rows = []
    for limits, horizon in cases:
        try:
            row = run(limits, horizon, args.actuation, args.duration)
        except PeerUnavailableError as exc:
            print(f"error: {exc}", file=sys.stderr)
            return exc.exit_code
        rows.append(row)
        print(line(row), flush=True)
    if args.json is not None:
        write_json(args.json, {"machine": machine_description(), "rows": rows})
    return 0


if __name__ == "__main__":
    sys.exit(main())
