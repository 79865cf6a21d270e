"""The paper's section problem solved by the compiled multi-segment kernels.

The paper's method linearises E and g once per section, at the measured state, and fits
the reference on a basis over the whole horizon [0, H] (Eqs. (20)-(27)). That problem is
the multi-segment problem with one segment; but one segment's exponential e^{H A} grows
like e^{rho(H A)} (e^{20} on the 4DoF benchmark arm), and the boundary conditions written
on it are numerically singular (their condition number reaches 1e20: the plan's start
jerk is then a few per cent off the closed form's, which anchors the growing modes at the
end, :mod:`~predictive_control.solvers.homogeneous_solution`).

So the horizon is cut into n sub-intervals of the same problem: every sub-interval has
the one linearisation, and its forcing is the horizon's basis moved to its start,
``P_k = P e^{k h D}`` (phi(kh + s) = e^{kh D} phi(s), since phi' = D phi), so that the
multi-segment kernels (:func:`~predictive_control.solvers.compiled.plan_section`) solve
exactly the paper's problem, with the corner conditions of
:mod:`~predictive_control.solvers.compiled.junction` as continuity inside one smooth
solution. Each sub-interval's exponential then grows by e^{rho(H A) / n} only.
"""

from __future__ import annotations

import numpy as np
import scipy.linalg as sla

from ..compiled import jit
from ..errors import SettingsError, SingularSystemError
from ..model.dynamics import PartitionedDynamics
from ..problem.basis import BasisOnInterval
from ..problem.costs import SectionCost
from ..problem.euler_lagrange import StateLayout
from ..problem.linearisation import LinearisedProblem, SectionArrays, SectionLinearisation
from ..task.tracking_task import TrackingTask
from . import compiled as kernels
from .multisegment_plan import MultiSegmentPlan, TorqueModel

DEFAULT_SUBINTERVALS = 4
"""Sub-intervals of the horizon: on the 4DoF arm (rho(H A) ~ 20 at H = 0.4 s) each grows
by e^5, and the plan agrees with the closed form to ~1e-9 m in the closed loop."""


