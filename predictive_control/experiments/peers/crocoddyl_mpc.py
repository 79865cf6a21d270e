"""A Crocoddyl receding-horizon MPC peer, run by our simulator like our own controllers.

Same arm, same plant (our RK4 1 ms simulator), same cost, horizon and re-planning interval
as the variational predictive controller; only the optimiser differs. Every
``replan_interval_s`` the controller

1. sets each RK4 node's TCP reference to ``r_d`` at the node's *mid-interval*
   ``t_k + dt/2`` (the best constant over the node: with node-start references the
   optimum trails the path by dt/2), each Euler node's to ``r_d(t_k)`` (the sample point
   of its rectangle rule ``dt * l(x_k, u_k)``), and the terminal node's to ``r_d(t + H)``
   (see :class:`CrocoddylMPCSettings`);
2. warm-starts from the previous solution shifted by the re-planning interval
   (:func:`shift_guess`: the previous plan is interpolated at ``t_k + Delta t_a``, which
   is an exact shift by whole nodes when the interval is a multiple of ``dt``), with the
   first state replaced by the measured one;
3. runs ``iterations`` FDDP iterations (default 1, the real-time-iteration practice;
   Box-FDDP when ``torque_limits`` are set).

Between re-plans it applies the plan's piecewise-constant control of the node the time
falls in, open loop (``u = u_k``: the torque of the plan, as an MPC user of Crocoddyl
applies ``us[0]``, and as our own controllers apply their section's plan). With
``use_feedback_gains`` it adds FDDP's Riccati feedback, ``u = u_k - K_k (x - x_plan(t))``,
with ``x_plan(t)`` the plan's state at t (cubic Hermite interpolation of the node states).
With ``torque_limits`` the applied torque is clipped to the box (the plan's controls are
inside it already; feedback may push them out).
The very first plan is a cold start (``x`` held, ``u = 0``) solved with
``initial_iterations``.

``solve_times`` holds the wall time of each re-plan (references, warm start and FDDP);
``fddp_times`` the FDDP call alone.
"""

from __future__ import annotations

import math
import time
from collections import deque
from collections.abc import Callable

import numpy as np
import pinocchio as pin

from ...errors import NumericalError, SettingsError
from ...model.dynamics import PartitionedDynamics
from ...model.integration import rk4_predict
from ...model.robot import Robot
from ...task.trajectory import Trajectory
from .availability import require_crocoddyl
from .crocoddyl_settings import CrocoddylMPCSettings
from .node_plan import NodePlanController
from .warm_start import shift_guess

__all__ = ["CrocoddylMPC", "CrocoddylMPCSettings", "shift_guess"]

STEP_TOL_S = 1e-9
"""Slack when comparing simulation times with re-planning instants [s]."""


