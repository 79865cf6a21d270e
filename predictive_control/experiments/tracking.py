"""The high-level entry point: a robot, a path, a controller, a closed-loop result.

>>> from predictive_control import track, HalfCircle
>>> result = track("planar_3dof", HalfCircle(), duration_s=7.0)   # doctest: +SKIP
>>> result.rms_error(), result.status                              # doctest: +SKIP

The default controller is the multi-segment one (``method="vpc-multisegment"``); the
paper's is ``method="vpc-paper"``.
"""

from __future__ import annotations

import math
import os
from collections.abc import Callable, Iterable, Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from ..control.multisegment import MultiSegmentController, MultiSegmentSettings
from ..control.paper import PredictiveSettings, VariationalPredictiveController
from ..errors import PathError, SettingsError
from ..model.dynamics import PartitionedDynamics
from ..model.initial_state import (
    equilibrium_configuration_at,
    path_reachable,
    relaxed_configuration_at,
    static_sag,
)
from ..model.model_error import ModelScale, as_scale, load_plant_robot
from ..model.passive_joints import PassiveJoint
from ..model.robot import Robot, load_robot
from ..sim.result import SimulationResult
from ..sim.simulator import SimulationSettings, simulate
from ..task.tracking_task import TrackingTask
from ..task.trajectory import PLANES, Trajectory

