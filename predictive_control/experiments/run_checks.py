"""What cannot work, found before a run starts: the start against the joint limits and
the motors' torque limits, the task against the motors.

* **Joint limits**: a start configuration or velocity outside the robot's limits
  (:class:`~predictive_control.model.joint_limits.JointLimits`) is refused, naming the
  joint, its value and its range. When the start was computed from the path (the TCP on
  its first point), the path cannot be followed within the limits at all: an
  :class:`~predictive_control.errors.InfeasiblePathError`.
* **Holding torque**: where gravity or the springs load a motor beyond its torque limit
  at the start, the arm falls from the first instant: refused with the joint, the torque
  needed and the limit.
* **The task against the motors**: more task outputs than motors, or outputs the motors
  cannot move at the start (the rank of the output Jacobian's actuated columns: a TCP on
  a passive joint's axis moves only through the springs), is a
  :class:`~predictive_control.errors.TaskWarning` naming the outputs; a task none of
  whose outputs the motors move is refused.
"""

from __future__ import annotations

import warnings

import numpy as np
import pinocchio as pin
from scipy.optimize import linprog

from ..errors import InfeasiblePathError, StartError, TaskWarning
from ..model.dynamics import PartitionedDynamics
from ..task.tracking_task import TrackingTask
from ..task.trajectory import Trajectory

AXIS_NAMES = "xyz"
RANK_TOL = 1e-6
"""A singular value of the actuated output Jacobian counts as zero below this fraction of
the largest column norm of the whole Jacobian (roundoff of a Pinocchio Jacobian ~1e-15,
with a wide margin for near-singular starts that are still a warning)."""
HOLDING_TOL = 1e-9
"""Relative excess of the holding torque over a limit that counts (its rounding)."""


def check_start_limits(
    dynamics: PartitionedDynamics, q0: np.ndarray, v0: np.ndarray, q0_given: bool
) -> None:
    """Refuse a start outside the robot's joint limits.

    Raises:
        StartError: q0 or v0 was given and is outside (joint, value, range).
        InfeasiblePathError: q0 was computed from the path and is outside.
    """
    limits = dynamics.robot.joint_limits
    if limits is None or not limits.any:
        return
    outside = limits.outside(q0, v0)
    if not outside:
        return
    lines = "; ".join(outside)
    fix = "--joint-limit JOINT=LO:HI to change a range, --ignore-joint-limits to run anyway"
    if q0_given:
        raise StartError("q0", f"the start is outside the joint limits: {lines} ({fix})")
    raise InfeasiblePathError(
        f"the path's start needs a joint outside its limits: {lines}",
        hint=f"move the path, give --q0 inside the limits, or {fix}",
    )


def check_holding_torque(dynamics: PartitionedDynamics, q0: np.ndarray, limits) -> None:
    """Refuse a start where the static torque that holds the arm exceeds a motor's limit.

    Args:
        dynamics: The robot's dynamics.
        q0: Start configuration (nq,).
        limits: The controller's :class:`~predictive_control.control.torque_limits.TorqueLimits`
            (or None).

    Raises:
        StartError: Naming each such motor, the torque needed and its limit.
    """
    if limits is None or not limits.any or not dynamics.static_force_varies:
        return
    need = dynamics.static_torque(q0)
    over = np.abs(need) > limits.upper * (1 + HOLDING_TOL)
    if not over.any():
        return
    gears = np.array(limits.gears) if limits.gears else np.ones(need.size)
    items = [
        f"{limits.joints[i] or f'motor {i}'} needs {abs(need[i]) * gears[i]:.3g} N m, limit "
        f"{limits.joint_torque[i]:.3g} N m"
        for i in np.flatnonzero(over)
    ]
    raise StartError(
        "torque_limits",
        "the motors cannot hold the arm at its start against gravity and the springs: "
        f"{'; '.join(items)} (raise the limit with --torque-limit JOINT=N, or start where "
        "the load is smaller)",
    )


def check_task_outputs(dynamics: PartitionedDynamics, task: TrackingTask, q0: np.ndarray) -> None:
    """Warn about task outputs the motors cannot follow independently; refuse a task the
    motors cannot move at all (module docstring).

    Raises:
        StartError: No output moves with the motors at the start.
    """
    robot = dynamics.robot
    axes = [AXIS_NAMES[a] for a in task.axes]
    m = robot.n_actuators
    J = dynamics.tcp_jacobian(q0)[task.axes]
    Ja = J @ robot.H  # the outputs' rates per motor input
    scale = max(float(np.max(np.linalg.norm(J, axis=0))), 1e-300)

    def rank(A: np.ndarray) -> int:
        return int(np.sum(np.linalg.svd(A, compute_uv=False) > RANK_TOL * scale)) if A.size else 0

    movable, by_motors = rank(J), rank(Ja)
    # (Outputs no joint moves, such as z of a planar arm whose path keeps z, are the
    # feasibility check's; a start where the whole Jacobian is singular, the
    # description's warning.)
    frame = robot.tcp_frame
    if by_motors == 0:
        raise StartError(
            "tcp",
            f"the motors cannot move the output frame '{frame}' on {', '.join(axes)} at the "
            "start (its Jacobian's actuated columns are zero: it sits on a passive joint's "
            "axis or the motors' links do not carry it); choose another --tcp or --plane",
        )
    if m < movable:
        warnings.warn(
            f"the task has {movable} independent outputs ({', '.join(axes)}) and {robot.name} "
            f"{m} motor(s): only {m} combination(s) of {', '.join(axes)} can be followed "
            "independently; the others follow through the springs, or not at all",
            TaskWarning,
            stacklevel=3,
        )
    elif by_motors < movable:
        stuck = [a for a, row in zip(axes, Ja) if np.linalg.norm(row) <= RANK_TOL * scale]
        which = f" ({', '.join(stuck)} not at all)" if stuck else ""
        warnings.warn(
            f"at the start the motors move the output frame '{frame}' in {by_motors} of the "
            f"{movable} directions its joints move it{which}: the rest only through the "
            "springs (a frame on a passive joint's axis)",
            TaskWarning,
            stacklevel=3,
        )


