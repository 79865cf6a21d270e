"""An acados real-time-iteration MPC peer, run by our simulator like our own controllers.

Same arm, same plant (our RK4 1 ms simulator), same cost terms, horizon, terminal weight,
torque limits and re-planning interval as our controllers; only the optimiser differs.
Every ``replan_interval_s`` the controller

1. sets stage k's references to ``r_d(t + k dt)`` (the sample point of the rectangle
   rule acados' stage cost is: ``dt * l(x_k, u_k)``), the terminal stage's to
   ``r_d(t + H)``, the posture rows' to the posture reference (default the start
   configuration);
2. warm-starts from the previous plan shifted by the time since it was made
   (:func:`~.warm_start.shift_guess`, its weights cached: :class:`~.warm_start.ShiftedGuess`;
   half a node for 5 ms re-plans on 10 ms nodes), with the first state the measured one;
3. runs ``iterations`` Gauss-Newton iterations (SQP-RTI, default 1); the first, cold
   plan (x held, u = 0) ``initial_iterations``.

Between re-plans it applies the plan's piecewise-constant control of the node the time
falls in, open loop, clipped to the torque limits (the plan respects them as hard bounds,
up to the QP's tolerance). With re-plans no longer apart than a node (5 ms against 5 or
10 ms nodes, all of the benchmark's configurations) that is the plan's first control,
held until the next plan: the usual MPC practice.

``solve_times`` holds the wall time of each re-plan call (references, warm start, the
acados call and reading the plan back, as our controllers' ``t_opt`` is their whole plan
call); ``acados_times`` acados' own ``time_tot`` of the same call.
"""

from __future__ import annotations

import math
import statistics
import time
from collections.abc import Callable

import numpy as np

from ...control.section_cost import resolve_cost
from ...control.settings import RecedingHorizonSettings
from ...control.torque_limits import TorqueLimits
from ...errors import NumericalError, SettingsError
from ...model.dynamics import PartitionedDynamics
from ...model.robot import Robot
from ...task.tracking_task import TrackingTask
from ...task.trajectory import Trajectory
from .acados_availability import require_acados
from .acados_settings import AcadosMPCSettings
from .node_plan import NodePlanController
from .warm_start import ShiftedGuess

STEP_TOL_S = 1e-9
"""Slack when comparing simulation times with re-planning instants [s]."""
QP_FAILURE = 4
"""acados' status of a failed QP (``ACADOS_QP_FAILURE``)."""


