"""Initial configurations: TCP on the path start, at rest in static equilibrium.

For a robot of its own a user rarely knows a configuration whose TCP lies on the path's
first point. :func:`relaxed_configuration_at` finds one by damped least squares on the
actuated joints (passive joints stay at their spring rest positions), from the neutral
configuration and a few seeded random restarts; it returns None when the point cannot be
reached that way. Under gravity a relaxed spring does not hold its link:
:func:`equilibrium_configuration_at` moves on from there to a configuration where the
unactuated rows of the static equations hold as well (springs balance gravity; the motors
supply tau_s(q), :meth:`~predictive_control.model.dynamics.PartitionedDynamics.static_torque`),
and :func:`static_sag` says how far a given configuration is from that.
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


MAX_STEP_RAD = 0.2
"""Largest joint step of one Gauss-Newton iteration of :func:`equilibrium_configuration_at`."""


def _static_rows(dynamics: PartitionedDynamics, q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """T_u (g - tau_passive(q, 0)) and its derivative (tangent space)."""
    G, dG = dynamics.static_force_many(q[None, :])
    return dynamics.T_u @ G[0], dynamics.T_u @ dG[0]


def equilibrium_configuration_at(
    dynamics: PartitionedDynamics,
    target: np.ndarray,
    axes: list[int],
    frame_id: int | None = None,
    start: np.ndarray | None = None,
    iterations: int = 100,
) -> np.ndarray | None:
    """A configuration at rest in static equilibrium whose frame origin is at ``target``.

    Solves ``r(q) = target`` (l rows) and ``T_u (g(q) - tau_passive(q, 0)) = 0`` (the
    unactuated rows of Eq. (1) at rest) by Gauss-Newton with minimum-norm steps over all
    joints, from ``start`` (default :func:`relaxed_configuration_at`); the static rows are
    divided by the springs' stiffness so that both parts are lengths and angles.

    Returns:
        The configuration, or None when no balanced one is found near the start.
    """
    robot, model = dynamics.robot, dynamics.model
    frame = robot.tcp_frame_id if frame_id is None else frame_id
    q = start if start is not None else relaxed_configuration_at(dynamics, target, axes, frame)
    if q is None:
        return None
    q = np.array(q, dtype=float)
    p = dynamics.n_constraints
    if p == 0:
        return q
    stiffness = np.abs(np.diag(robot.passive_torque_derivatives()[0]))
    scale = 1.0 / np.maximum(np.abs(dynamics.T_u) @ stiffness, 1.0)  # [rad / (N m)]
    target = np.asarray(target, dtype=float)
    q_start = q.copy()
    for _ in range(iterations):
        pos, J, _ = dynamics.frame_kinematics(q, np.zeros(model.nv), frame)
        g_u, dg_u = _static_rows(dynamics, q)
        residual = np.concatenate([target - pos[axes], -scale * g_u])
        if np.max(np.abs(residual)) < IK_TOLERANCE_M * 1e-3:
            return q
        A = np.vstack([J[axes], scale[:, None] * dg_u])
        gram = A @ A.T + 1e-10 * np.eye(A.shape[0])
        step = A.T @ np.linalg.solve(gram, residual)
        if np.max(np.abs(residual)) > 1e-6:
            # ... and, in the null space of the equations, back towards the start (until
            # close: then plain Gauss-Newton converges quadratically).
            back = 0.5 * pin.difference(model, q, q_start)
            step += back - A.T @ np.linalg.solve(gram, A @ back)
        size = np.max(np.abs(step))
        q = pin.integrate(model, q, step * min(1.0, MAX_STEP_RAD / max(size, 1e-300)))
    pos = dynamics.frame_position(q, frame)[axes]
    g_u, _ = _static_rows(dynamics, q)
    ok = np.linalg.norm(target - pos) < 1e-6 and np.max(np.abs(scale * g_u)) < 1e-9
    return q if ok else None


def static_sag(dynamics: PartitionedDynamics, q: np.ndarray) -> tuple[np.ndarray, dict[str, float]]:
    """How far the unactuated joints would sag from q at rest, and the spring rest
    positions that would hold q.

    Returns:
        (sag, rest): the first-order deflection ``-(T_u dG T_u^T)^-1 T_u G`` of the
        unactuated coordinates [rad or m], shape (f - rank H,); and, when the unactuated
        rows are the passive joints themselves (one motor per actuated joint), the rest
        position of each passive joint that makes q an equilibrium,
        ``q_rest = q + g(q) / k`` (joints without a spring are left out).
    """
    robot = dynamics.robot
    p = dynamics.n_constraints
    if p == 0:
        return np.zeros(0), {}
    g_u, dg_u = _static_rows(dynamics, q)
    Tu = dynamics.T_u
    try:
        sag = -np.linalg.solve(dg_u @ Tu.T, g_u)
    except np.linalg.LinAlgError:
        sag = np.full(p, np.inf)  # no spring holds these rows
    rest = {}
    selection = np.allclose(np.abs(Tu).sum(axis=1), 1.0) and np.all((Tu == 0) | (np.abs(Tu) == 1))
    if selection:
        names = robot.joint_names_by_velocity
        k = -np.diag(robot.passive_torque_derivatives()[0])
        gravity = dynamics.static_force(q) - k * (pin.difference(robot.model, robot.neutral(), q))
        for row in range(p):
            i = int(np.flatnonzero(Tu[row])[0])
            if k[i] > 0:
                joint = robot.model.joints[robot.model.getJointId(names[i])]
                if joint.nq == 1:
                    rest[names[i]] = float(q[joint.idx_q] + gravity[i] / k[i])
    return sag, rest
