"""The plan of one multi-segment section: K linked segment solutions (design doc).

:class:`SectionSolver` (and :func:`solve_multisegment`, one call of it) linearises every
segment at its point (one stacked Pinocchio pass for all K,
:mod:`~predictive_control.stacked_model`), forms each segment's Euler-Lagrange system,
propagates it with one augmented matrix exponential (Van Loan) and solves the junction
system; the resulting :class:`MultiSegmentPlan` evaluates the optimal motion anywhere in
the section and checks its own residuals.

Two implementations of the same equations: ``solver="compiled"`` (default) runs the
algebra in the kernels of :mod:`~predictive_control.segment_kernels` (~0.2 ms a section
at K = 16 on the 3DoF arm, after the ~0.05 ms Pinocchio pass); ``"banded"`` and
``"dense"`` use the numpy modules :mod:`~predictive_control.linearisation`,
:mod:`~predictive_control.euler_lagrange` and :mod:`~predictive_control.block_system` (the
readable reference; also the only path of the torque-rate variant). Both share the
Pinocchio pass.
"""

from __future__ import annotations

import math
from functools import cached_property
from typing import TYPE_CHECKING

import numpy as np
import scipy.linalg as sla

from ..compiled import warn_if_compiling
from ..errors import SingularSystemError
from ..model.dynamics import PartitionedDynamics
from ..problem.euler_lagrange import EulerLagrangeSystem, StateLayout
from ..problem.linearisation import deviations, linearise_segments, stack_points
from ..problem.torque_rate import TorqueRateSystem
from ..task.tracking_task import TrackingTask
from . import kernels as kernels
from .junction_system import JunctionSystem, assemble

if TYPE_CHECKING:
    from ..control.multisegment import MultiSegmentSettings

SOLVERS = ("compiled", "banded", "dense")


COMPILED_MAX_SIZE = 48
"""Largest augmented state size nz + n solved by the compiled kernels; above it the numpy
path (BLAS-backed exponentials and banded LU) is as fast or faster (planar chains with
alternating passive joints: f = 9, size 47: 15.0 vs 15.0 ms; f = 12, size 63: 21.7 vs
16.6 ms per section)."""


