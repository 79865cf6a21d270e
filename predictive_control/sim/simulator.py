"""Closed-loop simulation: fixed-step RK4 plant, controller called at every RK4 stage.

As in the paper (Sec. 3), the nonlinear equation of motion (1) is integrated by the
classical fourth-order Runge-Kutta method with a fixed step (1 ms by default), the
controller's torque is recomputed at each of the four stages, and at each step start the
controller may re-plan (the receding horizon of Sec. 2.6). The plant
(:mod:`predictive_control.sim.plants`) may be MuJoCo instead of Pinocchio, may differ from
the controller's model (:mod:`predictive_control.model.model_error`), and the controller may
measure a noisy state (:mod:`predictive_control.sim.noise`).

Divergence is detected, not crashed into: the run stops when the state or torque is not
finite, a joint speed exceeds ``max_speed``, or the tracking error exceeds
``max_tracking_error_m`` (:class:`DivergenceBounds`); the partial result is returned with
``status = "diverged"``. Ctrl-C (KeyboardInterrupt) returns the partial result with
``status = "interrupted"``.
"""

from __future__ import annotations

import math
import os
import time
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
import pinocchio as pin
from threadpoolctl import threadpool_limits

from ..checks import positive
from ..compiled import load_kernels
from ..control.contract import Controller, ControllerBase
from ..errors import PredictiveControlError, SettingsError, SettingsTypeError, caused_by_interrupt
from ..model.dynamics import PartitionedDynamics
from ..model.model_error import ModelScale, check_same_joints, load_plant_robot, scaled_robot
from ..model.robot import Robot
from ..task.tracking_task import TrackingTask
from ..task.trajectory import Trajectory
from . import step_kernels
from .memory import check_result_memory
from .noise import MeasurementNoise, NoisySensor
from .plant_contract import StageTorque
from .plants import Plant, PlantSpec, build_plant
from .result import SimulationResult

CONTROLLER_MEMBERS = ("name", "settings", "limits", "reset", "update", "torque",
                      "step_torques", "set_stage_step", "section_times",
                      "solve_times")  # fmt: skip
"""What :func:`simulate` uses of a controller (checked once, before the run)."""


@dataclass(frozen=True)
class DivergenceBounds:
    """When a closed-loop run counts as diverged.

    Attributes:
        max_speed: Largest admissible joint speed [rad/s or m/s].
        max_tracking_error_m: Largest admissible |E_r| [m].
        max_torque: Largest admissible |tau_j| [N m].
    """

    max_speed: float = 100.0
    max_tracking_error_m: float = 5.0
    max_torque: float = 1e6

    def __post_init__(self) -> None:
        positive("max_speed", self.max_speed, "rad/s", allow_inf=True)
        positive("max_tracking_error_m", self.max_tracking_error_m, "m", allow_inf=True)
        positive("max_torque", self.max_torque, "N m", allow_inf=True)


@dataclass(frozen=True)
class SimulationSettings:
    """Plant settings.

    Attributes:
        duration_s: Simulated time [s].
        dt_s: RK4 step h [s].
        bounds: Divergence bounds.
    """

    duration_s: float = 10.0
    dt_s: float = 1e-3
    bounds: DivergenceBounds = DivergenceBounds()

    def __post_init__(self) -> None:
        positive("dt_s", self.dt_s, "s")
        positive("duration_s", self.duration_s, "s")
        if not isinstance(self.bounds, DivergenceBounds):
            raise SettingsTypeError("bounds", self.bounds, "a DivergenceBounds")


class _Diverged(Exception):
    def __init__(self, reason: str):
        self.reason = reason


