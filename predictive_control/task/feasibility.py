"""Can the robot follow this path at all? Checks made before a run starts.

A run on a path the robot cannot follow ends with a large error that says nothing about
the controller. :func:`check_path_feasible` refuses such a path with
:class:`~predictive_control.errors.InfeasiblePathError` (exit code 4), saying what is
wrong and where:

* **the path leaves the TCP's plane**: the TCP Jacobian, sampled at random configurations,
  spans fewer than three directions (a planar arm), and the path moves along a direction
  that no joint can move the TCP in;
* **the path leaves the workspace**: a sampled point that no configuration reaches, with
  every joint free (springs may deflect);
* **the path starts away from the TCP**: the start point is farther than
  ``start_tolerance_m`` from the TCP at the initial configuration.

:func:`error_tolerance` gives the largest tracking error a ``track`` run may have and still
count as ``ok`` (default 5 % of the path's extent).
"""

from __future__ import annotations

import math

import numpy as np
import pinocchio as pin

from ..errors import InfeasiblePathError, SettingsError
from ..model.dynamics import PartitionedDynamics
from ..model.initial_state import path_reachable
from .trajectory import Trajectory

START_TOLERANCE_M = 0.01
"""Default largest distance between the path's start and the TCP at q0 [m]."""
MAX_ERROR_FRACTION = 0.05
"""Default tolerance of the max tracking error, as a fraction of the path's extent."""
MIN_ERROR_TOLERANCE_M = 1e-3
"""Floor of the default tolerance, for paths of (nearly) zero extent [m]."""
PLANE_TOL_M = 1e-6
"""A path that moves less than this along a direction the TCP cannot move in is in the
TCP's plane [m]."""
RANK_TOL = 1e-9
"""Relative singular value of the sampled TCP Jacobians below which a direction is fixed."""
KINEMATIC_SAMPLES = 16
"""Random configurations at which the TCP Jacobian is sampled."""
PATH_SAMPLES = 101
"""Points of the path compared against the TCP's fixed directions."""
AXIS_NAMES = "xyz"


def path_points(trajectory: Trajectory, samples: int = PATH_SAMPLES) -> np.ndarray:
    """r_d at ``samples`` times evenly spread over [0, T] [m], shape (samples, l)."""
    times = np.linspace(0.0, trajectory.duration_s, samples)
    return np.array([trajectory.position(float(t)) for t in times])


def path_extent(trajectory: Trajectory) -> float:
    """Diagonal of the path's bounding box [m]."""
    points = path_points(trajectory)
    return float(np.linalg.norm(points.max(axis=0) - points.min(axis=0)))


def error_tolerance(trajectory: Trajectory, max_error_m: float | None = None) -> float:
    """Largest max |E_r| of a run that still counts as ``ok`` [m].

    Args:
        trajectory: The reference path.
        max_error_m: An explicit tolerance [m] (``--max-error``); default 5 % of the path's
            extent, at least 1 mm.

    Raises:
        SettingsError: ``max_error_m`` is not a positive finite number.
    """
    if max_error_m is not None:
        if not (isinstance(max_error_m, (int, float)) and math.isfinite(max_error_m)):
            raise SettingsError("max_error", max_error_m, "must be a positive number in m")
        if max_error_m <= 0:
            raise SettingsError("max_error", max_error_m, "must be a positive number in m")
        return float(max_error_m)
    return max(MAX_ERROR_FRACTION * path_extent(trajectory), MIN_ERROR_TOLERANCE_M)


def fixed_directions(dynamics: PartitionedDynamics, seed: int = 0) -> np.ndarray:
    """World directions along which no joint moves the TCP, shape (3, d), d in 0..3.

    The TCP Jacobian is sampled at the neutral configuration and at random ones; the
    directions orthogonal to the span of all samples are fixed (e.g. z for an arm whose
    joints all turn about z).
    """
    model = dynamics.model
    rng = np.random.default_rng(seed)
    q_ref = dynamics.robot.neutral()
    blocks = [dynamics.tcp_jacobian(q_ref)]
    for _ in range(KINEMATIC_SAMPLES):
        dq = rng.uniform(-np.pi, np.pi, model.nv)
        blocks.append(dynamics.tcp_jacobian(pin.integrate(model, q_ref, dq)))
    U, s, _ = np.linalg.svd(np.hstack(blocks))
    rank = int(np.sum(s > RANK_TOL * max(s[0], 1e-12))) if s.size else 0
    return U[:, rank:]