class AcadosMPC(NodePlanController):
    """Receding-horizon SQP-RTI peer implementing the simulator's ``Controller`` protocol
    (:mod:`~predictive_control.control.contract`), with its open-loop fast path.

    Args:
        robot: The arm (revolute and prismatic joints).
        trajectory: Reference path r_d(t) of the TCP and the axes it prescribes.
        settings: Weights, horizon, nodes, re-planning and solver settings.
        notify: Called with a one-line note when the solver is compiled (first use).

    Attributes:
        cost: Our section cost resolved for this robot (the terms the OCP mirrors).
        limits: The torque limits (hard bounds where finite).
        compile_s: Seconds spent generating and compiling the solver, None when it was
            loaded from the cache.

    Raises:
        AcadosUnavailableError: acados, the C compiler or make is missing, or the build
            failed.
        UnsupportedModelError: The robot has a joint the casadi model does not cover.
    """

    name = "acados-rti"

    def __init__(
        self,
        robot: Robot,
        trajectory: Trajectory,
        settings: AcadosMPCSettings | None = None,
        notify: Callable[[str], None] | None = None,
    ):
        settings = AcadosMPCSettings() if settings is None else settings
        if not isinstance(settings, AcadosMPCSettings):
            raise SettingsError("settings", type(settings).__name__, "must be AcadosMPCSettings")
        self.limits = TorqueLimits.of(robot, settings.torque_limits)
        require_acados()
        from .acados_problem import describe_ocp
        from .acados_solver import load_solver

        self.robot = robot
        self.trajectory = trajectory
        self.settings = settings
        self._dynamics = PartitionedDynamics(robot)
        shared = RecedingHorizonSettings(
            w_r=settings.w_r,
            w_tau=settings.w_tau,
            dt_apply_s=settings.replan_interval_s,
            horizon_s=settings.horizon_s,
            w_posture=settings.w_posture,
            w_velocity=settings.w_velocity,
            static_effort=settings.static_effort,
            posture_reference=settings.posture_reference,
        )
        self.cost = resolve_cost(
            shared, self._dynamics, TrackingTask(trajectory), settings.terminal_weight_s
        )
        self.description = describe_ocp(
            self._dynamics, trajectory.axes, self.cost, settings, self.limits.upper
        )
        label = f"{robot.name}, {settings.describe()}"
        self.solver, self.compile_s = load_solver(self.description, label, notify)
        self._stage_offsets = np.arange(settings.n_nodes) * settings.node_dt_s
        self._shift = ShiftedGuess(settings.n_nodes)
        self.reset(0.0, robot.neutral(), np.zeros(robot.nv))

    # -- Controller protocol ------------------------------------------------------------
    def reset(self, t0: float, q: np.ndarray, v: np.ndarray) -> None:
        """Forget the previous run; the first ``update`` plans from a cold start. The
        posture rows (if any) pull towards the cost's reference, default q."""
        layout = self.description.layout
        N = self.settings.n_nodes
        self._yref = np.zeros((N, layout.size))
        if layout.posture is not None:
            reference = self.cost.posture_reference
            self._yref[:, layout.posture] = q if reference is None else reference
        self._yref_e = np.zeros(layout.tracking.stop)
        self._forget_plan(t0)
        self._next_plan = t0
        self.acados_times: list[float] = []
        self.statuses: list[int] = []

    def update(
        self, t: float, q: np.ndarray, v: np.ndarray, acceleration: Callable[[], np.ndarray]
    ) -> None:
        """Re-plan from the measured state when a re-planning instant is reached."""
        if t + STEP_TOL_S < self._next_plan:
            return
        start = time.perf_counter()
        s = self.settings
        x0 = np.concatenate([q, v])
        tracking = self.description.layout.tracking
        self._yref[:, tracking] = self.trajectory.position(t + self._stage_offsets)
        self._yref_e[:] = self.trajectory.position(t + s.horizon_s)
        if self._xs is None:
            xs = np.tile(x0, (s.n_nodes + 1, 1))
            us = np.zeros((s.n_nodes, self.robot.n_actuators))
            iterations = s.initial_iterations
        else:
            xs, us = self._shift(self._xs, self._us, (t - self._t_plan) / s.node_dt_s)
            iterations = s.iterations
        xs[0] = x0
        status, acados_s = self.solver.replan(x0, xs, us, self._yref, self._yref_e, iterations)
        end = time.perf_counter()
        if not (np.all(np.isfinite(us)) and np.all(np.isfinite(xs))):
            raise NumericalError(
                f"acados returned a non-finite plan (status {status})",
                time_s=t,
                hint="check the weights and the node duration (integrator=irk for stiff arms)",
            )
        self._xs, self._us, self._t_plan = xs, us, t
        self._next_plan = t + s.replan_interval_s
        self._record_replan(t, end - start)
        self.acados_times.append(acados_s)
        self.statuses.append(status)

    def torque(self, t: float, q: np.ndarray, v: np.ndarray) -> np.ndarray:
        """The plan's control of the node containing t, clipped to the limits [N m]."""
        if self._us is None:
            raise RuntimeError("torque() called before the first update()")
        return self._control(t)

    def step_torques(self, t: float, dt_s: float) -> tuple[np.ndarray, ...] | None:
        """The torques at t, t + dt_s / 2 and t + dt_s: the plan is open loop between
        re-plans, so they do not depend on the state (None before the first plan)."""
        if self._us is None:
            return None
        return self._control(t), self._control(t + 0.5 * dt_s), self._control(t + dt_s)

    def _control(self, t: float) -> np.ndarray:
        dt = self.settings.node_dt_s
        k = int(math.floor((t - self._t_plan) / dt + STEP_TOL_S))
        return self.limits.clip(self._us[min(max(k, 0), self.settings.n_nodes - 1)].copy())

    # -- helpers ------------------------------------------------------------------------
    def figures(self) -> dict[str, float | int | None]:
        """acados' own solve times (``time_tot``) and the QP failures of the run so far."""
        times = self.acados_times
        return {
            "acados_time_tot_mean_s": statistics.fmean(times) if times else None,
            "acados_time_tot_median_s": statistics.median(times) if times else None,
            "acados_time_tot_max_s": max(times) if times else None,
            "acados_qp_failures": sum(1 for x in self.statuses if x == QP_FAILURE),
            "acados_compile_s": self.compile_s,
        }