class MultiSegmentPlan:
    """The optimal motion of one section, K segments; evaluate at any s in [0, H].

    Attributes:
        augmented: [[A_k, P_k], [0, D]] per segment, shape (K, nz + n, nz + n).
        flow: e^{h [[A_k, P_k], [0, D]]} applied to [I; 0] and to [0; phi(0)] per segment,
            shape (K, nz + n, nz + 1): w_k(h) = flow[k, :, :nz] z_k(0) + flow[k, :, nz].
        starts: Augmented start states w_k(0) = [z_k(0); phi(0)], shape (K, nz + n).
        segment_s: Segment length h [s].
        q_start: Configuration y is measured from (section start), shape (nq,).
        layout: Index slices of z.
        coefficients: (alpha_E, beta_E, gamma_E, P_E) of Eq. (26) per segment.
        basis: The basis on one segment.
        balance: Balancing diagonal of the exponentials (powers of two), shape (nz + n,).
        torque_rows: Rows of E holding w_tau * tau.
    """

    def __init__(
        self,
        augmented: np.ndarray,
        flow: np.ndarray,
        starts: np.ndarray,
        segment_s: float,
        q_start: np.ndarray,
        layout,
        coefficients: tuple[np.ndarray, ...],
        basis,
        balance: np.ndarray,
        torque_rows: slice,
        reference=None,
    ):
        self.augmented = augmented
        self.flow = flow
        self.starts = starts
        self.segment_s = segment_s
        self.q_start = q_start
        self.layout = layout
        self.coefficients = coefficients
        self.basis = basis
        self.balance = balance
        self.torque_rows = torque_rows
        self.nz = layout.size
        self._reference = reference
        self._step_cache: dict[float, list[np.ndarray]] = {}
        self.states_at: dict[float, np.ndarray] = {}
        """w_k(sigma) of every segment at some local times sigma [s] (from the series of
        the flows), shape (K, nz + n) each."""
        self.consistency_gap = math.nan
        """max_k |y_plan(middle of segment k) - y_k| [rad]: how far the plan strays from
        the points its linear models were built at (tangent space)."""

    @cached_property
    def reference(self) -> ReferenceSolve:
        """The same section by the numpy modules (for residual checks and tests)."""
        ref = self._reference
        return ref() if callable(ref) else ref

    @property
    def system(self):
        """Euler-Lagrange systems of all segments (numpy reference, leading axis K)."""
        return self.reference.system

    @property
    def junction(self) -> JunctionSystem:
        """The junction system, assembled densely by the reference path."""
        return self.reference.junction

    @property
    def terminal(self):
        """(R_t, c_t) of the terminal cost's gradient in the end condition, or None."""
        return self.reference.terminal

    @property
    def solution(self) -> np.ndarray:
        """This plan's segment start states Z, shape (K nz,)."""
        return self.starts[:, : self.nz].ravel()

    @property
    def n_segments(self) -> int:
        """K."""
        return self.starts.shape[0]

    @property
    def horizon_s(self) -> float:
        """H [s]."""
        return self.segment_s * self.n_segments

    def locate(self, s: float) -> tuple[int, float]:
        """Segment index and local time of section time s."""
        k = min(max(int(s // self.segment_s), 0), self.n_segments - 1)
        return k, s - k * self.segment_s

    def ends(self) -> np.ndarray:
        """Augmented states at the segment ends w_k(h), shape (K, nz + n)."""
        nz = self.nz
        return (
            np.einsum("kij,kj->ki", self.flow[:, :, :nz], self.starts[:, :nz]) + self.flow[:, :, nz]
        )

    def states_in_segments(self, sigma: float) -> np.ndarray:
        """z_k(sigma) of every segment for one local time sigma in [0, h], shape (K, nz)."""
        K, nz = self.n_segments, self.nz
        for s, W in self.states_at.items():
            if abs(s - sigma) <= 1e-12 * self.segment_s:
                return W[:, :nz]
        w = kernels.states_in_segments(self.augmented, self.starts, np.full(K, sigma), self.balance)
        return w[:, : self.nz]

    def state(self, s: float) -> np.ndarray:
        """z(s)."""
        return self.states(np.array([s]))[0]

    def states(self, s: np.ndarray) -> np.ndarray:
        """z at several section times, shape (N, nz)."""
        s = np.atleast_1d(np.asarray(s, dtype=float))
        loc = [self.locate(x) for x in s]
        ks = np.array([k for k, _ in loc], dtype=np.int64)
        sig = np.array([x for _, x in loc])
        w = kernels.states_in_segments(self.augmented[ks], self.starts[ks], sig, self.balance)
        return w[:, : self.nz]

    def state_near_start(self, s: float, step: float) -> np.ndarray:
        """z(s) for s = j * step inside segment 0 by cached propagation (plant path)."""
        j = s / step
        jr = round(j)
        if abs(j - jr) > 1e-6 or jr < 0 or (jr * step) > self.segment_s + 1e-12:
            return self.state(s)
        states = self._step_cache.setdefault(step, [self.starts[0]])
        while len(states) <= jr:
            states.append(kernels.propagate(self.augmented[0], states[-1], step, self.balance))
        return states[jr][: self.nz]

    def motion(self, s: float, step: float | None = None) -> tuple[np.ndarray, ...]:
        """(y, y', y'') of the planned motion at section time s."""
        z = self.state(s) if step is None else self.state_near_start(s, step)
        lay = self.layout
        return z[lay.y0], z[lay.y1], z[lay.y2]

    def error_vector(self, s: float, z: np.ndarray) -> np.ndarray:
        """E (Eq. (26)) of the segment holding s, at state z."""
        k, sigma = self.locate(s)
        aE, bE, cE, PE = (c[k] for c in self.coefficients)
        lay = self.layout
        phi = self.basis.values(sigma)
        return aE @ z[lay.y2] + bE @ z[lay.y1] + cE @ z[lay.y0] + PE @ phi

    def residuals(self) -> dict[str, float]:
        """Relative residuals of this plan in the reference system's equations.

        Returns:
            ``system``: |A Z - b| / |b| of the junction system; ``ode``: max relative
            residual of z' = A_k z + P_k phi at interior points (central differences);
            ``corners``: max jump of the continuity quantities at junctions relative to
            their size; ``end``: the final conditions at s = H relative to their terms'
            size; ``constraint``: the per-segment end conditions relative to their terms.
        """
        J = self.junction
        res_sys = np.linalg.norm(J.A @ self.solution - J.b) / max(np.linalg.norm(J.b), 1e-300)
        h, nz, K = self.segment_s, self.nz, self.n_segments
        basis, system = self.basis, self.system
        ode = 0.0
        for k in range(K):
            for sigma in (0.3 * h, 0.7 * h):
                s = k * h + sigma
                eps = 1e-4 * h
                z = self.state(s)
                dz = (self.state(s + eps) - self.state(s - eps)) / (2 * eps)
                rhs = system.A_fof[k] @ z + system.P_fof[k] @ basis.values(sigma)
                ode = max(ode, np.linalg.norm(dz - rhs) / max(np.linalg.norm(rhs), 1e-12))
        rows = system.boundary_rows()
        ends = self.ends()[:, :nz]
        phi0, phih = basis.values(0.0), basis.values(h)
        corners, end, g_max = 0.0, 0.0, 0.0
        for k in range(K):
            vals = {key: rows.R[key][k] @ ends[k] + rows.C[key][k] @ phih for key in rows.R}
            for key in system.end_keys:
                scale = np.linalg.norm(np.abs(rows.R[key][k]) @ np.abs(ends[k])) + 1e-12
                g_max = max(g_max, np.linalg.norm(vals[key]) / scale)
            if k + 1 < K:
                z0 = self.starts[k + 1, :nz]
                for key in system.continuity_keys:
                    other = rows.R[key][k + 1] @ z0 + rows.C[key][k + 1] @ phi0
                    scale = np.linalg.norm(vals[key]) + np.linalg.norm(other) + 1e-12
                    corners = max(corners, np.linalg.norm(vals[key] - other) / scale)
            else:
                if self.terminal is not None:  # p0 + dPhi/dy = 0 at s = H
                    vals["p0"] = vals["p0"] + self.terminal[0] @ ends[k] + self.terminal[1]
                # Relative to the largest term of the end conditions: a quantity that is
                # itself ~0 there (e.g. tau' under a rate penalty) has no scale of its own.
                keys = system.final_keys
                scale = max(
                    np.linalg.norm(np.abs(rows.R[key][k]) @ np.abs(ends[k])) for key in keys
                )
                for key in keys:
                    end = max(end, np.linalg.norm(vals[key]) / (scale + 1e-12))
        return {
            "system": float(res_sys),
            "ode": float(ode),
            "corners": float(corners),
            "end": float(end),
            "constraint": float(g_max),
        }


class ReferenceSolve:
    """One section by the numpy modules: linearised problems, systems, junction system.

    Attributes:
        problems: Stacked linearised problems (leading axis K).
        system: Their Euler-Lagrange (or torque-rate) systems.
        junction: The assembled junction system.
        terminal: (R_t, c_t) of the terminal cost's gradient, or None.
    """

    def __init__(self, dynamics, task, settings, t, q, v, points, tau_start=None):
        K, h = settings.segments, settings.segment_s
        basis = settings.basis.on(h)
        self.problems = problems = linearise_segments(
            dynamics, task, settings.weights, q, points, t, basis, np.arange(K) * h
        )
        if settings.w_torque_rate > 0:
            self.system = TorqueRateSystem(
                problems, dynamics.robot.H, settings.w_tau, settings.w_torque_rate, task.dim
            )
        else:
            self.system = EulerLagrangeSystem(problems, time_s=t)
        system = self.system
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
        if settings.terminal_weight_s > 0:
            l, w = task.dim, 2.0 * settings.terminal_weight_s
            gam_r, P_r = problems.gamma_E[K - 1, :l], problems.P_E[K - 1, :l]
            self.terminal = (
                w * gam_r.T @ gam_r @ rows.R["y"][K - 1],
                w * gam_r.T @ P_r @ phih,
            )
        self.junction = assemble(start_rows, system, self.transition, phi0, phih, self.terminal)
        self.basis, self.phi0 = basis, phi0


class SectionSolver:
    """Plans the sections of one controller: what every section shares (basis, torque
    map, fit times, kernel arguments) is prepared once, so that a section costs its
    Pinocchio pass, the reference samples and one compiled call.

    Args:
        dynamics: Partitioned dynamics.
        task: Tracking task.
        settings: Controller settings.
        solver: "compiled" (default; "banded" for states larger than
            :data:`COMPILED_MAX_SIZE`), "banded" or "dense" (numpy reference; the
            torque-rate variant always uses "banded").
    """

    def __init__(self, dynamics, task, settings, solver: str = "compiled"):
        if solver not in SOLVERS:
            raise ValueError(f"solver must be one of {SOLVERS}, not {solver!r}")
        size = 4 * dynamics.nv + 2 * dynamics.n_constraints + settings.basis.size
        if solver == "compiled" and (size > COMPILED_MAX_SIZE or settings.w_torque_rate > 0):
            solver = "banded"
        self.dynamics, self.task, self.settings, self.solver = dynamics, task, settings, solver
        K, h = settings.segments, settings.segment_s
        self.basis = basis = settings.basis.on(h)
        self.frame_id = task.frame(dynamics)
        self._fit_offsets = ((np.arange(K) * h)[:, None] + basis.fit_times[None, :]).ravel()
        self._sigmas = [s for s in (0.5 * h, 0.5 * h + settings.dt_apply_s) if s <= h]
        self._thetas = np.array(self._sigmas) / h
        self._axes = np.asarray(task.axes, dtype=np.int64)
        self.layout = StateLayout(dynamics.nv, dynamics.T_u.shape[0])
        self._torque_rows = slice(task.dim, task.dim + dynamics.torque_map.shape[0])
        self._constants = (
            float(settings.w_r), float(settings.w_tau), basis.fit_matrix,
            basis.constant_coefficients, basis.D, h, basis.at_start, basis.at_end,
        )  # fmt: skip

    def solve(self, t, q, v, points, tau_start=None) -> MultiSegmentPlan:
        """Plan one section from the measured state with given linearisation points.

        Args:
            t: Section start time [s].
            q: Measured configuration (section start), shape (nq,).
            v: Measured velocity, shape (f,).
            points: Linearisation point (q_k, q'_k, q''_k) of each segment: a list of
                tuples or a tuple of arrays (Q, V, A) of shapes (K, nq), (K, f), (K, f).
            tau_start: With a torque-rate penalty: the torque applied just before the
                section [N m], which the plan starts from (torque continuity); default 0.
        """
        dynamics, task, settings = self.dynamics, self.task, self.settings
        if self.solver != "compiled":
            return _solve_reference(
                dynamics, task, settings, t, q, v, points, self.solver, tau_start
            )
        warn_if_compiling()
        Q, V, Acc = stack_points(points)
        Dq, Dv, M, ID, R, J = dynamics.linearise_many(Q, V, Acc, self.frame_id)
        K, n_fit = Q.shape[0], self.basis.fit_times.size
        r_d = np.asarray(task.trajectory.position(t + self._fit_offsets)).reshape(K, n_fit, -1)
        Y = deviations(dynamics.model, q, Q)
        w_r, w_tau, fit, ones, D, h, phi0, phih = self._constants
        status, bad, aug, flow, starts, states, balance, aE, bE, cE, PE, gap = (
            kernels.plan_section(
                Dq, Dv, M, ID, R, J, self._axes, Y, V, Acc, dynamics.torque_map,
                dynamics.T_u, w_r, w_tau, r_d, fit, ones, D, h, phi0, phih,
                np.asarray(v, dtype=float), 2.0 * settings.terminal_weight_s, self._thetas,
            )
        )  # fmt: skip
        if status == kernels.SINGULAR_KKT:
            raise SingularSystemError(
                f"A_z,ho (Eq. (36)) of segment {bad} is singular",
                time_s=t,
                hint="check that M_u has full row rank and that w_tau > 0",
            )
        if status != kernels.OK:
            raise SingularSystemError(
                "the multi-segment junction system is singular or gave a non-finite solution",
                time_s=t,
                hint="use fewer segments or a longer application interval",
            )

        def reference() -> ReferenceSolve:
            return ReferenceSolve(dynamics, task, settings, t, q, v, (Q, V, Acc))

        plan = MultiSegmentPlan(
            aug, flow, starts, h, q, self.layout, (aE, bE, cE, PE), self.basis, balance,
            self._torque_rows, reference,
        )  # fmt: skip
        plan.states_at = dict(zip(self._sigmas, states))
        plan.consistency_gap = gap
        return plan


def solve_multisegment(
    dynamics: PartitionedDynamics,
    task: TrackingTask,
    settings: MultiSegmentSettings,
    t: float,
    q: np.ndarray,
    v: np.ndarray,
    points,
    solver: str = "compiled",
    tau_start: np.ndarray | None = None,
) -> MultiSegmentPlan:
    """Plan one section from the measured state with given linearisation points (one
    :meth:`SectionSolver.solve`; see there for the arguments)."""
    return SectionSolver(dynamics, task, settings, solver).solve(t, q, v, points, tau_start)


def _solve_reference(dynamics, task, settings, t, q, v, points, solver, tau_start):
    ref = ReferenceSolve(dynamics, task, settings, t, q, v, points, tau_start)
    Z = ref.junction.solve_dense() if solver == "dense" else ref.junction.solve_banded(t)
    K, nz = settings.segments, ref.system.layout.size
    starts = np.hstack([Z.reshape(K, nz), np.repeat(ref.phi0[None, :], K, axis=0)])
    pb, T = ref.problems, ref.transition
    flow = np.concatenate([T[:, :, :nz], T[:, :, nz:] @ ref.phi0[:, None]], axis=2)
    h = settings.segment_s
    mid = np.einsum("kij,kj->ki", ref.half_step, starts)
    states_at = {0.5 * h: mid}
    if settings.dt_apply_s <= 0.5 * h:  # the next section's points: dt_a past the middle
        late = sla.expm(settings.dt_apply_s * ref.augmented)
        states_at[0.5 * h + settings.dt_apply_s] = np.einsum("kij,kj->ki", late, mid)
    plan = MultiSegmentPlan(
        ref.augmented,
        flow,
        starts,
        settings.segment_s,
        q,
        ref.system.layout,
        (pb.alpha_E, pb.beta_E, pb.gamma_E, pb.P_E),
        ref.basis,
        ref.balance,
        pb.torque_rows,
        ref,
    )
    plan.states_at = states_at
    Y = deviations(dynamics.model, q, stack_points(points)[0])
    plan.consistency_gap = float(np.max(np.abs(mid[:, ref.system.layout.y0] - Y)))
    return plan
