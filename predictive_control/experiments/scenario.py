"""A tracking problem (scenario): a robot, a reference path, a start and a duration.

:class:`TrackingProblem` is what every experiment builds and runs: ``track()``, the
benchmark arms (:func:`~predictive_control.experiments.benchmark_arms.load_benchmark`),
the real-arm suite and sweeps. :class:`Scenario` describes one by value (robot by name or
file, path, start), so that a sweep can ship it to worker processes and vary any part.
"""

from __future__ import annotations

import os
from collections.abc import Callable
from dataclasses import dataclass, field, replace
from typing import Any

import numpy as np

from ..errors import PathError, SettingsTypeError
from ..model.dynamics import PartitionedDynamics
from ..model.initial_state import (
    equilibrium_configuration_at,
    path_reachable,
    relaxed_configuration_at,
    static_sag,
)
from ..model.robot import Robot
from ..sim.result import SimulationResult
from ..sim.simulator import SimulationSettings, simulate
from ..task.tracking_task import TrackingTask
from ..task.trajectory import PLANES, Trajectory
from .options import RobotSource, RunOptions, Start
from .registry import settings_dict

SINGULAR_START_M = 1e-3
"""Smallest/largest singular value of the TCP Jacobian below which a start is singular."""
SAG_WARNING_RAD = 0.01
"""A start whose unactuated joints would sag more than this at rest gets a warning."""
PLANAR_TOL = 1e-9
"""A TCP Jacobian row below this norm means the TCP cannot move along that axis."""


