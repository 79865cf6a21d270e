"""The high-level entry point: a robot, a path, a controller, a closed-loop result.

>>> from predictive_control import track, HalfCircle
>>> result = track("planar_3dof", HalfCircle(), run=RunOptions(duration_s=7.0))  # doctest: +SKIP
>>> result.rms_error(), result.status                              # doctest: +SKIP

:func:`track` is what ``predictive-control track`` runs: it loads the robot, attaches the
path and the start, refuses a path the robot cannot follow before the run
(:mod:`~predictive_control.task.feasibility`), loads the compiled kernels, simulates the
closed loop and marks a finished run whose error exceeds the tolerance ``poor``. The
default controller is the multi-segment one (``method="vpc-multisegment"``); the paper's
is ``method="vpc-paper"`` (:mod:`~predictive_control.experiments.registry`), or the method
of the settings given. The options come in groups (:mod:`.options`).
"""

from __future__ import annotations

import os
import warnings
from collections.abc import Callable
from dataclasses import dataclass, replace

import numpy as np

from ..control.multisegment import MultiSegmentController
from ..control.multisegment_settings import MAX_SEGMENT_GROWTH
from ..errors import FastModeError, SettingsError, SettingsNote
from ..model.model_error import load_plant_robot
from ..model.passive_modes import fastest_passive_mode
from ..model.robot import Robot
from ..sim.memory import check_result_memory
from ..sim.noise import MeasurementNoise
from ..sim.plants import PlantSpec
from ..sim.result import SimulationResult
from ..sim.simulator import SimulationSettings
from ..task.feasibility import check_path_feasible, error_tolerance
from ..task.trajectory import Trajectory
from . import registry
from .options import Groups, RobotSource, RunOptions, Start, groups_from_keywords
from .run_checks import (
    check_holding_torque,
    check_path_speeds,
    check_start_limits,
    check_task_outputs,
)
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
        """Simulate the closed loop; an ``ok`` run beyond the tolerance becomes ``poor``,
        a run that left a joint limit ``limit`` (:mod:`~predictive_control.model.joint_limits`)."""
        meta = {"path_reachable": True} if self.feasibility_checked else None
        result = self.problem.simulate(
            self.controller, self.settings, progress=progress, meta=meta, **self.plant_options
        )
        result.apply_error_tolerance(self.tolerance_m)
        joints = (
            self.controller.joint_active
            if isinstance(self.controller, MultiSegmentController)
            else None
        )
        if joints is not None and joints.bound:
            bound = sorted(f"{joint} {kind}" for joint, kind in joints.bound)
            result.meta["joint_limits_bound"] = bound
            if result.status == "poor":
                result.message += f"; the plans were held by the joint limits ({', '.join(bound)})"
        return result


PREPARE_KEYWORDS = ("method", "settings", "start", "run", "plant", "noise")
"""The keywords of :func:`prepare_track` (and, with ``progress``, of :func:`track`)."""


def prepare_track(
    robot: str | os.PathLike[str] | RobotSource | Robot,
    trajectory: Trajectory,
    *,
    method: str | None = None,
    settings=None,
    start: Start | None = None,
    run: RunOptions | None = None,
    plant: PlantSpec | str | None = None,
    noise: MeasurementNoise | None = None,
    loaded: Robot | None = None,
    **legacy,
) -> PreparedRun:
    """Everything of :func:`track` up to the run: load, check, build, load the kernels
    (see :func:`track` for the arguments).

    Args:
        loaded: The robot already loaded from the RobotSource ``robot`` (a front end that
            looked at it before, e.g. to place the path), so it is not loaded again.

    Raises:
        ModelError, PathError, SettingsError: With what to fix. TypeError: An unknown
            keyword (naming the known ones).
    """
    groups = groups_from_keywords("prepare_track", legacy, (*PREPARE_KEYWORDS, "loaded"),
                                  start, run, plant, noise)  # fmt: skip
    return _prepare(robot, trajectory, method, settings, groups, loaded)


