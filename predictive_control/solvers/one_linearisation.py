"""The paper's section problem solved by the compiled multi-segment kernels.

The paper's method linearises E and g once per section, at the measured state, and fits
the reference on a basis over the whole horizon [0, H] (Eqs. (20)-(27)). That problem is
the multi-segment problem with one segment; but one segment's exponential e^{H A} grows
like e^{rho(H A)} (e^{20} on the 4DoF benchmark arm), and the boundary conditions written
on it are numerically singular (their condition number reaches 1e20: the plan's start
jerk is then a few per cent off the closed form's, which anchors the growing modes at the
end, :mod:`~predictive_control.solvers.homogeneous_solution`).

So the horizon is cut into n sub-intervals of the same problem (n doubles while a
sub-interval's exponential grows by more than :data:`GROWTH_MAX`, and halves again while
twice as long ones would stay below it): every sub-interval has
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

from ..compiled import jit, register_warm_up
from ..errors import SettingsError, SingularSystemError
from ..model.dynamics import PartitionedDynamics
from ..problem.basis import BasisOnInterval
from ..problem.costs import SectionCost
from ..problem.euler_lagrange import StateLayout
from ..problem.linearisation import (
    CostData,
    LinearisedProblem,
    PointModels,
    SectionArrays,
    SectionLinearisation,
    _linear_models,
    linear_models,
)
from ..task.tracking_task import TrackingTask
from . import compiled as kernels
from .compiled.section import _plan_section
from .multisegment_plan import MultiSegmentPlan, TorqueModel

DEFAULT_SUBINTERVALS = 2
"""Sub-intervals of the horizon to start from."""

GROWTH_MAX = 1e6
"""Most growth of one sub-interval's exponential (largest entry of the unit columns'
flow in balanced coordinates). Measured on the 4DoF arm at H = 0.4 s: 1e10 on the whole
horizon (the plan's start jerk a few per cent off the closed form's), 2e5 on halves (the
closed loop's TCP within 1e-10 m of the closed form's), 1e3 on quarters (3e-12 m); the
Panda with two passive joints: 3e12, 3e6, 2e3."""

_GROWTH_HALVE = float(np.sqrt(GROWTH_MAX))
"""Growth below which twice as long sub-intervals stay below :data:`GROWTH_MAX`."""

MAX_SUBINTERVALS = 64
"""Most sub-intervals (the growth test stops there)."""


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
        self.least = subintervals
        self.n = subintervals
        """The sub-intervals of the last section."""
        self._splits: dict[int, tuple] = {}
        self._thetas = np.zeros(0)
        self._D, self._phi0 = np.ascontiguousarray(basis.D), basis.values(0.0)
        self._growth = np.inf
        self.layout = StateLayout(dynamics.nv, dynamics.n_constraints)
        self.torque_model = torque_model
        self._torque_map = np.ascontiguousarray(dynamics.torque_map)
        self._no_force = np.zeros(dynamics.nv)

    def split(self, n: int) -> tuple:
        """(h, phi(h), P shifts e^{khD} (n, n_b, n_b), phi(kh) (n, n_b), zero points) of n
        sub-intervals."""
        split = self._splits.get(n)
        if split is None:
            basis = self.basis
            h = basis.length / n
            shifts = np.ascontiguousarray([sla.expm(k * h * basis.D) for k in range(n)])
            starts = np.array([basis.values(k * h) for k in range(n)])
            split = (h, basis.values(h), shifts, starts, np.zeros((n, self.dynamics.nv)))
            self._splits[n] = split
        return split

    def sub_arrays(self, arrays: SectionArrays, n: int | None = None) -> SectionArrays:
        """The one segment's coefficients on n sub-intervals (P_k = P e^{khD}; default
        those of the last section)."""
        return SectionArrays(*_subdivide(arrays, self.split(n or self.n)[2]))

    def solve(self, t, q, v, a, **terms) -> MultiSegmentPlan:
        """Plan one section from the measured state (q, q', q'') at t [s].

        Args:
            t: Section start [s]; q, v, a: the measured state, shapes (nq,), (f,), (f,).
            terms: Per-section data of the cost terms (``posture_offset``) and the
                disturbance estimate (``disturbance``), as
                :meth:`~predictive_control.problem.linearisation.SectionLinearisation.arrays`
                takes them.
        """
        points = (q.reshape(1, -1), v.reshape(1, -1), a.reshape(1, -1))
        section = self.linearisation
        disturbance = terms.pop("disturbance", None)  # (terms: this call's own dict)
        lin = section.point_models(q, points)
        cost = section.cost_data(t, **terms)
        # (The estimate is subtracted from ID in the kernel, as SectionLinearisation.arrays
        # does; a zero one changes no bit.)
        force = self._no_force if disturbance is None else disturbance
        n = self.n
        if n > self.least and self._growth < _GROWTH_HALVE:
            n //= 2  # twice as long sub-intervals stay below the growth limit
        lin_t, cost_t = tuple(lin), tuple(cost)  # (plain tuples: cheaper to pass)
        while True:
            h, phih, shifts, phi_starts, no_points = self.split(n)
            # (no mid-segment states: the points' deviations Y are not read)
            seg = (self._D, h, self._phi0, phih, v, self._thetas, no_points, phi_starts)
            # One compiled call: coefficients, their sub-intervals, the section's plan.
            out = _plan(lin_t, cost_t, force, seg, shifts)
            status, aug, flow, starts, d, gap, growth, aE, bE, cE, PE, id_const = out
            if status != kernels.OK or n >= MAX_SUBINTERVALS:
                break
            self._growth = growth
            if growth <= GROWTH_MAX:
                break
            n *= 2
        self.n = n
        if status == kernels.SINGULAR_KKT:
            raise SingularSystemError(
                "A_z,ho (Eq. (36)) is singular",
                time_s=t,
                hint="check that M_u has full row rank and that w_tau > 0",
            )
        if status != kernels.OK:
            raise SingularSystemError(
                "the section's boundary conditions are singular or gave a non-finite solution",
                time_s=t,
                hint="shorten the horizon or change the weights/basis",
            )
        model = None
        if self.torque_model:
            M, Dv, Dq = (np.repeat(x, n, axis=0) for x in (lin.M, lin.Dv, lin.Dq))
            model = TorqueModel(self._torque_map, M, Dv, Dq, id_const)

        def reference():
            cost = section.cost_data(t, **terms)
            lin_d = lin if disturbance is None else lin._replace(ID=lin.ID - disturbance[None, :])
            return self.reference(t, self.sub_arrays(linear_models(lin_d, cost), n), lin_d, v, n)

        return MultiSegmentPlan(
            augmented=aug, flow=flow, starts=starts, segment_s=h, q_start=q,
            layout=self.layout, coefficients=(aE, bE, cE, PE), basis=self.basis, balance=d,
            torque_rows=section.rows["effort"], reference=reference, states_at={},
            consistency_gap=gap, torque_model=model,
        )  # fmt: skip

    def reference(self, t, arrays: SectionArrays, lin, v, n: int):
        """The same n sub-intervals by the numpy modules (residual checks and tests)."""
        from .reference import ReferenceSolve

        section = self.linearisation
        h = self.basis.length / n

        def tile(x):
            return np.repeat(x, n, axis=0)

        problem = LinearisedProblem(
            alpha_E=arrays.alpha_E, beta_E=arrays.beta_E, gamma_E=arrays.gamma_E, P_E=arrays.P_E,
            alpha_g=arrays.alpha_g, beta_g=arrays.beta_g, gamma_g=arrays.gamma_g, P_g=arrays.P_g,
            basis=self.basis, rows=section.rows, E_offset=arrays.E_const,
            g_offset=arrays.g_const, w_r=float(self.cost.weights.w_r), t_start=t,
            trajectory=section.task.trajectory, s_offsets=np.arange(n) * h,
            mass=tile(lin.M), d_dv=tile(lin.Dv), d_dq=tile(lin.Dq), id_const=arrays.id_const,
            terminal_c=arrays.terminal_c, terminal_P=arrays.terminal_P, points_y=tile(lin.Y),
        )  # fmt: skip
        return ReferenceSolve(problem, self.dynamics, _SubSettings(h), v)


@jit
def _growth(flow, d):
    """Largest entry of the unit columns' flows in balanced coordinates."""
    K, W = flow.shape[0], flow.shape[2]
    nz = W - 1
    big = 0.0
    for k in range(K):
        for i in range(nz):
            for j in range(nz):
                big = max(big, abs(flow[k, i, j]) * d[j] / d[i])
    return big


@jit
def _plan(lin, cost, force, seg, shifts):
    """The coefficients (:func:`~predictive_control.problem.linearisation.linear_models`),
    their sub-intervals (:func:`_subdivide`) and the plan
    (:func:`~predictive_control.solvers.compiled.plan_section`) in one compiled call.

    Args:
        lin, cost, seg: The fields of :class:`PointModels`, :class:`CostData` and
            :class:`~predictive_control.solvers.compiled.SegmentData` as plain tuples (a
            named tuple argument costs numba a Python-level type check per call).
        force: The disturbance estimate d, subtracted from ID (M q'' + h - d) [N m], (f,).
        shifts: e^{khD} of the sub-intervals, (n, n_b, n_b).

    Returns:
        A plain tuple: status, the plan's aug, flow, starts and balance, its consistency
        gap, the flows' growth (:func:`_growth`), then a_E, b_E, c_E, P_E and the constant
        of ID of the sub-intervals.
    """
    ID = np.empty_like(lin[3])
    for k in range(ID.shape[0]):
        for i in range(ID.shape[1]):
            ID[k, i] = lin[3][k, i] - force[i]
    points = PointModels(lin[0], lin[1], lin[2], ID, lin[4], lin[5], lin[6], lin[7], lin[8],
                         lin[9], lin[10])  # fmt: skip
    one = SectionArrays(*_linear_models(points, CostData(*cost)))
    sub = SectionArrays(*_subdivide(one, shifts))
    status, _, aug, flow, starts, _, d, gap = _plan_section(sub, kernels.SegmentData(*seg))
    growth = _growth(flow, d) if status == kernels.OK else np.inf
    return (
        status,
        aug,
        flow,
        starts,
        d,
        gap,
        growth,
        sub.alpha_E,
        sub.beta_E,
        sub.gamma_E,
        sub.P_E,
        sub.id_const,
    )


@jit
def _subdivide(arrays, shifts):
    """:meth:`OneLinearisationSolver.sub_arrays`' compiled body (a plain tuple)."""
    n = shifts.shape[0]
    _, nE, f = arrays.alpha_E.shape
    p, m = arrays.alpha_g.shape[1], arrays.P_E.shape[2]
    aE, bE, cE = np.empty((n, nE, f)), np.empty((n, nE, f)), np.empty((n, nE, f))
    ag, bg, cg = np.empty((n, p, f)), np.empty((n, p, f)), np.empty((n, p, f))
    PE, Pg = np.empty((n, nE, m)), np.empty((n, p, m))
    E_const, g_const, id_const = np.empty((n, nE)), np.empty((n, p)), np.empty((n, f))
    for k in range(n):
        aE[k], bE[k], cE[k] = arrays.alpha_E[0], arrays.beta_E[0], arrays.gamma_E[0]
        ag[k], bg[k], cg[k] = arrays.alpha_g[0], arrays.beta_g[0], arrays.gamma_g[0]
        PE[k] = arrays.P_E[0] @ shifts[k]
        Pg[k] = arrays.P_g[0] @ shifts[k]
        E_const[k], g_const[k] = arrays.E_const[0], arrays.g_const[0]
        id_const[k] = arrays.id_const[0]
    terminal_c = np.zeros_like(arrays.terminal_c)
    terminal_P = np.zeros_like(arrays.terminal_P)
    return aE, bE, cE, PE, ag, bg, cg, Pg, E_const, g_const, id_const, terminal_c, terminal_P


def warm_up() -> None:
    """Load (the first time on a machine: compile) the one compiled call of a section, on
    a small synthetic one-linearisation section (the argument types of a run)."""
    from ..problem.linearisation import synthetic_section

    lin, cost = synthetic_section(1)
    f, n, subintervals = lin.ID.shape[1], cost.ones.shape[0], 2
    D = np.diag(np.arange(1.0, n), -1)
    seg = (D, 0.1, np.ones(n), np.ones(n), np.ones(f), np.zeros(0),
           np.zeros((subintervals, f)), np.ones((subintervals, n)))  # fmt: skip
    shifts = np.tile(np.eye(n), (subintervals, 1, 1))
    locked = np.zeros(f)
    locked.setflags(write=False)
    for force in (np.zeros(f), locked):  # (a zero estimate, or a plan's read-only one)
        _plan(tuple(lin), tuple(cost), force, seg, shifts)
    one = linear_models(lin, cost)
    _subdivide(one, np.tile(np.eye(n), (subintervals, 1, 1)))


class _SubSettings:
    """The few settings :class:`~predictive_control.solvers.reference.ReferenceSolve` reads."""

    w_torque_rate = 0.0

    def __init__(self, h: float):
        self.segment_s = h


register_warm_up(__name__, warm_up)
