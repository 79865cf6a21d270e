"""The Crocoddyl peer on three real arms with gravity (issue 13): UR5, UR10, Panda.

The cases, as ``predictive-control track`` sets them up:

* ``ur5``: ``track ur5 --passive wrist_1_joint:20:1:-1.8 --passive
  wrist_2_joint:10:0.5:-1.57 --q0 0,-1.2,1.5,-1.8,-1.57,0 --shape half-circle --radius
  0.15 --plane xz --center 0.467,0.109,0.281 --path-duration 3 --hold 1``;
* ``ur10``: fully actuated, ``track ur10 --q0 0,-1.2,1.5,-1.8,-1.57,0 --shape half-circle
  --radius 0.08 --plane xz --path-duration 2 --hold 0.5`` (the circle starts at the TCP);
* ``panda``: ``track panda --lock panda_finger_joint1=0 --lock panda_finger_joint2=0
  --q0 0,-0.785,0,-2.356,0,1.571,0.785 --passive panda_joint5:20:1:REST5 --passive
  panda_joint7:10:0.5:REST7 --shape half-circle --radius 0.05 --plane xz
  --path-duration 2 --hold 0.5``, with the rest positions that balance gravity at q0
  (:func:`balancing_rest_positions`; the dampers, not given by the issue, are the UR5's).

    python benchmarks/peer_arms.py --json docs/peer_arms.json
    python benchmarks/peer_arms.py --case panda --state-weight 0.1 0.3 --effort control

Needs the ``[peer]`` extra.
"""

from __future__ import annotations

import argparse
import itertools
import sys
from dataclasses import replace
from pathlib import Path

import numpy as np
import pinocchio as pin

from predictive_control.experiments.benchmark import machine_description
from predictive_control.experiments.options import RobotSource
from predictive_control.experiments.peers import PeerUnavailableError
from predictive_control.experiments.peers.crocoddyl_tracking import ARM_SETTINGS, run_crocoddyl
from predictive_control.experiments.scenario import TrackingProblem
from predictive_control.model.passive_joints import PassiveJoint
from predictive_control.model.robot import load_robot
from predictive_control.sim.result import write_json
from predictive_control.task.trajectory import HalfCircle

CASES = ("ur5", "ur10", "panda")
UR_Q0 = (0.0, -1.2, 1.5, -1.8, -1.57, 0.0)
PANDA_Q0 = (0.0, -0.785, 0.0, -2.356, 0.0, 1.571, 0.785)
PANDA_LOCKED = {"panda_finger_joint1": 0.0, "panda_finger_joint2": 0.0}
PANDA_SPRINGS = {"panda_joint5": (20.0, 1.0), "panda_joint7": (10.0, 0.5)}
"""Passive Panda joints: (stiffness [N m/rad], damping [N m s/rad])."""


def balancing_rest_positions(
    robot_name: str, q0, springs: dict[str, tuple[float, float]], locked: dict[str, float]
) -> dict[str, float]:
    """Rest positions q_rest of springs that hold the arm still at q0 under gravity.

    At rest the passive rows of the equation of motion read ``g_j(q0) = -k_j (q0_j -
    q_rest_j)``, so ``q_rest_j = q0_j + g_j(q0) / k_j`` (g: Pinocchio's generalised
    gravity, the torque that holds the arm).
    """
    robot = load_robot(robot_name, locked_joints=locked, load_visuals=False)
    q0 = np.asarray(q0, dtype=float)
    g = pin.computeGeneralizedGravity(robot.model, robot.model.createData(), q0)
    rest = {}
    for name, (k, _) in springs.items():
        j = robot.model.getJointId(name)
        idx = robot.model.joints[j].idx_v
        rest[name] = float(q0[idx] + g[idx] / k)
    return rest