def simulate(
    dynamics: PartitionedDynamics,
    controller: Controller,
    task: TrackingTask | Trajectory,
    q0: np.ndarray,
    v0: np.ndarray | None = None,
    settings: SimulationSettings = SimulationSettings(),
    progress: Callable[[float], None] | None = None,
    meta: dict | None = None,
    *,
    plant: str | Plant = "pinocchio",
    plant_robot: Robot | str | os.PathLike[str] | None = None,
    plant_scale: ModelScale | None = None,
    noise_q: float = 0.0,
    noise_v: float = 0.0,
    seed: int = 0,
) -> SimulationResult:
    """Run the closed loop from (q0, v0) over ``settings.duration_s``.

    The controller plans with ``dynamics``; the plant (by default the RK4 plant on the
    same robot) may be another engine, another robot file or a scaled robot, and the
    controller may see a noisy state. The logged q, v, a, TCP and the error are the
    plant's true ones; with a noisy sensor the readings the controller got at the sample
    times are logged too (``q_measured``, ``v_measured``: what a robot's log would hold).

    Args:
        dynamics: The controller's model. Also the plant's unless ``plant_robot`` or
            ``plant_scale`` say otherwise.
        controller: Called at every RK4 stage (``torque``) and step start (``update``),
            with the measured state. ``update``'s ``acceleration()`` is the controller's
            model's q'' at the measured state under the torque applied just before
            (a real controller has no other; without model error or noise it is the
            plant's).
        task: The tracking task (output frame and reference r_d(t)) the logged error is
            measured on; a bare path means the TCP follows it.
        q0: Initial configuration, shape (nq,).
        v0: Initial velocity, shape (f,); default zero.
        settings: Duration, step and divergence bounds.
        progress: Called with the simulated time every 100 steps.
        meta: Settings to store with the result.
        plant: "pinocchio" (the paper's RK4 plant), "mujoco" (MuJoCo's RK4 on the robot
            file, ``[mujoco]`` extra) or a built :class:`~predictive_control.sim.plants.Plant`.
        plant_robot: The plant's robot (a loaded robot or a file) if it differs from
            the controller's; it must have the same joints.
        plant_scale: Factors on the plant robot's stiffness, damping and link masses.
        noise_q: Standard deviation of the measured joint positions [rad].
        noise_v: Standard deviation of the measured joint velocities [rad/s].
        seed: Seed of the measurement noise.

    Returns:
        The result; ``status`` is "ok", "diverged" or "interrupted".
    """
    load_kernels()  # the plant's step kernels (the controller loads its own)
    missing = [n for n in CONTROLLER_MEMBERS if not hasattr(controller, n)]
    if missing:
        raise SettingsTypeError(
            "controller",
            type(controller).__name__,
            f"a Controller (predictive_control.control.contract): it lacks {', '.join(missing)}; "
            "subclass ControllerBase for their defaults",
        )
    noise = MeasurementNoise(noise_q, noise_v, seed)
    loop = _ClosedLoop(
        dynamics, controller, task, q0, v0, settings, plant, plant_robot, plant_scale, noise
    )
    return loop.result(*loop.run(progress), meta)


