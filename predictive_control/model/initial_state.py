"""Initial configurations: TCP on the path start with the springs relaxed.

For a robot of its own a user rarely knows a configuration whose TCP lies on the path's
first point. :func:`relaxed_configuration_at` finds one by damped least squares on the
actuated joints (passive joints stay at their spring rest positions), from the neutral
configuration and a few seeded random restarts; it returns None when the point cannot be
reached that way.
"""

from __future__ import annotations

import numpy as np
import pinocchio as pin

from .dynamics import PartitionedDynamics

IK_TOLERANCE_M = 1e-9
"""Position error below which the inverse kinematics counts as solved [m]."""


def relaxed_configuration_at(
    dynamics: PartitionedDynamics,
    target: np.ndarray,
    axes: list[int],
    frame_id: int | None = None,
    restarts: int = 12,
    iterations: int = 200,
    seed: int = 0,
    all_joints: bool = False,
) -> np.ndarray | None:
    """A configuration with relaxed springs whose frame origin is at ``target``.

    Args:
        dynamics: Robot dynamics (for kinematics).
        target: Point on the task axes [m], shape (l,).
        axes: World axes of the target.
        frame_id: Frame to place (default the TCP).
        restarts: Random restarts after the neutral start.
        iterations: Gauss-Newton iterations per start.
        seed: Seed of the restarts.
        all_joints: Move the passive joints too (pure kinematic reachability).

    Returns:
        The configuration closest to neutral among the solutions found, or None.
    """
    robot, model = dynamics.robot, dynamics.model
    frame = robot.tcp_frame_id if frame_id is None else frame_id
    act = robot.actuated_v if robot.actuated_v.size and not all_joints else np.arange(model.nv)
    rng = np.random.default_rng(seed)
    q_rest = robot.neutral()
    starts = [q_rest]
    for _ in range(restarts):
        dq = np.zeros(model.nv)
        dq[act] = rng.uniform(-np.pi, np.pi, act.size)
        starts.append(pin.integrate(model, q_rest, dq))
    best, best_norm = None, np.inf
    for q in starts:
        q = q.copy()
        for _ in range(iterations):
            p, J, _ = dynamics.frame_kinematics(q, np.zeros(model.nv), frame)
            err = np.asarray(target) - p[axes]
            if np.linalg.norm(err) < IK_TOLERANCE_M:
                break
            Ja = J[axes][:, act]
            step = Ja.T @ np.linalg.solve(Ja @ Ja.T + 1e-6 * np.eye(len(axes)), err)
            dq = np.zeros(model.nv)
            dq[act] = step
            q = pin.integrate(model, q, dq)
        p = dynamics.frame_position(q, frame)[axes]
        if np.linalg.norm(np.asarray(target) - p) < 1e-6:
            norm = np.linalg.norm(pin.difference(model, q_rest, q))
            if norm < best_norm:
                best, best_norm = q, norm
    return best


def path_reachable(
    dynamics: PartitionedDynamics, trajectory, samples: int = 12
) -> tuple[bool, float | None]:
    """Whether sampled points of a path are within the arm's kinematic reach.

    Every joint may move (springs can deflect), so "not reachable" means that no
    configuration puts the TCP there.

    Returns:
        (all reachable, first unreachable time [s] or None).
    """
    for t in np.linspace(0.0, trajectory.duration_s, samples):
        point = trajectory.position(float(t))
        q = relaxed_configuration_at(
            dynamics, point, list(trajectory.axes), restarts=6, all_joints=True
        )
        if q is None:
            return False, float(t)
    return True, None
