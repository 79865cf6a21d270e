"""The high-level entry point: a robot, a path, a controller, a closed-loop result.

>>> from predictive_control import track, HalfCircle
>>> result = track("planar_3dof", HalfCircle(), duration_s=7.0)   # doctest: +SKIP
>>> result.rms_error(), result.status                              # doctest: +SKIP

:func:`track` is what ``predictive-control track`` runs: it loads the robot, attaches the
path and the start, refuses a path the robot cannot follow before the run
(:mod:`~predictive_control.task.feasibility`), loads the compiled kernels, simulates the
closed loop and marks a finished run whose error exceeds the tolerance ``poor``. The
default controller is the multi-segment one (``method="vpc-multisegment"``); the paper's
is ``method="vpc-paper"`` (:mod:`~predictive_control.experiments.registry`).
"""

from __future__ import annotations

import math
import os
import warnings
from collections.abc import Callable, Iterable, Mapping, Sequence
from dataclasses import dataclass, replace

import numpy as np

from ..control.multisegment import MAX_SEGMENT_GROWTH, MultiSegmentController
from ..errors import FastModeError, SettingsError, SettingsNote
from ..model.model_error import ModelScale, as_scale, load_plant_robot
from ..model.passive_joints import PassiveJoint
from ..model.passive_modes import fastest_passive_mode
from ..model.robot import Robot
from ..sim.memory import check_result_memory
from ..sim.result import SimulationResult
from ..sim.simulator import SimulationSettings
from ..task.feasibility import START_TOLERANCE_M, check_path_feasible, error_tolerance
from ..task.trajectory import Trajectory
from . import registry
from .registry import DEFAULT_METHOD
from .scenario import TrackingProblem
from .warmup import load_kernels

ARM_MODE_SHARE = 0.5
"""A fast mode is blamed on the arm itself (its springs and dampers) when the passive
joints' own fastest mode with the motors held is at least this fraction of the plan's."""
MAX_ADAPTED_SEGMENTS = 64
"""Most segments :func:`prepare_track` raises a section to by itself: an arm that needs
more has modes so fast (a hobby arm's 1e-5 kg m^2 links under the default torque weight)
that the run would be far from real time and its cost weights are off its scale; it gets
the error with the alternatives instead."""


@dataclass(frozen=True, eq=False)
class PreparedRun:
    """A tracking run checked and ready (:func:`prepare_track`): nothing left to fail
    before the closed loop starts.

    Attributes:
        problem: Robot, path, start.
        controller: The controller (kernels loaded).
        settings: Plant step, duration and bounds.
        tolerance_m: Max |E_r| of an ``ok`` run [m].
        plant_options: The plant keywords of :func:`~predictive_control.sim.simulator.simulate`.
        feasibility_checked: Whether the path was checked before the run.
    """

    problem: TrackingProblem
    controller: object
    settings: SimulationSettings
    tolerance_m: float
    plant_options: dict
    feasibility_checked: bool

    def run(self, progress: Callable[[float], None] | None = None) -> SimulationResult:
        """Simulate the closed loop; an ``ok`` run beyond the tolerance becomes ``poor``."""
        meta = {"path_reachable": True} if self.feasibility_checked else None
        result = self.problem.simulate(
            self.controller, self.settings, progress=progress, meta=meta, **self.plant_options
        )
        result.apply_error_tolerance(self.tolerance_m)
        return result