class _ClosedLoop:
    """One closed-loop run: its setup (:meth:`__init__`: plant, sensor, the log), its loop
    (:meth:`run`) and its result (:meth:`result`)."""

    def __init__(
        self,
        dynamics: PartitionedDynamics,
        controller: Controller,
        task: TrackingTask | Trajectory,
        q0: np.ndarray,
        v0: np.ndarray | None,
        settings: SimulationSettings,
        plant: str | Plant,
        plant_robot: Robot | str | os.PathLike[str] | None,
        plant_scale: ModelScale | None,
        noise: MeasurementNoise,
    ):
        self.h = h = settings.dt_s
        self.settings, self.controller, self.dynamics, self.noise = (
            settings, controller, dynamics, noise
        )  # fmt: skip
        self.plant, self.plant_meta = _resolve_plant(plant, dynamics, h, plant_robot, plant_scale)
        self.sensor = NoisySensor(noise, dynamics.model) if noise.active else None
        model, robot = dynamics.model, dynamics.robot
        self.n_steps = n_steps = int(round(settings.duration_s / h))
        self.task = task if isinstance(task, TrackingTask) else TrackingTask(task)
        self.axes = axes = list(self.task.trajectory.axes)
        self.q0 = np.array(q0, dtype=float)
        self.v0 = np.zeros(model.nv) if v0 is None else np.array(v0, dtype=float)
        self.nq, nv, m = model.nq, model.nv, robot.H.shape[1]
        check_result_memory(settings.duration_s, h, self.nq, nv, m, len(axes))
        self.T = T = np.arange(n_steps + 1) * h
        # The logged q, v, a, tau and TCP side by side, one row per step (one array for
        # the compiled call that logs a step; split into the series after the run).
        self.log = np.full((n_steps + 1, self.nq + 2 * nv + m + 3), np.nan)
        self.columns = step_kernels.log_columns(self.nq, nv, m)
        self.measured = (
            None if self.sensor is None else np.full((n_steps + 1, self.nq + nv), np.nan)
        )
        positions = np.asarray(self.task.trajectory.position(T))
        self.desired = np.ascontiguousarray(positions.reshape(n_steps + 1, len(axes)), float)
        self.hold = dynamics.static_torque(self.q0) if dynamics.static_force_varies else np.zeros(m)

    def _stage_torque(self) -> StageTorque:
        """The torque the plant asks at its integrator stages: the controller's, at the
        state the sensor measures there, checked finite."""
        sensor, controller_torque = self.sensor, self.controller.torque

        def stage_torque(t: float, q_: np.ndarray, v_: np.ndarray) -> np.ndarray:
            if sensor is not None:
                q_, v_ = sensor.measure(q_, v_)
            tau = controller_torque(t, q_, v_)
            if not math.isfinite(sum(tau.tolist())):  # NaN/inf propagate (cheaper than numpy)
                raise _Diverged("the controller returned a non-finite torque")
            return tau

        return stage_torque

    def _step_beginning(self, stage_torque: StageTorque):
        """``begin(t, q, v) -> (q'', tau, q+, v+, finite)``: a plant step begun, or (where
        the controller knows the step's stage torques in advance and the plant takes them:
        an open-loop plan, no noisy sensor) taken whole (q+, v+ not None; the same
        numbers either way)."""
        plant, h = self.plant, self.h
        start = plant.start
        if self.sensor is not None or not plant.supports_open_loop:

            def begin(t: float, q: np.ndarray, v: np.ndarray) -> tuple:
                a, tau = start(t, q, v, stage_torque)
                return a, tau, None, None, True

            return begin
        step_torques = self.controller.step_torques
        start_open_loop, step_open_loop = plant.start_open_loop, plant.step_open_loop

        def begin_open_loop(t: float, q: np.ndarray, v: np.ndarray) -> tuple:
            known = step_torques(t, h)
            if known is None:
                a, tau = start(t, q, v, stage_torque)
                return a, tau, None, None, True
            if stepped := step_open_loop(t, q, v, stage_torque, known):
                return stepped
            a, tau = start_open_loop(t, q, v, stage_torque, known)
            return a, tau, None, None, True

        return begin_open_loop

    def run(self, progress: Callable[[float], None] | None) -> tuple[str, str, float | None,
                                                                      int, float]:  # fmt: skip
        """The loop: (status, reason, diverged_at_s, index of the last logged step, wall
        time [s] of the loop)."""
        controller, sensor, measured, nq = self.controller, self.sensor, self.measured, self.nq
        n_steps, T, log, desired = self.n_steps, self.T, self.log, self.desired
        bounds = self.settings.bounds
        limits_ = (float(bounds.max_speed), float(bounds.max_tracking_error_m),
                   float(bounds.max_torque))  # fmt: skip
        axes_index = np.array(self.axes, dtype=np.int64)
        controller_torque, hold = controller.torque, self.hold
        forward_dynamics = self.dynamics.forward_dynamics
        begin = self._step_beginning(self._stage_torque())
        plant_dynamics = self.plant.dynamics
        frame_model = plant_dynamics.model
        frame_data = frame_model.createData()  # the TCP logger's own workspace
        output_frame = self.task.frame(plant_dynamics)
        forward_kinematics, frame_placement = pin.forwardKinematics, pin.updateFramePlacement
        log_step, finite_state = step_kernels.log_step, step_kernels.finite_state
        advance = self.plant.advance
        q, v = self.q0, self.v0
        k, t, q_seen, v_seen = 0, 0.0, q, v

        def acceleration() -> np.ndarray:
            # q'' at the state the controller sees now (step k) under the torque applied
            # just before; before the run the motors held the start at rest (tau_s; zero
            # where no gravity or spring loads them). Called by ``update`` at once.
            tau_ = hold if k == 0 else controller_torque(t, q_seen, v_seen)
            return forward_dynamics(q_seen, v_seen, tau_)

        status, reason, diverged_at = "ok", "", None
        k_done = -1
        wall0 = time.perf_counter()
        limits = threadpool_limits(limits=1)  # tiny matrices: threads only add latency
        # Overflow on the way to divergence is detected by the bounds, not warned about.
        errstate = np.errstate(over="ignore", invalid="ignore", divide="ignore")
        errstate.__enter__()
        try:
            if sensor is not None:
                sensor.next_reading()
            q_seen, v_seen = (q, v) if sensor is None else sensor.measure(q, v)
            controller.reset(0.0, q_seen, v_seen)
            # The controller tabulates its torque where the plant will ask it: half a step
            # (also after a run on another plant), half a sub-step on a sub-stepping plant
            # (which says so now and whenever n grows mid-run).
            controller.set_stage_step(0.5 * self.h)
            self.plant.watch_stage_step(controller.set_stage_step)
            times = T.tolist()  # Python floats: cheaper arithmetic in the stages
            wall0 = time.perf_counter()  # t_sim: the loop, not loading the controller
            for k, t in enumerate(times):
                if sensor is not None and k > 0:
                    sensor.next_reading()
                q_seen, v_seen = (q, v) if sensor is None else sensor.measure(q, v)
                if measured is not None:
                    measured[k, :nq], measured[k, nq:] = q_seen, v_seen
                controller.update(t, q_seen, v_seen, acceleration)
                a, tau, q_next, v_next, finite = begin(t, q, v)
                forward_kinematics(frame_model, frame_data, q)  # (the plant's TCP, logged)
                tcp = frame_placement(frame_model, frame_data, output_frame).translation
                k_done = k
                # The step's row of the log, and the bounds, in one compiled call.
                if not log_step(k, q, v, a, tau, tcp, log, axes_index, desired, *limits_):
                    _check(bounds, v, tau, tcp[axes_index] - desired[k], q)
                if k == n_steps:
                    break
                if progress is not None and k % 100 == 0:
                    progress(t)
                if q_next is None:  # (else the plant took the whole step at once)
                    q_next, v_next = advance()
                    finite = finite_state(q_next, v_next)
                q, v = q_next, v_next
                if not finite:
                    raise _Diverged("the state became non-finite")
        except _Diverged as exc:
            status, reason, diverged_at = "diverged", exc.reason, float(T[max(k_done, 0)])
        except PredictiveControlError as exc:
            reason = getattr(exc, "reason", None) or str(exc)
            status, diverged_at = "diverged", float(T[max(k_done, 0)])
        except (np.linalg.LinAlgError, FloatingPointError, OverflowError) as exc:
            status, reason = "diverged", f"numerical failure in the controller ({exc})"
            diverged_at = float(T[max(k_done, 0)])
        except KeyboardInterrupt:
            status, reason = "interrupted", "interrupted by the user (Ctrl-C)"
        except SystemError as exc:
            # Ctrl-C inside a compiled kernel's call into Python surfaces as a SystemError
            # caused by the KeyboardInterrupt.
            if not caused_by_interrupt(exc):
                raise
            status, reason = "interrupted", "interrupted by the user (Ctrl-C)"
        finally:
            errstate.__exit__(None, None, None)
            limits.restore_original_limits()
        return status, reason, diverged_at, k_done, time.perf_counter() - wall0

    def result(
        self,
        status: str,
        reason: str,
        diverged_at: float | None,
        k_done: int,
        wall: float,
        meta: dict | None,
    ) -> SimulationResult:
        """The logged series up to the last logged step, the solve times and the meta."""
        Q, V, A, TAU, TCP = (np.ascontiguousarray(self.log[:, c]) for c in self.columns)
        n, nq, axes = k_done + 1, self.nq, self.axes
        model = self.dynamics.model
        run_meta = {"dt_s": self.h, "duration_s": self.settings.duration_s, "axes": axes,
                    "plant": self.plant_meta}  # fmt: skip
        run_meta["gravity_m_s2"] = [float(g) for g in model.gravity.linear]
        integration = self.plant.integration()
        if integration is not None:
            run_meta["plant_integration"] = integration.meta()
        if self.noise.active:
            run_meta["noise"] = self.noise.describe()
        measured = self.measured
        return SimulationResult(
            t=self.T[:n],
            q=Q[:n],
            v=V[:n],
            a=A[:n],
            tau=TAU[:n],
            tcp=TCP[:n],
            desired=self.desired[:n],
            output=TCP[:n][:, axes],
            section_t=np.asarray(self.controller.section_times, dtype=float),
            t_opt=np.asarray(self.controller.solve_times, dtype=float),
            t_sim_s=wall,
            status=status,
            diverged_at_s=diverged_at,
            message=reason,
            meta={**run_meta, **(meta or {})},
            q_measured=None if measured is None else measured[:n, :nq],
            v_measured=None if measured is None else measured[:n, nq:],
        )