@dataclass(frozen=True, eq=False)
class TrackingProblem:
    """A robot, its dynamics, a reference path and an initial state.

    Attributes:
        robot: The robot.
        dynamics: Its partitioned dynamics.
        trajectory: Reference r_d(t), or None before :meth:`with_trajectory`.
        q0: Initial configuration [rad].
        v0: Initial velocity [rad/s].
        start_note: How q0 was chosen.
        start_warnings: What the start's checks found wrong with q0 (springs that cannot
            hold it, a singular TCP Jacobian), each with its fix; the likely cause when a
            run from there diverges (:func:`~.registry.suggest_fix`).
        duration_s: Simulated time [s]; None: the path's duration + 2 s.
        arm: The benchmark arm ("3dof", "4dof") this problem is, or None.
    """

    robot: Robot
    dynamics: PartitionedDynamics
    trajectory: Trajectory | None = None
    q0: np.ndarray | None = None
    v0: np.ndarray | None = None
    start_note: str = ""
    start_warnings: tuple[str, ...] = ()
    duration_s: float | None = None
    arm: str | None = None

    @classmethod
    def from_source(cls, source: str | os.PathLike[str] | RobotSource | Robot) -> TrackingProblem:
        """The problem of a robot: a file or name (loaded as it is), a
        :class:`~predictive_control.experiments.options.RobotSource` (with its loading
        options) or a loaded :class:`Robot`."""
        if isinstance(source, Robot):
            robot = source
        elif isinstance(source, RobotSource):
            robot = source.load()
        else:
            robot = RobotSource(os.fspath(source)).load()
        return cls(robot, PartitionedDynamics(robot))

    def tcp_position(self, q: np.ndarray | None = None) -> np.ndarray:
        """TCP position [m] at q (default the neutral configuration)."""
        return self.dynamics.tcp_position(self.robot.neutral() if q is None else q)

    def is_planar(self, plane: str = "xy") -> bool:
        """True when the TCP cannot leave ``plane`` (zero Jacobian row of its normal)."""
        normal = ({0, 1, 2} - set(PLANES[plane])).pop()
        J = self.dynamics.tcp_jacobian(self.robot.neutral())
        return bool(np.linalg.norm(J[normal]) < PLANAR_TOL)

    def with_trajectory(
        self,
        trajectory: Trajectory,
        q0: np.ndarray | None = None,
        v0: np.ndarray | None = None,
        balance_springs: bool = False,
    ) -> TrackingProblem:
        """Attach a path and a start.

        Without q0: the TCP on the path's start, at rest in static equilibrium (springs,
        gravity and the motors' tau_s balanced; :func:`equilibrium_configuration_at`),
        else the relaxed configuration, else the neutral one. With a q0 the springs
        cannot hold (a sag over :data:`SAG_WARNING_RAD`), the note warns with the sag and
        the rest positions that would balance it; ``balance_springs`` applies them.
        """
        model = self.robot.model
        problem = self
        warnings: list[str] = []
        if q0 is not None:
            q0 = self.robot.configuration(q0)
            note = "given initial configuration"
            sag, rest = static_sag(self.dynamics, q0)
            if balance_springs and rest:
                robot = self.robot.with_rest_positions(rest, "balancing rest position at q0")
                problem = replace(self, robot=robot, dynamics=PartitionedDynamics(robot))
                note += "; spring rest positions set to balance it: " + ", ".join(
                    f"{n}={x:.4f}" for n, x in rest.items()
                )
            elif sag.size and np.max(np.abs(sag)) > SAG_WARNING_RAD:
                worst = int(np.argmax(np.abs(sag)))
                what = (
                    self.robot.joint_names_by_velocity[self.robot.passive_v[worst]]
                    if rest else f"unactuated coordinate {worst}"
                )  # fmt: skip
                warning = (
                    f"the springs cannot hold this configuration at rest: {what} "
                    f"would sag by about {abs(sag[worst]):.3f} rad (first-order estimate)"
                )
                if rest:
                    warning += (
                        "; rest positions that balance it: "
                        + ", ".join(f"{n}={x:.4f}" for n, x in rest.items())
                        + " (--balance-springs / balance_springs=True applies them)"
                    )
                else:
                    warning += "; start from a configuration the springs hold"
                warnings.append(warning)
                note += "; WARNING: " + warning
        else:
            target, axes = trajectory.position(0.0), list(trajectory.axes)
            relaxed = relaxed_configuration_at(self.dynamics, target, axes)
            q0 = None
            if relaxed is not None:
                q0 = equilibrium_configuration_at(self.dynamics, target, axes, start=relaxed)
            note = "TCP on the path start, at rest in static equilibrium"
            if q0 is None and relaxed is not None:
                q0, note = relaxed, "TCP on the path start, springs relaxed (no equilibrium found)"
            if q0 is None:
                q0, note = self.robot.neutral(), "neutral configuration (path start not reached)"
        if v0 is None:
            v0 = np.zeros(model.nv)
        J = self.dynamics.tcp_jacobian(q0)[list(trajectory.axes)]
        sigma = np.linalg.svd(J, compute_uv=False)
        if sigma.size and sigma[-1] < SINGULAR_START_M * max(sigma[0], 1e-12):
            warning = (
                "the TCP Jacobian is (nearly) singular there (e.g. a stretched "
                "arm) - pass another start configuration (--q0 / q0=)"
            )
            warnings.append(warning)
            note += "; WARNING: " + warning
        return replace(
            self, robot=problem.robot, dynamics=problem.dynamics, trajectory=trajectory,
            q0=q0, v0=v0, start_note=note, start_warnings=tuple(warnings),
        )  # fmt: skip

    def describe(self) -> str:
        """One paragraph on the problem."""
        r = self.robot
        return (
            f"robot {r.name}: f = {r.nv} DoF, m = {r.n_actuators} actuators, "
            f"passive: {r.describe_passive()}; "
            f"motor limits in the file: {r.describe_limits()}; TCP frame '{r.tcp_frame}'; "
            f"path with l = {self.trajectory.dim if self.trajectory else 0} outputs; "
            f"start: {self.start_note}"
        )

    @property
    def task(self) -> TrackingTask:
        """The TCP following the path: what the controllers and the logged error share."""
        if self.trajectory is None:
            raise PathError("no path attached", hint="call with_trajectory(...) first")
        return TrackingTask(self.trajectory)

    def default_duration_s(self) -> float:
        """The problem's simulated time [s]: its own, else the path's duration + 2 s."""
        if self.duration_s is not None:
            return self.duration_s
        return self.task.trajectory.duration_s + 2.0

    def simulate(
        self,
        controller,
        settings: SimulationSettings | None = None,
        progress: Callable[[float], None] | None = None,
        check_reachable: bool = False,
        meta: dict | None = None,
        **plant_options: Any,
    ) -> SimulationResult:
        """Run the closed loop of ``controller`` on this problem.

        Args:
            controller: A controller (e.g. from
                :func:`~predictive_control.experiments.registry.make_controller`).
            settings: Plant step and bounds; default 1 ms over :meth:`default_duration_s`.
            progress: Called with the simulated time.
            check_reachable: Record in the meta whether sampled path points are within
                reach (``path_reachable``, ``unreachable_from_s``).
            meta: More entries for the result's meta.
            plant_options: The plant keywords of
                :func:`~predictive_control.sim.simulator.simulate` (``plant``,
                ``plant_robot``, ``plant_scale``, ``noise_q``, ``noise_v``, ``seed``).
        """
        task = self.task
        if settings is None:
            settings = SimulationSettings(duration_s=self.default_duration_s())
        run_meta = {
            "robot": self.robot.name,
            "robot_source": self.robot.source,
            "method": controller.name,
            "start": self.start_note,
            "passive_joints": self.robot.passive_summary(),
            "motor_limits": self.robot.limits_summary(),
            "tcp_frame": self.robot.tcp_frame,
        }
        if self.arm is not None:
            run_meta["arm"] = self.arm
        st = controller.settings
        if st is not None:
            run_meta.update({"w_r": st.w_r, "w_tau": st.w_tau, "settings": settings_dict(st)})
        if check_reachable:
            ok, t_bad = path_reachable(self.dynamics, task.trajectory)
            run_meta["path_reachable"] = ok
            run_meta["unreachable_from_s"] = t_bad
        run_meta.update(meta or {})
        result = simulate(
            self.dynamics, controller, task, self.q0, self.v0, settings=settings,
            progress=progress, meta=run_meta, **plant_options,
        )  # fmt: skip
        result.apply_joint_limits(self.robot.joint_limits)
        return result