class CrocoddylMPC(NodePlanController):
    """Receding-horizon FDDP peer implementing the simulator's ``Controller`` protocol.

    Args:
        robot: The arm (its ``H`` and passive joints define the actuation model).
        trajectory: Reference path r_d(t) and the axes it prescribes.
        settings: Weights, horizon, nodes, re-planning and solver settings (default
            :class:`CrocoddylMPCSettings`).

    Raises:
        PeerUnavailableError: Crocoddyl is missing or paired with an incompatible Pinocchio.
    """

    name = "crocoddyl-fddp"

    def __init__(
        self,
        robot: Robot,
        trajectory: Trajectory,
        settings: CrocoddylMPCSettings | None = None,
    ):
        if settings is None:
            settings = CrocoddylMPCSettings()
        if not isinstance(settings, CrocoddylMPCSettings):
            raise SettingsError("settings", type(settings).__name__, "must be CrocoddylMPCSettings")
        limits = settings.torque_limits
        if limits is not None and len(limits) != robot.n_actuators:
            raise SettingsError(
                "torque_limits",
                limits,
                f"needs one limit per actuator ({robot.n_actuators} for {robot.name})",
            )
        require_crocoddyl()
        from .crocoddyl_problem import CrocoddylProblem

        self.robot = robot
        self.trajectory = trajectory
        self.settings = settings
        self.ocp = CrocoddylProblem(robot, trajectory.axes, settings)
        self._limits = None if limits is None else np.asarray(limits, dtype=float)
        self._dynamics = PartitionedDynamics(robot)
        self._axes = list(trajectory.axes)
        sample = 0.0 if settings.integrator == "euler" else 0.5  # within the node
        self._offsets = (np.arange(settings.n_nodes + 1) + sample) * settings.node_dt_s
        self._offsets[-1] = settings.horizon_s  # the terminal node: the horizon's end
        self.reset(0.0, robot.neutral(), np.zeros(robot.nv))

    # -- Controller protocol ------------------------------------------------------------
    def reset(self, t0: float, q: np.ndarray, v: np.ndarray) -> None:
        """Forget the previous run; the first ``update`` plans from a cold start.

        The state regularisation (if any) pulls towards (q, 0), the start posture at rest.
        """
        self.ocp.set_state_reference(np.concatenate([q, np.zeros(self.robot.nv)]))
        self._forget_plan(t0)
        self._K: np.ndarray | None = None
        self._next_plan = t0
        self._hermite: dict[int, tuple[np.ndarray, ...]] = {}
        self._pending: deque[tuple[float, np.ndarray, np.ndarray, np.ndarray]] = deque()
        self.fddp_times: list[float] = []
        self.plan_costs: list[float] = []

    def update(
        self, t: float, q: np.ndarray, v: np.ndarray, acceleration: Callable[[], np.ndarray]
    ) -> None:
        """Re-plan from the measured state when a re-planning instant is reached."""
        if t + STEP_TOL_S < self._next_plan:
            return
        self._activate(t)
        start = time.perf_counter()
        s = self.settings
        t_new = t + s.delay_s  # the plan applies from here, planned from the predicted state
        x0 = np.concatenate([q, v]) if s.delay_s == 0 else self._predict(t, q, v, s.delay_s)
        references = np.zeros((s.n_nodes + 1, 3))
        references[:, self._axes] = self.trajectory.position(t_new + self._offsets)
        self.ocp.set_references(references)
        latest = self._pending[-1] if self._pending else (self._t_plan, self._xs, self._us)
        if latest[1] is None:
            xs = np.tile(x0, (s.n_nodes + 1, 1))
            us = np.zeros((s.n_nodes, self.robot.n_actuators))
            iterations = s.initial_iterations
        else:
            xs, us = shift_guess(
                self.robot.model, latest[1], latest[2], (t_new - latest[0]) / s.node_dt_s
            )
            iterations = s.iterations
        xs[0] = x0
        solve_start = time.perf_counter()
        plan = self.ocp.solve(x0, list(xs), list(us), iterations)
        end = time.perf_counter()
        if not (np.all(np.isfinite(plan[1])) and np.all(np.isfinite(plan[0]))):
            raise NumericalError(
                "FDDP returned a non-finite plan",
                time_s=t,
                hint="check the Crocoddyl/Pinocchio pair and the weights",
            )
        self._pending.append((t_new, *plan))
        if s.delay_s == 0 or self._xs is None:  # (the first plan also holds until t_new)
            self._activate(t_new if self._xs is None else t)
        self._next_plan = t + s.replan_interval_s
        self._record_replan(t, end - start)
        self.fddp_times.append(end - solve_start)
        self.plan_costs.append(self.ocp.cost)

    def _activate(self, t: float) -> None:
        """Apply the pending plans whose start time t has reached."""
        while self._pending and t + STEP_TOL_S >= self._pending[0][0]:
            self._t_plan, self._xs, self._us, self._K = self._pending.popleft()
            self._hermite = {}

    def _predict(self, t: float, q: np.ndarray, v: np.ndarray, delay: float) -> np.ndarray:
        """x at t + delay by RK4 on the peer's model under the controls applied meanwhile
        (zero before the first plan)."""

        def accel(s, q_, v_):
            if self._us is None and not self._pending:
                u = np.zeros(self.robot.n_actuators)
            else:
                u = self._control(s, q_, v_, self._plan_for(s))
            return self._dynamics.forward_dynamics(q_, v_, u)

        q, v = rk4_predict(self.robot.model, t, q, v, delay, accel)
        return np.concatenate([q, v])

    def _plan_for(self, t: float):
        """(t_plan, xs, us, K) of the plan that applies at t (without activating it)."""
        plan = (self._t_plan, self._xs, self._us, self._K)
        for pending in self._pending:
            if t + STEP_TOL_S >= pending[0]:
                plan = pending
        return plan

    def torque(self, t: float, q: np.ndarray, v: np.ndarray) -> np.ndarray:
        """The plan's control of the node containing t, plus feedback if enabled [N m]."""
        self._activate(t)
        if self._us is None:
            if self._pending:  # a delayed first plan: nothing applied yet
                return np.zeros(self.robot.n_actuators)
            raise RuntimeError("torque() called before the first update()")
        return self._control(t, q, v, (self._t_plan, self._xs, self._us, self._K))

    def _control(self, t: float, q: np.ndarray, v: np.ndarray, plan) -> np.ndarray:
        """The control of ``plan`` (t_plan, xs, us, K) at time t [N m]."""
        t_plan, _, us, gains = plan
        if gains is self._K:
            return self._applied_control(t, q, v)
        u = us[self._node(t - t_plan)].copy()  # a pending plan (prediction): no feedback
        return u if self._limits is None else np.clip(u, -self._limits, self._limits)

    def _node(self, local: float) -> int:
        dt = self.settings.node_dt_s
        return min(max(int(math.floor(local / dt + STEP_TOL_S)), 0), self.settings.n_nodes - 1)

    def _applied_control(self, t: float, q: np.ndarray, v: np.ndarray) -> np.ndarray:
        """The applied plan's control at t, plus feedback if enabled, clipped [N m]."""
        dt = self.settings.node_dt_s
        local = t - self._t_plan
        k = min(max(int(math.floor(local / dt + STEP_TOL_S)), 0), self.settings.n_nodes - 1)
        u = self._us[k].copy()
        if self.settings.use_feedback_gains:
            x_plan = self._plan_state(k, local - k * dt)
            nq = self.robot.nq
            dx = np.concatenate([pin.difference(self.robot.model, x_plan[:nq], q), v - x_plan[nq:]])
            u = u - self._K[k] @ dx
        if self._limits is not None:
            u = np.clip(u, -self._limits, self._limits)
        return u

    # -- helpers ------------------------------------------------------------------------
    def _plan_state(self, k: int, tau: float) -> np.ndarray:
        """The plan's state at ``tau`` [s] into node k by cubic Hermite interpolation.

        Uses (q, v) and (v, a) at both node ends, with ``a`` from the forward dynamics under
        the node's constant control: O(dt^4) accurate, unlike linear interpolation.
        """
        if k not in self._hermite:
            nq = self.robot.nq
            ends = []
            for x in (self._xs[k], self._xs[k + 1]):
                a = self._dynamics.forward_dynamics(x[:nq], x[nq:], self._us[k])
                ends.append((x[:nq], x[nq:], a))
            self._hermite[k] = ends
        (q0, v0, a0), (q1, v1, a1) = self._hermite[k]
        dt = self.settings.node_dt_s
        s = tau / dt
        h00, h10 = 2 * s**3 - 3 * s**2 + 1, s**3 - 2 * s**2 + s
        h01, h11 = -2 * s**3 + 3 * s**2, s**3 - s**2
        dq = pin.difference(self.robot.model, q0, q1)
        q = pin.integrate(self.robot.model, q0, h10 * dt * v0 + h01 * dq + h11 * dt * v1)
        v = h00 * v0 + h10 * dt * a0 + h01 * v1 + h11 * dt * a1
        return np.concatenate([q, v])