def _resolve_plant(
    plant: str | Plant,
    dynamics: PartitionedDynamics,
    dt_s: float,
    plant_robot: Robot | str | os.PathLike[str] | None,
    plant_scale: ModelScale | None,
) -> tuple[Plant, dict]:
    """The plant to integrate and its description for the result's meta."""
    scale = ModelScale() if plant_scale is None else plant_scale
    if not isinstance(plant, str):
        if plant_robot is not None or not scale.is_identity:
            raise SettingsError(
                "plant_robot/plant_scale", "given with a built plant", "build the plant with them"
            )
        return plant, {"engine": plant.engine, "robot_file": None, "scale": "nominal"}
    file = None if plant_robot is None or isinstance(plant_robot, Robot) else plant_robot
    spec = PlantSpec(engine=plant, robot_file=file, scale=scale)
    robot = dynamics.robot
    if isinstance(plant_robot, Robot):
        check_same_joints(robot, plant_robot)
        robot = plant_robot
    elif file is not None:
        robot = load_plant_robot(os.fspath(file), robot)
    robot = scaled_robot(robot, scale)
    description = spec.describe()
    if isinstance(plant_robot, Robot):
        description["robot_file"] = plant_robot.source
    return build_plant(spec, dynamics, dt_s, robot=robot), description