def prepare_track(
    robot: str | os.PathLike[str] | Robot,
    trajectory: Trajectory,
    *,
    method: str = DEFAULT_METHOD,
    settings=None,
    duration_s: float | None = None,
    dt_s: float = 1e-3,
    q0: np.ndarray | Sequence[float] | None = None,
    v0: np.ndarray | Sequence[float] | None = None,
    passive: Iterable[PassiveJoint] = (),
    tcp_frame: str | None = None,
    locked_joints: Mapping[str, float] | None = None,
    gravity: Sequence[float] | None = None,
    fixed_base: bool = False,
    balance_springs: bool = False,
    start_tolerance_m: float | None = START_TOLERANCE_M,
    max_error_m: float | None = None,
    plant: str = "pinocchio",
    plant_robot: str | os.PathLike[str] | Robot | None = None,
    plant_scale: ModelScale | Mapping[str, float] | Iterable[str] | None = None,
    noise_q: float = 0.0,
    noise_v: float = 0.0,
    seed: int = 0,
    adapt_segments: bool = True,
) -> PreparedRun:
    """Everything of :func:`track` up to the run: load, check, build, load the kernels
    (see :func:`track` for the arguments).

    Raises:
        ModelError, PathError, SettingsError: With what to fix.
    """
    registry.method(method)  # an unknown method fails before anything loads
    scale = as_scale(plant_scale)
    problem = TrackingProblem.from_source(
        robot, tcp_frame=tcp_frame, passive=passive, locked_joints=locked_joints,
        gravity=gravity, fixed_base=fixed_base,
    )  # fmt: skip
    if plant_robot is not None and not isinstance(plant_robot, Robot):
        plant_robot = load_plant_robot(os.fspath(plant_robot), problem.robot, passive=passive)
    problem = problem.with_trajectory(
        trajectory,
        q0=None if q0 is None else np.asarray(q0, dtype=float),
        v0=None if v0 is None else _velocity(v0, problem.robot.nv),
        balance_springs=balance_springs,
    )
    if start_tolerance_m is not None:
        check_path_feasible(
            problem.dynamics, trajectory, problem.q0, start_tolerance_m, q0_given=q0 is not None
        )
    duration = duration_s if duration_s is not None else problem.default_duration_s()
    if not (math.isfinite(duration) and duration > 0):
        raise SettingsError("duration_s", duration, "must be positive")
    sim = SimulationSettings(duration_s=duration, dt_s=dt_s)
    model = problem.robot.model
    check_result_memory(duration, dt_s, model.nq, model.nv, problem.robot.n_actuators,
                        len(trajectory.axes))  # fmt: skip
    controller = registry.make_controller(method, problem, settings, dt_s)
    if isinstance(controller, MultiSegmentController):
        controller = segments_for_fast_modes(controller, problem, method, dt_s, adapt_segments)
    load_kernels()  # before the run: not counted in its first solve time
    options = dict(plant=plant, plant_robot=plant_robot, plant_scale=scale, noise_q=noise_q,
                   noise_v=noise_v, seed=seed)  # fmt: skip
    return PreparedRun(problem, controller, sim, error_tolerance(trajectory, max_error_m),
                       options, start_tolerance_m is not None)  # fmt: skip


def track(
    robot: str | os.PathLike[str] | Robot,
    trajectory: Trajectory,
    *,
    progress: Callable[[float], None] | None = None,
    **options,
) -> SimulationResult:
    """Track ``trajectory`` with the TCP of ``robot`` and return the closed-loop result.

    Args:
        robot: Robot file (URDF, MJCF), robot name, or a loaded :class:`Robot` (then the
            loading options below must not be given).
        trajectory: Reference path r_d(t).
        progress: Callback with the simulated time.
        method: "vpc-multisegment" (default) or "vpc-paper".
        settings: The method's settings (its defaults when None; another method's
            settings type is an error).
        duration_s: Simulated time [s]; default the path's duration + 2 s.
        dt_s: RK4 step [s].
        q0: Initial configuration; default the TCP on the path's start, at rest in static
            equilibrium.
        v0: Initial velocity [rad/s]; default at rest.
        passive, tcp_frame, locked_joints, gravity, fixed_base: Loading options of
            :func:`~predictive_control.model.robot.load_robot`.
        balance_springs: Set the passive joints' rest positions so that q0 is in static
            equilibrium.
        start_tolerance_m: Largest distance of the path's start from the TCP at q0 [m]
            (None: the path is not checked). The path is checked before the run.
        max_error_m: A finished run whose max |E_r| exceeds this [m] is ``poor``
            (default 5 % of the path's extent, at least 1 mm).
        plant: Plant engine, "pinocchio" (RK4) or "mujoco" (``[mujoco]`` extra).
        plant_robot: Another robot (file or loaded) with the same joints as the plant;
            a file is loaded with the same passive joints.
        plant_scale: Model error of the plant: a :class:`ModelScale`, a mapping such as
            ``{"stiffness": 0.8, "mass:tip": 1.2}`` or items ``["damping=1.5"]``.
        noise_q: Standard deviation of the measured joint positions [rad].
        noise_v: Standard deviation of the measured joint velocities [rad/s].
        seed: Seed of the measurement noise.
        adapt_segments: Raise the multi-segment controller's number of segments when the
            arm's fastest mode at the start needs shorter ones (h rho <=
            :data:`~predictive_control.control.multisegment.MAX_SEGMENT_GROWTH`; a
            :class:`~predictive_control.errors.SettingsNote` says so); False: a
            SettingsError naming the segments needed instead.

    Raises:
        ModelError, PathError, SettingsError: Before the run, with what to fix.
    """
    return prepare_track(robot, trajectory, **options).run(progress)