@dataclass(frozen=True)
class Scenario:
    """A tracking problem described by value (picklable; sweeps send it to workers), in
    the option groups of ``track`` (:mod:`~predictive_control.experiments.options`).

    Attributes:
        robot: The robot and how it is loaded (a file or name is read as a plain
            :class:`RobotSource`).
        trajectory: Reference path r_d(t).
        start: The initial state (default: the equilibrium start on the path).
        run: Duration and plant step (default: the path's duration + 2 s at 1 ms).
        name: A label for tables.
    """

    robot: RobotSource
    trajectory: Trajectory
    start: Start = field(default_factory=Start)
    run: RunOptions = field(default_factory=RunOptions)
    name: str = field(default="")

    def __post_init__(self) -> None:
        if not isinstance(self.robot, RobotSource):
            object.__setattr__(self, "robot", RobotSource(self.robot))
        for name, kind in (("start", Start), ("run", RunOptions)):
            if not isinstance(getattr(self, name), kind):
                raise SettingsTypeError(name, getattr(self, name), f"a {kind.__name__}")

    @property
    def label(self) -> str:
        """The name, else the robot's file or name."""
        return self.name or self.robot.robot

    @property
    def duration_s(self) -> float | None:
        """The simulated time [s] (None: the path's duration + 2 s)."""
        return self.run.duration_s

    def build(self, load_visuals: bool = False) -> TrackingProblem:
        """The tracking problem (robot loaded, start found)."""
        robot = self.robot.load(load_visuals=load_visuals)
        problem = TrackingProblem(robot, PartitionedDynamics(robot), duration_s=self.duration_s)
        start = self.start
        return problem.with_trajectory(
            self.trajectory,
            q0=None if start.q0 is None else np.array(start.q0, dtype=float),
            v0=None if start.v0 is None else np.array(start.v0, dtype=float),
            balance_springs=start.balance_springs,
        )