def _check(
    bounds: DivergenceBounds, v: np.ndarray, tau: np.ndarray, err: np.ndarray, q: np.ndarray
) -> None:
    if not math.isfinite(float(q.sum())):
        raise _Diverged("the state became non-finite")
    speed = float(np.abs(v).max()) if v.size else 0.0
    if not math.isfinite(speed):
        raise _Diverged("the state became non-finite")
    if speed > bounds.max_speed:
        raise _Diverged(f"joint speed {speed:.3g} exceeds the bound {bounds.max_speed:g}")
    e = math.sqrt(float(err @ err))
    if not math.isfinite(e) or e > bounds.max_tracking_error_m:
        raise _Diverged(
            f"tracking error {e:.3g} m exceeds the bound {bounds.max_tracking_error_m:g} m"
        )
    torque = float(np.abs(tau).max()) if tau.size else 0.0
    if torque > bounds.max_torque:
        raise _Diverged(f"torque {torque:.3g} N m exceeds the bound {bounds.max_torque:g}")


class ZeroTorque(ControllerBase):
    """A controller that applies no torque (free motion of the arm, for tests)."""

    name = "zero-torque"

    def __init__(self, n_inputs: int):
        self._zero = np.zeros(n_inputs)

    def reset(self, t0: float, q: np.ndarray, v: np.ndarray) -> None:
        pass

    def update(self, t: float, q: np.ndarray, v: np.ndarray, acceleration) -> None:
        pass

    def torque(self, t: float, q: np.ndarray, v: np.ndarray) -> np.ndarray:
        return self._zero