def segments_for_fast_modes(
    controller: MultiSegmentController, problem: TrackingProblem, method: str, dt_s: float,
    adapt: bool,
) -> MultiSegmentController:  # fmt: skip
    """The controller, with more segments when the first section's fastest mode would grow
    beyond e^MAX_SEGMENT_GROWTH over one segment (``adapt``, up to
    :data:`MAX_ADAPTED_SEGMENTS`; a :class:`SettingsNote` says so), or a SettingsError
    naming the segments needed (``adapt=False``, or more than that)."""
    settings = controller.settings
    needed, rho = controller.segments_needed(problem.q0, problem.v0)
    if needed <= settings.segments:
        return controller
    h = settings.segment_s
    own = fastest_passive_mode(problem.robot, problem.q0)
    growth = (
        f"would grow by e^{h * rho:.0f} over a segment of {1e3 * h:.3g} ms, beyond what the "
        f"junction system resolves in double precision (e^{MAX_SEGMENT_GROWTH:g})"
    )
    if own.rate >= ARM_MODE_SHARE * rho:
        why = (
            f"{problem.robot.name} has a fast mode of its own: {own.describe()} moves at "
            f"{own.rate:.0f} 1/s with the motors held, and the plan's fastest mode "
            f"({rho:.0f} 1/s at the start) {growth}"
        )
        fixes = (
            "the cost weights do not change this mode: a shorter --horizon, or a model "
            "with less damping on that joint or more inertia on its link"
        )
    else:
        why = (
            f"the plan's fastest optimal mode for {problem.robot.name} ({rho:.0f} 1/s at "
            f"the start; the arm's own fastest is {own.rate:.0f} 1/s) {growth}"
        )
        fixes = (
            "a shorter --horizon, a larger --w-tau or a smaller --velocity-weight (light "
            "links under a cheap torque make the fast modes)"
        )
    if adapt and needed <= MAX_ADAPTED_SEGMENTS:
        warnings.warn(
            f"{why}; running with {needed} segments instead of {settings.segments} (or: {fixes})",
            SettingsNote,
            stacklevel=3,
        )
        return registry.make_controller(method, problem, replace(settings, segments=needed), dt_s)
    if adapt:
        raise FastModeError(
            f"{why}; it needs {needed} segments, more than the {MAX_ADAPTED_SEGMENTS} "
            f"track raises them to by itself (--segments {needed} to run it anyway, or {fixes})",
            needed,
        )
    raise FastModeError(
        f"segments={settings.segments} are too few: {why}; use {needed} segments or more "
        f"(--segments {needed}), or {fixes}",
        needed,
    )


def _velocity(v0, nv: int) -> np.ndarray:
    v = np.asarray(v0, dtype=float)
    if v.shape != (nv,) or not np.all(np.isfinite(v)):
        raise SettingsError("v0", list(np.ravel(v0)), f"needs {nv} finite values [rad/s]")
    return v


__all__ = ["PreparedRun", "TrackingProblem", "prepare_track", "track"]
