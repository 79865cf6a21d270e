"""One multi-segment section by the numpy modules: the reference of the compiled solve.

:class:`ReferenceSolve` forms the Euler-Lagrange (or torque-rate) systems of a section's
coefficients with :mod:`~predictive_control.problem.euler_lagrange`, their exponentials
with scipy's expm, and the junction system with
:mod:`~predictive_control.solvers.junction_system`: slow and obvious, for tests, residual
checks, the torque-rate variant and states too large for the compiled kernels.
"""

from __future__ import annotations

import numpy as np
import scipy.linalg as sla

from ..model.dynamics import PartitionedDynamics
from ..problem.euler_lagrange import EulerLagrangeSystem
from ..problem.linearisation import LinearisedProblem
from ..problem.torque_rate import TorqueRateSystem, state_rows
from . import compiled as kernels
from .junction_system import assemble


def first_order_system(problem: LinearisedProblem, dynamics: PartitionedDynamics, settings):
    """The segments' first-order system z' = A_k z + P_k phi: the Euler-Lagrange system
    (Eqs. (36)-(40)), or the torque-rate variant's when its weight is on."""
    if settings.w_torque_rate > 0:
        return TorqueRateSystem(
            problem,
            dynamics.robot.H,
            settings.w_tau,
            settings.w_torque_rate,
            state_rows(problem.rows),
        )
    return EulerLagrangeSystem(problem, time_s=problem.t_start)


class ReferenceSolve:
    """One section by the numpy modules: systems, exponentials, junction system.

    Args:
        problem: The section's coefficients (leading axis K).
        dynamics: Partitioned dynamics (H, sizes).
        settings: Controller settings (segments, basis, torque-rate weight).
        v: Measured velocity at the section start, shape (f,).
        tau_start: With a torque-rate penalty: the torque the plan starts from.

    Attributes:
        problems: The stacked linearised problems (leading axis K).
        system: Their Euler-Lagrange (or torque-rate) systems.
        junction: The assembled junction system.
        terminal: (R_t, c_t) of the terminal cost's gradient, or None.
    """

    def __init__(
        self,
        problem: LinearisedProblem,
        dynamics: PartitionedDynamics,
        settings,
        v: np.ndarray,
        tau_start: np.ndarray | None = None,
    ):
        self.problems = problem
        h = settings.segment_s
        basis = problem.basis
        self.system = system = first_order_system(problem, dynamics, settings)
        self.augmented = system.augmented()
        self.half_step = sla.expm(0.5 * h * self.augmented)  # mid-segment states too
        self.transition = self.half_step @ self.half_step
        self.balance = kernels.balance(self.augmented[0])
        f = system.layout.f
        phi0, phih = basis.values(0.0), basis.values(h)
        rows = system.boundary_rows()
        start_values = {"y": np.zeros(f), "dy": v}
        if "tau" in system.start_keys:
            start_values["tau"] = np.zeros(dynamics.n_inputs) if tau_start is None else tau_start
        start_rows = (
            np.vstack([rows.R[key][0] for key in system.start_keys]),
            np.concatenate([start_values[key] for key in system.start_keys]),
        )
        self.terminal = None
        c_T, P_T = problem.terminal_c, problem.terminal_P
        if c_T is not None and np.any(c_T != 0):  # gradient of |c y(H) + P phi(h)|^2
            K = problem.alpha_E.shape[0]
            self.terminal = (2.0 * c_T.T @ c_T @ rows.R["y"][K - 1], 2.0 * c_T.T @ P_T @ phih)
        self.junction = assemble(start_rows, system, self.transition, phi0, phih, self.terminal)
        self.basis, self.phi0 = basis, phi0