SPEED_SAMPLES = 400
"""Steps of the kinematic pass over the path (:func:`check_path_speeds`)."""
SPEED_MARGIN = 1.05
"""The path needs more than this times a joint's speed limit before it is a warning: the
controller's motion is not the kinematic one (the springs deflect, the TCP lags a little)."""
DAMPING_M = 1e-4
"""Damping of the kinematic pass's least squares [m]: the TCP Jacobian's singular values
below it (a stretched arm at the start) do not blow the joint speeds up."""


def required_speed_scale(J: np.ndarray, rate: np.ndarray, vmax: np.ndarray) -> tuple:
    """The smallest s with some q' such that J q' = rate and |q'_i| <= s vmax_i.

    Solved as a linear program (HiGHS) in (q', s). Joints without a limit (inf) are free.

    Args:
        J: Output Jacobian [m/rad], shape (l, f).
        rate: The outputs' rates r_d' [m/s], shape (l,).
        vmax: Speed limits [rad/s], inf where none, shape (f,).

    Returns:
        (s, q'): s = inf where no q' gives the rate; the q' of the optimum [rad/s].
    """
    f = J.shape[1]
    limited = np.isfinite(vmax)
    cost = np.zeros(f + 1)
    cost[-1] = 1.0
    rows = np.zeros((2 * int(limited.sum()), f + 1))
    for r, i in enumerate(np.flatnonzero(limited)):
        rows[2 * r, i], rows[2 * r, -1] = 1.0, -vmax[i]
        rows[2 * r + 1, i], rows[2 * r + 1, -1] = -1.0, -vmax[i]
    equal = np.hstack([J, np.zeros((J.shape[0], 1))])
    bounds = [(None, None)] * f + [(0.0, None)]
    out = linprog(cost, A_ub=rows, b_ub=np.zeros(len(rows)), A_eq=equal, b_eq=rate,
                  bounds=bounds, method="highs")  # fmt: skip
    if out.status != 0:
        return np.inf, np.full(f, np.nan)
    return float(out.x[-1]), out.x[:f]


def check_path_speeds(
    dynamics: PartitionedDynamics,
    trajectory: Trajectory,
    q0: np.ndarray,
    samples: int = SPEED_SAMPLES,
) -> float:
    """Warn when the path needs joint speeds beyond the robot's limits (module docstring).

    The pass integrates q' = J^T (J J^T + lambda^2 I)^-1 (r_d' + (r_d - r(q)) / dt) over
    ``samples`` steps of [0, T] from q0 (every joint free, the passive ones too). At each
    step whose least-squares speeds exceed a limit, :func:`required_speed_scale` gives the
    least factor s over every spread of the speeds at that configuration.

    Returns:
        The largest s over the path (0 without speed limits). Issues a
        :class:`~predictive_control.errors.TaskWarning` when it exceeds SPEED_MARGIN.
    """
    limits = dynamics.robot.joint_limits
    duration = float(trajectory.duration_s)
    if limits is None or not np.any(np.isfinite(limits.velocity)) or not duration > 0:
        return 0.0
    model = dynamics.model
    axes = list(trajectory.axes)
    vmax = np.asarray(limits.velocity, dtype=float)
    times = np.linspace(0.0, duration, samples + 1)
    points, rates, _ = trajectory.evaluate(times)
    dt = duration / samples
    q = np.array(q0, dtype=float)
    worst, worst_t, worst_v = 0.0, 0.0, np.zeros(model.nv)
    for k in range(samples):
        J = dynamics.tcp_jacobian(q)[axes]
        miss = points[k] - dynamics.tcp_position(q)[axes]
        target = rates[k] + miss / dt
        v = J.T @ np.linalg.solve(J @ J.T + DAMPING_M**2 * np.eye(len(axes)), target)
        if np.any(np.abs(v) > vmax):
            s, spread = required_speed_scale(J, rates[k], vmax)
            if s > worst:
                worst, worst_t, worst_v = s, float(times[k]), spread
        q = pin.integrate(model, q, v * dt)
    if worst > SPEED_MARGIN:
        bind = np.flatnonzero(np.abs(worst_v) >= (1.0 - 1e-6) * worst * vmax)
        joints = ", ".join(
            f"{limits.names[i]} {abs(worst_v[i]):.3g} rad/s (limit {vmax[i]:.3g})" for i in bind
        )
        need = "no joint speeds give it" if not np.isfinite(worst) else f"{worst:.2f}x the limits"
        slower = (
            f" a slower path (a duration of at least {worst * SPEED_MARGIN * duration:.3g} s,"
            f" now {duration:.3g} s: --path-duration),"
            if np.isfinite(worst)
            else ""
        )
        warnings.warn(
            f"following the path from the start needs joint speeds beyond the limits: at "
            f"t = {worst_t:.3f} s, spread over the joints as well as it can be, the path needs "
            f"{need} ({joints}); the TCP will lag or the run diverge: try{slower} another "
            "start (--q0), or --ignore-joint-limits",
            TaskWarning,
            stacklevel=3,
        )
    return worst


__all__ = [
    "check_holding_torque",
    "check_path_speeds",
    "check_start_limits",
    "check_task_outputs",
    "required_speed_scale",
]
