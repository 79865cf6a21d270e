"""Run the Crocoddyl FDDP MPC peer on the 3DoF and 4DoF benchmarks (headless).

Needs the ``[peer]`` extra (pin==4.0.0 with crocoddyl==3.2.1) in its own environment:

    python3 -m venv /work/peer-venv && . /work/peer-venv/bin/activate
    pip install "predictive-control[peer]"      # or: pip install -e ".[peer]"
    python examples/peer_crocoddyl.py --arm 3dof --horizon 0.4

Prints the tracking error over [0, 10] s and [0, 7] s, max |tau|, the closed-loop cost
J = int (w_r^2 |E_r|^2 + w_tau^2 |tau|^2) dt, and the solve time per re-plan.
"""

from __future__ import annotations

import argparse
import sys

import numpy as np

from predictive_control.experiments.benchmark_arms import ARMS, load_benchmark
from predictive_control.experiments.peers import (
    CrocoddylMPC,
    CrocoddylMPCSettings,
    PeerUnavailableError,
)
from predictive_control.model.dynamics import PartitionedDynamics
from predictive_control.sim.result import PAPER_WINDOW_S, SimulationResult
from predictive_control.sim.simulator import SimulationSettings, simulate

DESIGN_DOC = {
    ("3dof", 0.4): "3.84 / 13.1 mm, J 4069, solve 0.58 ms median",
    ("3dof", 0.8): "0.75 / 1.89 mm, J 3495, solve 1.21 ms median",
}
"""The Crocoddyl peer figures of shared/design/multi-segment-vpc.md (RMS / max over [0, 10] s)."""


def run(
    arm: str, settings: CrocoddylMPCSettings, duration_s: float = 10.0, dt_s: float = 1e-3
) -> SimulationResult:
    """Simulate the peer on one benchmark arm (spec ``benchmark.md``) with our RK4 plant.

    The arm, the half circle and the initial state (relaxed springs, TCP exactly on
    r_d(0) by two-link inverse kinematics) come from :func:`load_benchmark`.
    """
    bench = load_benchmark(arm)
    robot = bench.robot
    controller = CrocoddylMPC(robot, bench.trajectory, settings)
    meta = {
        "arm": arm,
        "robot": robot.name,
        "method": controller.name,
        "w_r": settings.w_r,
        "w_tau": settings.w_tau,
        "horizon_s": settings.horizon_s,
        "node_dt_s": settings.node_dt_s,
        "replan_interval_s": settings.replan_interval_s,
        "iterations": settings.iterations,
        "use_feedback_gains": settings.use_feedback_gains,
        "terminal_weight_s": settings.terminal_weight_s,
    }
    return simulate(
        PartitionedDynamics(robot),
        controller,
        bench.trajectory,
        bench.q0,
        np.zeros(robot.nv),
        SimulationSettings(duration_s=duration_s, dt_s=dt_s),
        meta=meta,
    )


def report(result: SimulationResult, arm: str, settings: CrocoddylMPCSettings) -> str:
    """The figures of one run as text."""
    t_opt = np.asarray(result.t_opt) * 1e3
    warm = t_opt[1:] if t_opt.size > 1 else t_opt
    end = float(result.t[-1]) if result.t.size else 0.0
    lines = [
        f"{arm}, H = {settings.horizon_s} s, {settings.n_nodes} x {settings.node_dt_s * 1e3:g} ms"
        f" nodes, re-plan {settings.replan_interval_s * 1e3:g} ms, {settings.iterations} FDDP"
        f" iteration(s), feedback gains {'on' if settings.use_feedback_gains else 'off'}:"
        f" status {result.status} (until {end:.3f} s) {result.message}",
        f"  [0, {end:g}] s: RMS {result.rms_error() * 1e3:.3f} mm, max"
        f" {result.max_error() * 1e3:.3f} mm",
        f"  [0, {PAPER_WINDOW_S:g}] s: RMS {result.rms_error(PAPER_WINDOW_S) * 1e3:.3f} mm, max"
        f" {result.max_error(PAPER_WINDOW_S) * 1e3:.3f} mm",
        f"  max |tau| = {', '.join(f'{x:.2f}' for x in result.max_abs_torque())} N m;"
        f" J = {result.achieved_cost(settings.w_r, settings.w_tau):.1f}",
        f"  solve time per re-plan ({t_opt.size} re-plans): mean {np.mean(warm):.3f} ms,"
        f" median {np.median(warm):.3f} ms, max {np.max(warm):.3f} ms"
        f" (cold first plan: {t_opt[0]:.1f} ms, excluded); t_sim {result.t_sim_s:.1f} s",
    ]
    if (arm, settings.horizon_s) in DESIGN_DOC:
        lines.append(f"  design doc's Crocoddyl peer: {DESIGN_DOC[(arm, settings.horizon_s)]}")
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--arm", choices=[*ARMS, "all"], default="all")
    parser.add_argument("--horizon", type=float, nargs="+", default=None, help="horizon(s) H [s]")
    parser.add_argument("--node-dt", type=float, default=0.01, help="node duration [s]")
    parser.add_argument("--replan", type=float, default=0.005, help="re-plan interval [s]")
    parser.add_argument("--iterations", type=int, default=1, help="FDDP iterations per re-plan")
    parser.add_argument("--feedback", action="store_true", help="apply FDDP's feedback gains")
    parser.add_argument("--integrator", choices=("rk4", "euler"), default="rk4")
    parser.add_argument(
        "--actuation",
        choices=("python", "native"),
        default="python",
        help="spring-damper actuation model: Python callback or compiled (needs a compiler)",
    )
    parser.add_argument(
        "--torque-limits",
        type=float,
        nargs="+",
        default=None,
        help="|u_i| <= limit_i [N m], one per motor: Box-FDDP (e.g. 33 26 on the 3DoF arm)",
    )
    parser.add_argument(
        "--terminal-weight",
        type=float,
        default=0.0,
        help="terminal tracking weight as a duration [s]; 0 = exactly our cost (default)",
    )
    parser.add_argument("--duration", type=float, default=10.0, help="simulated time [s]")
    parser.add_argument("--no-viz", action="store_true", help="accepted; this script is headless")
    args = parser.parse_args(argv)

    arms = list(ARMS) if args.arm == "all" else [args.arm]
    for arm in arms:
        horizons = args.horizon or ([0.4, 0.8] if arm == "3dof" else [0.4])
        for horizon in horizons:
            settings = CrocoddylMPCSettings(
                horizon_s=horizon,
                node_dt_s=args.node_dt,
                replan_interval_s=args.replan,
                iterations=args.iterations,
                use_feedback_gains=args.feedback,
                terminal_weight_s=args.terminal_weight,
                integrator=args.integrator,
                actuation=args.actuation,
                torque_limits=None if args.torque_limits is None else tuple(args.torque_limits),
            )
            try:
                result = run(arm, settings, duration_s=args.duration)
            except PeerUnavailableError as exc:
                print(f"error: {exc}", file=sys.stderr)
                return exc.exit_code
            print(report(result, arm, settings), flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