TRACKING_METHODS = ("vpc-multisegment", "vpc-paper")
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
    """

    robot: Robot
    dynamics: PartitionedDynamics
    trajectory: Trajectory | None = None
    q0: np.ndarray | None = None
    v0: np.ndarray | None = None
    start_note: str = ""

    @classmethod
    def from_source(
        cls,
        source: str | os.PathLike[str] | Robot,
        *,
        tcp_frame: str | None = None,
        passive: Iterable[PassiveJoint] = (),
        locked_joints: Mapping[str, float] | None = None,
        gravity: Sequence[float] | None = None,
    ) -> TrackingProblem:
        """Load the robot (see :func:`~predictive_control.robot.load_robot`)."""
        robot = (
            source
            if isinstance(source, Robot)
            else load_robot(
                source,
                tcp_frame=tcp_frame,
                passive=passive,
                locked_joints=locked_joints,
                gravity=gravity,
            )
        )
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
        if q0 is not None:
            q0 = np.asarray(q0, dtype=float)
            if q0.shape != (model.nq,) or not np.all(np.isfinite(q0)):
                raise SettingsError("q0", q0.tolist(), f"needs {model.nq} finite values")
            note = "given initial configuration"
            sag, rest = static_sag(self.dynamics, q0)
            if balance_springs and rest:
                robot = self.robot.with_rest_positions(rest, "balancing rest position at q0")
                problem = TrackingProblem(robot, PartitionedDynamics(robot))
                note += "; spring rest positions set to balance it: " + ", ".join(
                    f"{n}={x:.4f}" for n, x in rest.items()
                )
            elif sag.size and np.max(np.abs(sag)) > SAG_WARNING_RAD:
                worst = int(np.argmax(np.abs(sag)))
                note += (
                    f"; WARNING: the springs do not hold it at rest (sag ~{sag[worst]:+.3f} "
                    f"rad of {self.robot.joint_names_by_velocity[self.robot.passive_v[worst]]}"
                    f" if the passive rows are the passive joints); rest positions that "
                    f"balance it: "
                    + (", ".join(f"{n}={x:.4f}" for n, x in rest.items()) or "none")
                    + " (--balance-springs / balance_springs=True applies them)"
                )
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
            note += (
                "; WARNING: the TCP Jacobian is (nearly) singular there (e.g. a stretched "
                "arm) - pass another start configuration (--q0 / q0=)"
            )
        return TrackingProblem(problem.robot, problem.dynamics, trajectory, q0, v0, note)

    def describe(self) -> str:
        """One paragraph on the problem."""
        r = self.robot
        return (
            f"robot {r.name}: f = {r.nv} DoF, m = {r.n_actuators} actuators, "
            f"passive: {r.describe_passive()}; TCP frame '{r.tcp_frame}'; "
            f"path with l = {self.trajectory.dim if self.trajectory else 0} outputs; "
            f"start: {self.start_note}"
        )

    def simulate(
        self,
        controller,
        settings: SimulationSettings,
        progress: Callable[[float], None] | None = None,
        check_reachable: bool = True,
        **plant_options: Any,
    ) -> SimulationResult:
        """Run the closed loop; the result's meta says whether the path was reachable.

        ``plant_options`` are the plant keywords of
        :func:`~predictive_control.sim.simulator.simulate` (``plant``, ``plant_robot``,
        ``plant_scale``, ``noise_q``, ``noise_v``, ``seed``).
        """
        if self.trajectory is None:
            raise PathError("no path attached", hint="call with_trajectory(...) first")
        meta = {
            "robot": self.robot.name,
            "robot_source": self.robot.source,
            "method": getattr(controller, "name", type(controller).__name__),
            "start": self.start_note,
            "passive_joints": self.robot.passive_summary(),
        }
        st = getattr(controller, "settings", None)
        if st is not None:
            meta.update({"w_r": st.w_r, "w_tau": st.w_tau, "settings": _settings_dict(st)})
        if check_reachable:
            ok, t_bad = path_reachable(self.dynamics, self.trajectory)
            meta["path_reachable"] = ok
            meta["unreachable_from_s"] = t_bad
        result = simulate(
            self.dynamics,
            controller,
            self.trajectory,
            self.q0,
            self.v0,
            settings=settings,
            progress=progress,
            meta=meta,
            **plant_options,
        )
        return result


def _settings_dict(settings) -> dict:
    return {
        k: (v.describe() if hasattr(v, "describe") else v) for k, v in settings.__dict__.items()
    }


def make_controller(
    method: str,
    problem: TrackingProblem,
    settings: PredictiveSettings | MultiSegmentSettings | None = None,
    plant_step_s: float = 1e-3,
):
    """The controller of a tracking method for a problem."""
    task = TrackingTask(problem.trajectory)
    if method == "vpc-multisegment":
        st = settings if isinstance(settings, MultiSegmentSettings) else MultiSegmentSettings()
        return MultiSegmentController(problem.dynamics, task, st, plant_step_s)
    if method == "vpc-paper":
        st = settings if isinstance(settings, PredictiveSettings) else PredictiveSettings()
        return VariationalPredictiveController(problem.dynamics, task, st, plant_step_s)
    raise SettingsError("method", method, f"use one of {TRACKING_METHODS}")


def suggest_fix(settings) -> str:
    """Which setting to change after a divergence (paper Table 6's stable region)."""
    tips = []
    if getattr(settings, "w_r", 2000) < 700:
        tips.append("raise w_r (the paper's 3DoF arm is stable for 700 <= w_r <= 3600 1/m)")
    if getattr(settings, "horizon_s", 0.4) < 0.32:
        tips.append("lengthen the horizon (0.32-0.45 s on the paper's 3DoF arm)")
    if not tips:
        multi = hasattr(settings, "segments")
        tips.append(
            (
                "try more segments, "
                if multi
                else "try the multi-segment method (--method vpc-multisegment), "
            )
            + "a longer horizon, a smaller application interval, a lower w_r or a slower path"
        )
    return "Suggestion: " + "; ".join(tips) + "."


def track(
    robot: str | os.PathLike[str] | Robot,
    trajectory: Trajectory,
    *,
    method: str = "vpc-multisegment",
    settings: PredictiveSettings | MultiSegmentSettings | None = None,
    duration_s: float | None = None,
    dt_s: float = 1e-3,
    q0: np.ndarray | None = None,
    passive: Iterable[PassiveJoint] = (),
    tcp_frame: str | None = None,
    progress: Callable[[float], None] | None = None,
    plant: str = "pinocchio",
    plant_robot: str | os.PathLike[str] | Robot | None = None,
    plant_scale: ModelScale | Mapping[str, float] | Iterable[str] | None = None,
    noise_q: float = 0.0,
    noise_v: float = 0.0,
    seed: int = 0,
) -> SimulationResult:
    """Track ``trajectory`` with the TCP of ``robot`` and return the closed-loop result.

    Args:
        robot: URDF path, robot name or a loaded :class:`Robot`.
        trajectory: Reference path r_d(t).
        method: "vpc-multisegment" (default) or "vpc-paper".
        settings: Controller settings (defaults of the method when None).
        duration_s: Simulated time [s]; default the path's duration + 2 s.
        dt_s: RK4 step [s].
        q0: Initial configuration; default relaxed springs with the TCP on the start.
        passive: Extra passive joints.
        tcp_frame: TCP frame name.
        progress: Callback with the simulated time.
        plant: Plant engine, "pinocchio" (RK4) or "mujoco" (``[mujoco]`` extra).
        plant_robot: Another robot (file or loaded) with the same joints as the plant;
            a file is loaded with the same ``passive`` and TCP frame.
        plant_scale: Model error of the plant: a :class:`ModelScale`, a mapping such as
            ``{"stiffness": 0.8, "mass:tip": 1.2}`` or items ``["damping=1.5"]``.
        noise_q: Standard deviation of the measured joint positions [rad].
        noise_v: Standard deviation of the measured joint velocities [rad/s].
        seed: Seed of the measurement noise.
    """
    scale = as_scale(plant_scale)
    problem = TrackingProblem.from_source(robot, tcp_frame=tcp_frame, passive=passive)
    if plant_robot is not None and not isinstance(plant_robot, Robot):
        plant_robot = load_plant_robot(os.fspath(plant_robot), problem.robot, passive=passive)
    problem = problem.with_trajectory(trajectory, q0=q0)
    duration = duration_s if duration_s is not None else trajectory.duration_s + 2.0
    if not (math.isfinite(duration) and duration > 0):
        raise SettingsError("duration_s", duration, "must be positive")
    controller = make_controller(method, problem, settings, dt_s)
    return problem.simulate(
        controller,
        SimulationSettings(duration_s=duration, dt_s=dt_s),
        progress=progress,
        plant=plant,
        plant_robot=plant_robot,
        plant_scale=scale,
        noise_q=noise_q,
        noise_v=noise_v,
        seed=seed,
    )