def check_path_feasible(
    dynamics: PartitionedDynamics,
    trajectory: Trajectory,
    q0: np.ndarray,
    start_tolerance_m: float = START_TOLERANCE_M,
    check_workspace: bool = True,
    q0_given: bool = True,
) -> None:
    """Refuse a path the robot cannot follow from ``q0`` (see the module docstring).

    Args:
        dynamics: The robot's dynamics (kinematics used).
        trajectory: The reference path.
        q0: Initial configuration, shape (nq,).
        start_tolerance_m: Largest distance between the path start and the TCP at q0 [m].
        check_workspace: Also check that sampled points are reachable (a few inverse
            kinematics solves).
        q0_given: Whether the user gave q0 (else it was searched on the path start, and
            the message says that no configuration was found there).

    Raises:
        InfeasiblePathError: What is wrong and where (time, point, axis).
        SettingsError: ``start_tolerance_m`` is not a positive finite number.
    """
    if not (math.isfinite(start_tolerance_m) and start_tolerance_m > 0):
        raise SettingsError("start_tolerance", start_tolerance_m, "must be a positive number in m")
    axes = list(trajectory.axes)
    name = dynamics.robot.name
    tcp0 = dynamics.tcp_position(q0)
    times = np.linspace(0.0, trajectory.duration_s, PATH_SAMPLES)
    points = path_points(trajectory)
    fixed = fixed_directions(dynamics)
    if fixed.shape[1]:
        full = np.repeat(tcp0[None], len(points), axis=0)
        full[:, axes] = points
        offsets = (full - tcp0) @ fixed  # (samples, d)
        worst = np.unravel_index(np.argmax(np.abs(offsets)), offsets.shape)
        if abs(offsets[worst]) > PLANE_TOL_M:
            direction = fixed[:, worst[1]]
            plane = _describe_direction(direction)
            raise InfeasiblePathError(
                f"the TCP of {name} cannot move along {plane} (no joint moves it there), "
                f"but the path does: {1000 * abs(offsets[worst]):.1f} mm off the TCP's "
                f"{'plane' if fixed.shape[1] == 1 else 'reach'} at t = {times[worst[0]]:.2f} s",
                hint=_plane_hint(direction, axes, tcp0),
            )
    start = points[0]
    gap = float(np.linalg.norm(start - tcp0[axes]))
    if gap > start_tolerance_m:
        found = "initial configuration" if q0_given else "closest configuration found"
        hint = (
            "give a --q0 whose TCP is on the path start, move the path, or leave q0 out "
            "so the start configuration is found on the path"
            if q0_given
            else "no configuration puts the TCP on the path start: move the path into the "
            "robot's reach, or give a --q0 whose TCP is on it"
        )
        raise InfeasiblePathError(
            f"the path starts {1000 * gap:.1f} mm from the TCP of {name} at the {found} "
            f"(start {_point(start, axes)}, TCP {_point(tcp0[axes], axes)}; "
            f"tolerance {1000 * start_tolerance_m:g} mm)",
            hint=hint,
        )
    if check_workspace:
        ok, t_bad = path_reachable(dynamics, trajectory)
        if not ok:
            point = trajectory.position(float(t_bad))
            raise InfeasiblePathError(
                f"the path leaves the workspace of {name}: no configuration puts the TCP at "
                f"{_point(point, axes)} (t = {t_bad:.2f} s)",
                hint="bring the path into the robot's reach",
            )


def _describe_direction(direction: np.ndarray) -> str:
    k = int(np.argmax(np.abs(direction)))
    if abs(abs(direction[k]) - 1.0) < 1e-9:
        return f"{AXIS_NAMES[k]}"
    return "(" + ", ".join(f"{c:.3f}" for c in direction) + ")"


def _plane_hint(direction: np.ndarray, axes: list[int], tcp0: np.ndarray) -> str:
    k = int(np.argmax(np.abs(direction)))
    if abs(abs(direction[k]) - 1.0) < 1e-9:
        kept = [AXIS_NAMES[a] for a in axes if a != k]
        if k in axes and len(kept) == 2:
            return (
                f"the TCP stays at {AXIS_NAMES[k]} = {tcp0[k]:.3f} m: give a 2D path "
                f"(columns t,{','.join(kept)})"
            )
        return f"the TCP stays at {AXIS_NAMES[k]} = {tcp0[k]:.3f} m: keep the path there"
    return "give a path in the plane the TCP moves in"


def _point(p: np.ndarray, axes: list[int]) -> str:
    return "(" + ", ".join(f"{AXIS_NAMES[a]} = {v:.3f}" for a, v in zip(axes, p)) + ") m"


__all__ = [
    "START_TOLERANCE_M",
    "check_path_feasible",
    "error_tolerance",
    "fixed_directions",
    "path_extent",
]