def _prepare(
    robot, trajectory: Trajectory, method: str | None, settings, groups: Groups,
    loaded: Robot | None = None,
) -> PreparedRun:  # fmt: skip
    method = registry.method_for(method, settings)  # unknown or mismatched: fails first
    start, run = groups.start, groups.run
    if isinstance(robot, Robot):
        if groups.loading:
            raise SettingsError(
                "robot",
                f"a loaded Robot ({robot.name})",
                f"{' and '.join(groups.loading)} cannot be applied to a loaded robot: pass "
                "them to load_robot(), or give the robot's file or name instead",
            )
        source, loaded = None, robot
    else:
        source = groups.source(robot)
        loaded = source.load() if loaded is None else loaded
    problem = TrackingProblem.from_source(loaded)
    plant_robot = groups.plant_robot
    if plant_robot is None and groups.plant.robot_file is not None:
        options = {} if source is None else dict(
            passive=source.passive, locked_joints=dict(source.locked_joints) or None,
            gravity=source.gravity, fixed_base=source.fixed_base,
        )  # fmt: skip
        plant_robot = load_plant_robot(groups.plant.robot_file, problem.robot, **options)
    problem = problem.with_trajectory(
        trajectory,
        q0=None if start.q0 is None else np.asarray(start.q0, dtype=float),
        v0=None if start.v0 is None else _velocity(start.v0, problem.robot.nv),
        balance_springs=start.balance_springs,
    )
    check_start_limits(problem.dynamics, problem.q0, problem.v0, start.q0 is not None)
    check_task_outputs(problem.dynamics, problem.task, problem.q0)
    check_path_speeds(problem.dynamics, trajectory, problem.q0)
    if start.tolerance_m is not None:
        check_path_feasible(problem.dynamics, trajectory, problem.q0, start.tolerance_m,
                            q0_given=start.q0 is not None)  # fmt: skip
    duration = run.duration_s if run.duration_s is not None else problem.default_duration_s()
    sim = SimulationSettings(duration_s=duration, dt_s=run.dt_s)
    model = problem.robot.model
    check_result_memory(duration, run.dt_s, model.nq, model.nv, problem.robot.n_actuators,
                        len(trajectory.axes))  # fmt: skip
    controller = registry.make_controller(method, problem, settings, run.dt_s)
    if isinstance(controller, MultiSegmentController):
        controller = segments_for_fast_modes(controller, problem, method, run.dt_s,
                                             run.adapt_segments)  # fmt: skip
    check_holding_torque(problem.dynamics, problem.q0, controller.limits)
    load_kernels()  # before the run: not counted in its first solve time
    noise = groups.noise
    options = dict(plant=groups.plant.engine, plant_robot=plant_robot,
                   plant_scale=groups.plant.scale, noise_q=noise.q_std_rad,
                   noise_v=noise.v_std_rad_s, seed=noise.seed)  # fmt: skip
    return PreparedRun(problem, controller, sim, error_tolerance(trajectory, run.max_error_m),
                       options, start.tolerance_m is not None)  # fmt: skip


def track(
    robot: str | os.PathLike[str] | RobotSource | Robot,
    trajectory: Trajectory,
    *,
    method: str | None = None,
    settings=None,
    start: Start | None = None,
    run: RunOptions | None = None,
    plant: PlantSpec | str | None = None,
    noise: MeasurementNoise | None = None,
    progress: Callable[[float], None] | None = None,
    **legacy,
) -> SimulationResult:
    """Track ``trajectory`` with the TCP of ``robot`` and return the closed-loop result.

    Args:
        robot: A robot file (URDF, MJCF) or name, a :class:`RobotSource` (the file or
            name with its loading options: passive joints, TCP frame, locked joints,
            gravity, fixed base), or a loaded :class:`Robot`.
        trajectory: Reference path r_d(t).
        method: "vpc-multisegment" or "vpc-paper" (:mod:`registry
            <predictive_control.experiments.registry>`); default the method of
            ``settings``' type, else "vpc-multisegment".
        settings: The method's settings (``MultiSegmentSettings``, ``PredictiveSettings``;
            its defaults when None; another method's settings type is an error).
        start: The initial state (:class:`Start`: q0, v0, balanced springs, the start
            tolerance); default the TCP on the path's start, at rest in static
            equilibrium, the path checked before the run.
        run: Duration, plant step, the error tolerance of an ``ok`` run and the segments'
            adaptation (:class:`RunOptions`).
        plant: The plant (:class:`~predictive_control.sim.plants.PlantSpec`: engine
            "pinocchio" or "mujoco", another robot file, a model error), or an engine name.
        noise: Measurement noise on the state the controller sees
            (:class:`~predictive_control.sim.noise.MeasurementNoise`).
        progress: Callback with the simulated time [s].
        **legacy: The previous API's flat keywords (``q0=``, ``duration_s=``,
            ``plant_scale=``, ...): deprecated, read into the groups with a warning.

    Raises:
        ModelError, PathError, SettingsError: Before the run, with what to fix.
        TypeError: An unknown keyword, naming ``track``'s keywords.
    """
    groups = groups_from_keywords("track", legacy, (*PREPARE_KEYWORDS, "progress"), start,
                                  run, plant, noise)  # fmt: skip
    return _prepare(robot, trajectory, method, settings, groups).run(progress)


def segments_for_fast_modes(
    controller: MultiSegmentController, problem: TrackingProblem, method: str, dt_s: float,
    adapt: bool,
) -> MultiSegmentController:  # fmt: skip
    """The controller, with more segments when the first section's fastest mode would grow
    beyond e^MAX_SEGMENT_GROWTH over one segment (``adapt``, up to
    :data:`MAX_ADAPTED_SEGMENTS`), or with the dichotomy section solver beyond that (a
    :class:`SettingsNote` says which), or a FastModeError naming the segments needed
    (``adapt=False``)."""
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
        warnings.warn(
            f"{why}; it would need {needed} segments, more than the {MAX_ADAPTED_SEGMENTS} "
            f"track raises them to by itself: running with the dichotomy section solver "
            f"instead (--segment-solver dichotomy: no growth limit, ~8x the solve time of "
            f"the compiled one; or: {fixes})",
            SettingsNote,
            stacklevel=3,
        )
        settings = replace(settings, segment_solver="dichotomy")
        return registry.make_controller(method, problem, settings, dt_s)
    raise FastModeError(
        f"segments={settings.segments} are too few: {why}; use {needed} segments or more "
        f"(--segments {needed}), --segment-solver dichotomy, or {fixes}",
        needed,
    )


def _velocity(v0, nv: int) -> np.ndarray:
    v = np.asarray(v0, dtype=float)
    if v.shape != (nv,) or not np.all(np.isfinite(v)):
        raise SettingsError("v0", list(np.ravel(v0)), f"needs {nv} finite values [rad/s]")
    return v


__all__ = ["PreparedRun", "TrackingProblem", "prepare_track", "track"]