def arm_problem(case: str) -> tuple[TrackingProblem, float]:
    """(problem, simulated duration [s]) of one case."""
    if case == "ur5":
        passive = [
            PassiveJoint("wrist_1_joint", stiffness=20, damping=1, rest_position=-1.8),
            PassiveJoint("wrist_2_joint", stiffness=10, damping=0.5, rest_position=-1.57),
        ]
        problem = TrackingProblem.from_source(RobotSource("ur5", passive=passive))
        path = HalfCircle(center=(0.467, 0.109, 0.281), radius=0.15, plane="xz", duration_s=3.0)
        return problem.with_trajectory(path, q0=np.array(UR_Q0)), 4.0
    if case == "ur10":
        problem = TrackingProblem.from_source("ur10")
        return _from_tcp(problem, np.array(UR_Q0), 0.08, 2.0), 2.5
    if case == "panda":
        rest = balancing_rest_positions("panda", PANDA_Q0, PANDA_SPRINGS, PANDA_LOCKED)
        passive = [
            PassiveJoint(name, stiffness=k, damping=c, rest_position=rest[name])
            for name, (k, c) in PANDA_SPRINGS.items()
        ]
        problem = TrackingProblem.from_source(
            RobotSource("panda", passive=passive, locked_joints=PANDA_LOCKED)
        )
        return _from_tcp(problem, np.array(PANDA_Q0), 0.05, 2.0), 2.5
    raise SystemExit(f"unknown case {case!r}: use one of {CASES}")


def _from_tcp(problem: TrackingProblem, q0, radius: float, duration_s: float):
    """A half circle in xz that starts at the TCP (``track``'s default centre)."""
    tcp = problem.tcp_position(q0)
    center = tcp.copy()
    center[0] -= radius
    path = HalfCircle(center=tuple(center), radius=radius, plane="xz", duration_s=duration_s)
    return problem.with_trajectory(path, q0=q0)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--case", action="append", choices=CASES, help="case (default all)")
    parser.add_argument("--state-weight", type=float, nargs="+", default=None)
    parser.add_argument(
        "--effort",
        nargs="+",
        choices=("control", "control-grav"),
        default=None,
        help="torque term: |u|^2 (our cost) or |tau - g(q)|^2 (default)",
    )
    parser.add_argument("--actuation", choices=("python", "native"), default="python")
    parser.add_argument("--duration", type=float, default=None, help="simulated time [s]")
    parser.add_argument("--json", type=Path, default=None)
    args = parser.parse_args(argv)
    rows = []
    grid = itertools.product(
        args.state_weight or [ARM_SETTINGS.state_weight],
        args.effort or [ARM_SETTINGS.effort_residual],
    )
    for w_x, effort in grid:
        settings = replace(
            ARM_SETTINGS, state_weight=w_x, effort_residual=effort, actuation=args.actuation
        )
        for case in args.case or CASES:
            problem, duration = arm_problem(case)
            try:
                result = run_crocoddyl(problem, settings, duration_s=args.duration or duration)
            except PeerUnavailableError as exc:
                print(f"error: {exc}", file=sys.stderr)
                return exc.exit_code
            row = {**result.summary(), "case": case, "state_weight": w_x, "effort": effort}
            rows.append(row)
            print(
                f"{case:6} w_x {w_x:g} {effort}: {row['status']}, RMS "
                f"{row['rms_error_m'] * 1e3:.4f} mm, max {row['max_error_m'] * 1e3:.4f} mm, "
                f"J {row.get('achieved_cost', float('nan')):.2f}, t_opt mean "
                f"{row['t_opt_mean_s'] * 1e3:.2f} ms, max |tau| "
                f"{max(row['max_abs_torque_Nm']):.1f} N m",
                flush=True,
            )
    if args.json is not None:
        doc = {"machine": machine_description(), "settings": ARM_SETTINGS.__dict__, "rows": rows}
        write_json(args.json, doc)
    return 0


if __name__ == "__main__":
    sys.exit(main())
