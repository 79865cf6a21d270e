"""The benchmark's optimal-control problem written in Crocoddyl's vocabulary.

State -> actuation -> cost -> dynamics -> problem -> solver, one object each:

* state: ``StateMultibody`` of the robot's Pinocchio model, x = (q, v);
* actuation: :class:`PassiveSpringDamperActuation`, the joint torque of Eq. (1)
  ``tau_joint = H u + tau_passive(q, v)`` (the motors enter through ``H``, the springs and
  dampers of the passive joints are part of the actuation map);
  (or its compiled twin, :mod:`.native_actuation`);
* cost per unit time ``w_r^2 |r_d - r_tcp(q)|^2 + w_tau^2 |u|^2`` on the tracked axes,
  optionally ``+ w_x^2 |x - x_s|^2`` (state regularisation) and with ``|u|^2`` replaced
  by ``|tau(x, u) - g(q)|^2`` (gravity-control regularisation);
* dynamics: ``DifferentialActionModelFreeFwdDynamics`` (ABA with that joint torque),
  integrated over nodes of ``node_dt_s`` by ``IntegratedActionModelRK`` of order four or
  by ``IntegratedActionModelEuler``;
* solver: ``SolverFDDP``, or ``SolverBoxFDDP`` with torque limits (control bounds).

Weights. Crocoddyl's residual cost is ``weight * 1/2 sum_i a_i r_i^2``
(``ActivationModelWeightedQuad``). An RK4 node integrates the differential cost with the
RK4 quadrature, ``dt/6 (l_1 + 2 l_2 + 2 l_3 + l_4)``; an Euler node with the left
rectangle rule, ``dt * l(x_k, u_k)``. With ``weight = 2 w_r^2`` (and ``2 w_tau^2`` for the
torque) the running costs of the N nodes therefore sum to the quadrature of
``int_0^H (w_r^2 |E_r|^2 + w_tau^2 |tau|^2) dt``, the integral our controllers minimise,
for both integrators. The terminal node is not integrated (Crocoddyl uses its
differential cost as it is), so a terminal weight is multiplied by hand:
``2 w_r^2 * terminal_weight_s`` (checked in ``tests/test_peer_crocoddyl.py``).

This module imports Crocoddyl at import time; import it only through
:func:`predictive_control.peers.availability.require_crocoddyl` having succeeded.
"""

from __future__ import annotations

from collections.abc import Sequence

import crocoddyl
import numpy as np

from ...model.robot import Robot
from .crocoddyl_settings import CrocoddylMPCSettings

TRACK_COST = "track"
"""Name of the TCP tracking cost in every node's ``CostModelSum``."""
EFFORT_COST = "effort"
"""Name of the motor-torque cost in every running node's ``CostModelSum``."""
STATE_COST = "state"
"""Name of the state regularisation (towards the start posture at rest), if any."""