class OneLinearisationSolver:
    """Plans the paper's sections (one linearisation at the measured state, the basis on
    the whole horizon, no terminal cost) with the compiled kernels on sub-intervals.

    Args:
        dynamics: Partitioned dynamics.
        task: Tracking task.
        cost: The section cost (without terminal weight).
        basis: The basis on the horizon [0, H].
        subintervals: Number n of sub-intervals of the horizon.
        torque_model: Give every plan the linear model of its torque.
    """

    def __init__(
        self,
        dynamics: PartitionedDynamics,
        task: TrackingTask,
        cost: SectionCost,
        basis: BasisOnInterval,
        subintervals: int = DEFAULT_SUBINTERVALS,
        torque_model: bool = False,
    ):
        if not (isinstance(subintervals, int) and subintervals >= 1):
            raise SettingsError("subintervals", subintervals, "an integer >= 1")
        if cost.weights.terminal_weight_s != 0:
            raise SettingsError(
                "terminal_weight_s", cost.weights.terminal_weight_s, "the paper's end is free"
            )
        self.dynamics, self.basis, self.cost = dynamics, basis, cost
        self.linearisation = SectionLinearisation(dynamics, task, cost, basis, 1)
        n = self.n = subintervals
        self.h = h = basis.length / n
        shifts = np.array([sla.expm(k * h * basis.D) for k in range(n)])
        self._shifts = np.ascontiguousarray(shifts)  # P_k = P e^{khD}
        self._segment = (
            np.ascontiguousarray(basis.D), h, basis.values(0.0), basis.values(h)
        )  # fmt: skip
        self._thetas = np.zeros(0)
        self._phi_starts = np.array([basis.values(k * h) for k in range(n)])
        self.layout = StateLayout(dynamics.nv, dynamics.n_constraints)
        self.torque_model = torque_model
        self._torque_map = np.ascontiguousarray(dynamics.torque_map)

    def sub_arrays(self, arrays: SectionArrays) -> SectionArrays:
        """The one segment's coefficients on the n sub-intervals (P_k = P e^{khD})."""
        return SectionArrays(*_subdivide(arrays, self._shifts))

    def solve(self, t, q, v, a, **terms) -> MultiSegmentPlan:
        """Plan one section from the measured state (q, q', q'') at t [s].

        Args:
            t: Section start [s]; q, v, a: the measured state, shapes (nq,), (f,), (f,).
            terms: Per-section data of the cost terms (``posture_offset``).
        """
        points = (q[None, :], v[None, :], a[None, :])
        one, lin = self.linearisation.arrays(t, q, points, **terms)
        arrays = self.sub_arrays(one)
        D, h, phi0, phih = self._segment
        Y = np.ascontiguousarray(np.repeat(lin.Y, self.n, axis=0))
        out = kernels.plan_section(
            arrays, kernels.SegmentData(D, h, phi0, phih, v, self._thetas, Y, self._phi_starts)
        )
        if out.status == kernels.SINGULAR_KKT:
            raise SingularSystemError(
                "A_z,ho (Eq. (36)) is singular",
                time_s=t,
                hint="check that M_u has full row rank and that w_tau > 0",
            )
        if out.status != kernels.OK:
            raise SingularSystemError(
                "the section's boundary conditions are singular or gave a non-finite solution",
                time_s=t,
                hint="shorten the horizon or change the weights/basis",
            )
        model = None
        if self.torque_model:
            M, Dv, Dq = (np.repeat(x, self.n, axis=0) for x in (lin.M, lin.Dv, lin.Dq))
            model = TorqueModel(self._torque_map, M, Dv, Dq, arrays.id_const)
        return MultiSegmentPlan(
            augmented=out.aug, flow=out.flow, starts=out.starts, segment_s=h, q_start=q,
            layout=self.layout, coefficients=(arrays.aE, arrays.bE, arrays.cE, arrays.PE),
            basis=self.basis, balance=out.balance, torque_rows=self.linearisation.rows["effort"],
            reference=lambda: self.reference(t, arrays, lin, v), states_at={},
            consistency_gap=out.gap, torque_model=model,
        )  # fmt: skip

    def reference(self, t, arrays: SectionArrays, lin, v):
        """The same sub-intervals by the numpy modules (for residual checks and tests)."""
        from .reference import ReferenceSolve

        section = self.linearisation
        n = self.n

        def tile(x):
            return np.repeat(x, n, axis=0)

        problem = LinearisedProblem(
            alpha_E=arrays.aE, beta_E=arrays.bE, gamma_E=arrays.cE, P_E=arrays.PE,
            alpha_g=arrays.ag, beta_g=arrays.bg, gamma_g=arrays.cg, P_g=arrays.Pg,
            basis=self.basis, rows=section.rows, E_offset=arrays.E_const,
            g_offset=arrays.g_const, w_r=float(self.cost.weights.w_r), t_start=t,
            trajectory=section.task.trajectory, s_offsets=np.arange(n) * self.h,
            mass=tile(lin.M), d_dv=tile(lin.Dv), d_dq=tile(lin.Dq), id_const=arrays.id_const,
            terminal_c=arrays.terminal_c, terminal_P=arrays.terminal_P, points_y=tile(lin.Y),
        )  # fmt: skip
        return ReferenceSolve(problem, self.dynamics, _SubSettings(self.h), v)


@jit
def _subdivide(arrays, shifts):
    """:meth:`OneLinearisationSolver.sub_arrays`' compiled body (a plain tuple)."""
    n = shifts.shape[0]
    _, nE, f = arrays.aE.shape
    p, m = arrays.ag.shape[1], arrays.PE.shape[2]
    aE, bE, cE = np.empty((n, nE, f)), np.empty((n, nE, f)), np.empty((n, nE, f))
    ag, bg, cg = np.empty((n, p, f)), np.empty((n, p, f)), np.empty((n, p, f))
    PE, Pg = np.empty((n, nE, m)), np.empty((n, p, m))
    E_const, g_const, id_const = np.empty((n, nE)), np.empty((n, p)), np.empty((n, f))
    for k in range(n):
        aE[k], bE[k], cE[k] = arrays.aE[0], arrays.bE[0], arrays.cE[0]
        ag[k], bg[k], cg[k] = arrays.ag[0], arrays.bg[0], arrays.cg[0]
        PE[k] = arrays.PE[0] @ shifts[k]
        Pg[k] = arrays.Pg[0] @ shifts[k]
        E_const[k], g_const[k] = arrays.E_const[0], arrays.g_const[0]
        id_const[k] = arrays.id_const[0]
    terminal_c = np.zeros_like(arrays.terminal_c)
    terminal_P = np.zeros_like(arrays.terminal_P)
    return aE, bE, cE, PE, ag, bg, cg, Pg, E_const, g_const, id_const, terminal_c, terminal_P


class _SubSettings:
    """The few settings :class:`~predictive_control.solvers.reference.ReferenceSolve` reads."""

    w_torque_rate = 0.0

    def __init__(self, h: float):
        self.segment_s = h
