"""The paper's two benchmark problems (``docs/benchmark-spec.md``): arm, task, initial state.

Both arms track the half circle of radius 1.2 m about (0.2, 0.4) m, counter-clockwise
from (1.4, 0.4) m, in T = 5 s with the 9th-order rest-to-rest law, then hold; they start
at rest with the springs relaxed and the TCP on the start point, on the fitted elbow
branch (3DoF: absolute angles ~[-39.54, 49.27, 49.27] deg; 4DoF ~[-27.33, -27.33,
59.23, 59.23] deg). The initial configuration is computed by exact two-link inverse
kinematics of the arm with relaxed springs, not from the rounded angles.
"""

from __future__ import annotations

import math

import numpy as np

from ..errors import SettingsError
from ..model.dynamics import PartitionedDynamics
from ..model.robot import Robot, load_robot
from ..task.relaxed_point import two_link_ik
from ..task.trajectory import HalfCircle, Trajectory
from .scenario import TrackingProblem

ARMS = ("3dof", "4dof")
BENCHMARK_DURATION_S = 10.0
"""Simulated time of every benchmark run, the window of its metrics [s]."""


def relaxed_start(robot: Robot, trajectory: Trajectory, arm: str, elbow_sign: float = 1.0):
    """Initial joint angles with relaxed springs and the TCP on r_d(0)."""
    start = trajectory.position(0.0)
    if arm == "3dof":
        q1, q2 = two_link_ik(start, 0.8, 1.2, elbow_sign)
        return np.array([q1, q2, 0.0])
    q1, q3 = two_link_ik(start, 1.0, 1.0, elbow_sign)
    return np.array([q1, 0.0, q3, 0.0])


def load_benchmark(arm: str, variant: str = "ccw") -> TrackingProblem:
    """The benchmark problem of one arm: its tracking problem over the 10 s window.

    Args:
        arm: "3dof" or "4dof".
        variant: "ccw" (fitted default: upper half counter-clockwise, T = 5 s) or "cw"
            (the alternative that fits equally well: clockwise, other elbow, T = 5.25 s).
    """
    if arm not in ARMS:
        raise SettingsError("arm", arm, f"use one of {ARMS}")
    robot = load_robot(f"planar_{arm}")
    if variant == "ccw":
        traj = HalfCircle(center=(0.2, 0.4), radius=1.2, duration_s=5.0)
        elbow = 1.0
    elif variant == "cw":
        traj = HalfCircle(
            center=(0.2, 0.4),
            radius=1.2,
            duration_s=5.25,
            start_angle_rad=math.pi,
            sweep_rad=-math.pi,
        )
        elbow = -1.0
    else:
        raise SettingsError("variant", variant, "use 'ccw' or 'cw'")
    q0 = relaxed_start(robot, traj, arm, elbow)
    return TrackingProblem(
        robot, PartitionedDynamics(robot), traj, q0, np.zeros(robot.nv),
        "TCP on the path start, springs relaxed (two-link inverse kinematics)",
        duration_s=BENCHMARK_DURATION_S, arm=arm,
    )  # fmt: skip