class PassiveSpringDamperActuation(crocoddyl.ActuationModelAbstract):
    """Joint torque of an arm whose passive joints carry springs and dampers.

    ``tau_joint(x, u) = H u + tau_passive(q, v)`` with ``tau_passive = -k (q - q_rest) - c v``
    from :meth:`Robot.passive_torque` (the one place it is computed). The derivatives are
    constant, ``d tau / d x = [-diag(k), -diag(c)]`` (tangent space, shape (f, 2f)) and
    ``d tau / d u = H`` (shape (f, m)), so :meth:`createData` writes them once and
    :meth:`calcDiff` has nothing left to do.

    Speed: Crocoddyl calls :meth:`calc` from C++ four times per RK4 node and pass, so it is
    kept to one affine map. When the configuration space is Euclidean (nq = nv: revolute
    and prismatic joints) ``tau_passive`` is exactly affine in x, and its coefficients are
    taken from :meth:`Robot.passive_torque` and :meth:`Robot.passive_torque_derivatives`
    (``tau_passive(x) = tau_passive(0) + [dK, dC] x``); otherwise (continuous joints)
    :meth:`Robot.passive_torque` itself is called.

    Args:
        state: Crocoddyl multibody state of ``robot.model``.
        robot: The robot: ``H`` and the passive joints.
    """

    def __init__(self, state: crocoddyl.StateMultibody, robot: Robot):
        crocoddyl.ActuationModelAbstract.__init__(self, state, robot.n_actuators)
        self._robot = robot
        self._nq = robot.nq
        self._S = np.array(robot.H, dtype=float)
        self._S_pinv = np.linalg.pinv(self._S)
        dK, dC = robot.passive_torque_derivatives()
        self._dtau_dx = np.hstack([dK, dC])
        self._affine = robot.nq == robot.nv
        self._offset = robot.passive_torque(np.zeros(robot.nq), np.zeros(robot.nv))

    def passive_torque(self, x: np.ndarray) -> np.ndarray:
        """tau_passive(q, v) [N m], shape (f,)."""
        if self._affine:
            return self._offset + self._dtau_dx @ x
        return self._robot.passive_torque(x[: self._nq], x[self._nq :])

    def calc(self, data, x, u=None):
        """``data.tau = H u + tau_passive(q, v)``; at terminal nodes (no u) nothing."""
        if u is None:
            return
        if self._affine:
            data.tau = self._S @ u + self._dtau_dx @ x + self._offset
        else:
            data.tau = self._S @ u + self._robot.passive_torque(x[: self._nq], x[self._nq :])

    def calcDiff(self, data, x, u=None):
        """Nothing: the constant Jacobians were written by :meth:`createData`."""

    def createData(self):
        """Actuation data with ``dtau_dx = [-K, -C]`` and ``dtau_du = H`` filled in."""
        data = crocoddyl.ActuationDataAbstract(self)
        data.dtau_dx = self._dtau_dx
        data.dtau_du = self._S
        return data

    def commands(self, data, x, tau):
        """Least-squares motor input for a joint torque: ``u = H^+ (tau - tau_passive)``."""
        data.u = self._S_pinv @ (tau - self.passive_torque(x))

    def torqueTransform(self, data, x, u):
        """``d u / d tau = H^+``."""
        data.Mtau = self._S_pinv


class CrocoddylProblem:
    """The receding-horizon problem: N running nodes plus a terminal node, and its solver.

    Args:
        robot: The arm.
        axes: World axes of the TCP that are tracked, e.g. (0, 1).
        settings: Weights, nodes, integrator, actuation, torque limits, regularisation.
        x_reference: Target state x_s of the state regularisation, shape (nq + nv,);
            default the neutral configuration at rest (set later with
            :meth:`set_state_reference`).
    """

    def __init__(
        self,
        robot: Robot,
        axes: Sequence[int],
        settings: CrocoddylMPCSettings,
        x_reference: np.ndarray | None = None,
    ):
        self.robot = robot
        self.settings = settings
        self.n_nodes = settings.n_nodes
        self.node_dt_s = settings.node_dt_s
        self.state = crocoddyl.StateMultibody(robot.model)
        if settings.actuation == "native":
            from .native_actuation import native_spring_damper_actuation

            self.actuation = native_spring_damper_actuation(self.state, robot)
        else:
            self.actuation = PassiveSpringDamperActuation(self.state, robot)
        self._axis_weights = np.zeros(3)
        self._axis_weights[list(axes)] = 1.0
        if x_reference is None:
            x_reference = np.concatenate([robot.neutral(), np.zeros(robot.nv)])
        self._x_reference = np.array(x_reference, dtype=float)
        self.residuals = []  # the TCP residual of every node, running then terminal
        self.state_residuals = []
        w = settings
        self.running_models = [
            self._node(2.0 * w.w_r**2, 2.0 * w.w_tau**2, 2.0 * w.state_weight**2, w.node_dt_s)
            for _ in range(self.n_nodes)
        ]
        tw = w.terminal_weight_s
        self.terminal_model = self._node(
            2.0 * w.w_r**2 * tw, 0.0, 2.0 * w.state_weight**2 * tw, 0.0
        )
        if settings.torque_limits is not None:
            limits = np.asarray(settings.torque_limits, dtype=float)
            for model in self.running_models:
                model.u_lb = -limits
                model.u_ub = limits
        self.problem = crocoddyl.ShootingProblem(
            self._x_reference.copy(), self.running_models, self.terminal_model
        )
        if settings.threads is not None:
            self.problem.nthreads = settings.threads
        if settings.torque_limits is None:
            self.solver = crocoddyl.SolverFDDP(self.problem)
        else:
            self.solver = crocoddyl.SolverBoxFDDP(self.problem)

    def _node(
        self, w_track: float, w_effort: float, w_state: float, dt: float
    ) -> crocoddyl.ActionModelAbstract:
        """One node with the given Crocoddyl cost weights (0: term left out)."""
        nu = self.robot.n_actuators
        costs = crocoddyl.CostModelSum(self.state, nu)
        residual = crocoddyl.ResidualModelFrameTranslation(
            self.state, self.robot.tcp_frame_id, np.zeros(3), nu
        )
        activation = crocoddyl.ActivationModelWeightedQuad(self._axis_weights.copy())
        costs.addCost(
            TRACK_COST, crocoddyl.CostModelResidual(self.state, activation, residual), w_track
        )
        self.residuals.append(residual)
        if w_effort > 0:
            if self.settings.effort_residual == "control-grav":
                effort = crocoddyl.ResidualModelControlGrav(self.state, nu)
            else:
                effort = crocoddyl.ResidualModelControl(self.state, nu)
            costs.addCost(EFFORT_COST, crocoddyl.CostModelResidual(self.state, effort), w_effort)
        if w_state > 0:
            posture = crocoddyl.ResidualModelState(self.state, self._x_reference.copy(), nu)
            costs.addCost(STATE_COST, crocoddyl.CostModelResidual(self.state, posture), w_state)
            self.state_residuals.append(posture)
        dam = crocoddyl.DifferentialActionModelFreeFwdDynamics(self.state, self.actuation, costs)
        if self.settings.integrator == "euler":
            return crocoddyl.IntegratedActionModelEuler(dam, dt)
        return crocoddyl.IntegratedActionModelRK(dam, crocoddyl.RKType.four, dt)

    def set_references(self, references: np.ndarray) -> None:
        """TCP references of the N running nodes and the terminal node [m], shape (N+1, 3)."""
        for residual, reference in zip(self.residuals, references):
            residual.reference = reference

    def set_state_reference(self, x_reference: np.ndarray) -> None:
        """Target state x_s of the state regularisation, shape (nq + nv,)."""
        self._x_reference = np.array(x_reference, dtype=float)
        for residual in self.state_residuals:
            residual.reference = self._x_reference.copy()

    def solve(
        self, x0: np.ndarray, xs: list[np.ndarray], us: list[np.ndarray], iterations: int
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Run FDDP (Box-FDDP with limits) from the guess (xs, us) with the initial state x0.

        Returns:
            (xs, us, K): states (N+1, 2f), controls (N, m) and feedback gains (N, m, 2f) of
            the solver's last iterate (``u = u_k - K_k (x - x_k)``).
        """
        self.problem.x0 = x0
        self.solver.solve(xs, us, iterations, False)
        return np.array(self.solver.xs), np.array(self.solver.us), np.array(self.solver.K)

    @property
    def cost(self) -> float:
        """Cost of the last iterate (Crocoddyl's, i.e. our horizon integral)."""
        return float(self.solver.cost)

    @property
    def stop(self) -> float:
        """FDDP's stopping criterion at the last iterate."""
        return float(self.solver.stop)
