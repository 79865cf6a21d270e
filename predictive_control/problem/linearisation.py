"""The linear models of a section: E and g linearised on each segment (paper Eqs. (20)-(27)).

Around a point ``x_k = (q_k, q'_k, q''_k)`` the error vector E (rows of the cost terms of
:mod:`~predictive_control.problem.costs`; Eq. (8) with W of Eq. (9) for the paper's two
terms) and the unactuated rows ``g = M_u q'' + h_u`` (Eq. (3)) are replaced by their
first-order Taylor polynomials (Eqs. (20)-(21)), and the terms that do not multiply the
unknown motion (the reference r_d(t) and the constants) are fitted on the basis phi
(Eqs. (22)-(23)):

    E ~ alpha_E y'' + beta_E y' + gamma_E y + P_E phi(s)     (Eq. (26))
    g ~ alpha_g y'' + beta_g y' + gamma_g y + P_g phi(s)     (Eq. (27))

Coordinates: the linear problem is written in the deviation ``y = q (-) q_ref`` from a
reference configuration (the section start; Pinocchio's ``difference``, i.e. y = q - q_ref
for revolute joints), in the robot's joint (URDF, relative) coordinates. The paper writes
Eqs. (20)-(27) in q itself; the two differ by the constant shift q_ref, absorbed in the
fitted terms, and the shift keeps the numbers small. The local time s is measured from
each segment's start.

One Pinocchio pass gives the model at all K points
(:meth:`~predictive_control.model.dynamics.PartitionedDynamics.linearise_many`); one
compiled call (:func:`linear_models`) turns it into the coefficients of every cost term.
The result, :class:`SectionArrays`, is what both section solvers consume; the numpy
reference reads it through :class:`LinearisedProblem`.

This module is long because the linearisation of a section is one step of the pipeline
in two halves that must agree: the Pinocchio pass at the K points and the compiled builder
of the cost rows (with the synthetic section its warm-up runs).
"""

from __future__ import annotations

from dataclasses import dataclass, replace
from typing import NamedTuple

import numpy as np
import pinocchio as pin

from ..compiled import jit, register_warm_up
from ..model.dynamics import PartitionedDynamics
from ..task.tracking_task import TrackingTask
from ..task.trajectory import Trajectory
from .basis import BasisOnInterval
from .costs import (
    SectionCost,
    Weights,
    add_joint_limit_rows,
    add_trust_rows,
    affine_inverse_dynamics,
    posture_rows,
    project_rows,
    tracking_rows,
    velocity_rows,
)
from .plan_offsets import PlanSamples, add_plan_residuals


class PointModels(NamedTuple):
    """The robot's model at the K linearisation points (one Pinocchio pass).

    Attributes:
        Dq, Dv, M: d(M q'' + h)/dq (tangent space), d(M q'' + h)/dq', M (both
            triangles), (K, f, f).
        ID: M q'' + h at the points [N m], (K, f) (passive torques included).
        R, J: Output frame position [m] and translational Jacobian [m/rad] in world
            axes, (K, 3), (K, 3, f).
        Y, V, Acc: The points as (y = q_k (-) q_ref, q'_k, q''_k), (K, f).
        G, dG: Static generalised force ``g(q) - tau_passive(q, 0)`` [N m] and its
            derivative, (K, f), (K, f, f); empty (0 rows) without the static effort term.
    """

    Dq: np.ndarray
    Dv: np.ndarray
    M: np.ndarray
    ID: np.ndarray
    R: np.ndarray
    J: np.ndarray
    Y: np.ndarray
    V: np.ndarray
    Acc: np.ndarray
    G: np.ndarray
    dG: np.ndarray


class CostData(NamedTuple):
    """The cost terms' coefficients for the compiled builder.

    Attributes:
        axes: World axes of the task outputs, (l,).
        Tm, Tu: Torque map H_a^+ T_a (m, f) and T_u (p, f) (Eqs. (4)-(5)).
        w_r, w_tau: Weights of Eq. (9).
        r_d: Reference r_d at the fit times of each segment [m], (K, N_fit, l).
        fit: Least-squares fit matrix of the basis (N_fit, n); ones: fit of 1, (n,).
        posture_w, posture_offset: w_q per DoF and q_s (-) q_ref, (f,) each.
        velocity_w: w_v per DoF, (f,).
        limit_w, limit_target: Weight and target torque of the limit rows per segment
            and motor, (K, m) each (weight 0: inactive).
        terminal_scale: sqrt(terminal weight [s]) of the terminal tracking rows.
        rows: Row offsets in E of (effort, posture, velocity, limits), -1 when absent,
            and nE last (the joint-limit rows included, which :meth:`SectionLinearisation.arrays`
            fills after the compiled builder), (5,).
    """

    axes: np.ndarray
    Tm: np.ndarray
    Tu: np.ndarray
    w_r: float
    w_tau: float
    r_d: np.ndarray
    fit: np.ndarray
    ones: np.ndarray
    posture_w: np.ndarray
    posture_offset: np.ndarray
    velocity_w: np.ndarray
    limit_w: np.ndarray
    limit_target: np.ndarray
    terminal_scale: float
    rows: np.ndarray


class SectionArrays(NamedTuple):
    """Eqs. (26)-(27) of the K segments of a section: what both solvers consume.

    The names are those of :class:`LinearisedProblem` (one name per array).

    Attributes:
        alpha_E, beta_E, gamma_E: Coefficients of y'', y', y in E, (K, nE, f).
        P_E: Fitted time-dependent and constant terms of E, (K, nE, n).
        alpha_g, beta_g, gamma_g: Coefficients of y'', y', y in g, (K, p, f).
        P_g: Constant terms of g, (K, p, n).
        E_const: Constant (unfitted) part of E besides w_r r_d(t), (K, nE).
        g_const: Constant part of g, (K, p).
        id_const: Constant part of the linearised M q'' + h, (K, f).
        terminal_c, terminal_P: Rows of the terminal cost ``|c y(H) + P phi(h)|^2``,
            (l, f), (l, n) (zero without a terminal cost).
    """

    alpha_E: np.ndarray
    beta_E: np.ndarray
    gamma_E: np.ndarray
    P_E: np.ndarray
    alpha_g: np.ndarray
    beta_g: np.ndarray
    gamma_g: np.ndarray
    P_g: np.ndarray
    E_const: np.ndarray
    g_const: np.ndarray
    id_const: np.ndarray
    terminal_c: np.ndarray
    terminal_P: np.ndarray


def linear_models(lin: PointModels, cost: CostData) -> SectionArrays:
    """Coefficients of Eqs. (26)-(27) of every segment (one compiled call per section).

    Args:
        lin: :class:`PointModels`; cost: :class:`CostData`.

    Returns:
        :class:`SectionArrays`.
    """
    return SectionArrays(*_linear_models(lin, cost))


@jit
def _linear_models(lin, cost):
    """:func:`linear_models`' compiled body (a plain tuple: see
    :func:`~predictive_control.solvers.compiled.section.plan_section`)."""
    K, f = lin.ID.shape
    axes = cost.axes
    l, m, p, n = axes.shape[0], cost.Tm.shape[0], cost.Tu.shape[0], cost.ones.shape[0]
    i_eff, i_pos, i_vel, i_lim, nE = (
        cost.rows[0], cost.rows[1], cost.rows[2], cost.rows[3], cost.rows[4]
    )  # fmt: skip
    static = lin.G.shape[0] > 0
    aE = np.zeros((K, nE, f))
    bE = np.zeros((K, nE, f))
    cE = np.zeros((K, nE, f))
    PE = np.empty((K, nE, n))
    E_const = np.zeros((K, nE))
    ag = np.empty((K, p, f))
    bg = np.empty((K, p, f))
    cg = np.empty((K, p, f))
    Pg = np.empty((K, p, n))
    g_const = np.empty((K, p))
    id_const = np.empty((K, f))
    Ms = np.empty((f, f))
    Rl = np.empty(l)
    Jl = np.empty((l, f))
    Dq_eff = np.empty((f, f))
    const_eff = np.empty(f)
    for k in range(K):
        for i in range(f):
            for j in range(f):
                Ms[i, j] = lin.M[k, i, j] if j >= i else lin.M[k, j, i]
        affine_inverse_dynamics(Ms, lin.Dv[k], lin.Dq[k], lin.ID[k], lin.Y[k], lin.V[k],
                                lin.Acc[k], id_const[k])  # fmt: skip
        for i in range(l):
            Rl[i] = lin.R[k, axes[i]]
            for j in range(f):
                Jl[i, j] = lin.J[k, axes[i], j]
        tracking_rows(cost.w_r, Rl, Jl, lin.Y[k], cE[k, :l], E_const[k, :l])
        e = slice(i_eff, i_eff + m)
        if static:  # tau - tau_s(q): the static part's value and derivative removed
            for i in range(f):
                acc = lin.ID[k, i] - lin.G[k, i]
                for j in range(f):
                    Dq_eff[i, j] = lin.Dq[k, i, j] - lin.dG[k, i, j]
                    acc -= Dq_eff[i, j] * lin.Y[k, j] + lin.Dv[k, i, j] * lin.V[k, j]
                    acc -= Ms[i, j] * lin.Acc[k, j]
                const_eff[i] = acc
            project_rows(cost.Tm, cost.w_tau, Ms, lin.Dv[k], Dq_eff, const_eff, aE[k, e],
                         bE[k, e], cE[k, e], E_const[k, e])  # fmt: skip
        else:
            project_rows(cost.Tm, cost.w_tau, Ms, lin.Dv[k], lin.Dq[k], id_const[k],
                         aE[k, e], bE[k, e], cE[k, e], E_const[k, e])  # fmt: skip
        if i_pos >= 0:
            r = slice(i_pos, i_pos + f)
            posture_rows(cost.posture_w, cost.posture_offset, cE[k, r], E_const[k, r])
        if i_vel >= 0:
            velocity_rows(cost.velocity_w, bE[k, i_vel : i_vel + f])
        if i_lim >= 0:
            r = slice(i_lim, i_lim + m)
            project_rows(cost.Tm, 1.0, Ms, lin.Dv[k], lin.Dq[k], id_const[k], aE[k, r],
                         bE[k, r], cE[k, r], E_const[k, r])  # fmt: skip
            for i in range(m):
                w = cost.limit_w[k, i]
                for j in range(f):
                    aE[k, i_lim + i, j] *= w
                    bE[k, i_lim + i, j] *= w
                    cE[k, i_lim + i, j] *= w
                E_const[k, i_lim + i] = w * (E_const[k, i_lim + i] - cost.limit_target[k, i])
        project_rows(cost.Tu, 1.0, Ms, lin.Dv[k], lin.Dq[k], id_const[k], ag[k], bg[k],
                     cg[k], g_const[k])  # fmt: skip
        for i in range(nE):
            for c in range(n):
                PE[k, i, c] = E_const[k, i] * cost.ones[c]
        for i in range(p):
            for c in range(n):
                Pg[k, i, c] = g_const[k, i] * cost.ones[c]
        for i in range(l):  # + the fitted reference w_r r_d(t)
            for e2 in range(cost.r_d.shape[1]):
                x = cost.w_r * cost.r_d[k, e2, i]
                for c in range(n):
                    PE[k, i, c] += x * cost.fit[e2, c]
    terminal_c = np.empty((l, f))
    terminal_P = np.empty((l, n))
    s = cost.terminal_scale
    for i in range(l):
        for j in range(f):
            terminal_c[i, j] = s * cE[K - 1, i, j]
        for c in range(n):
            terminal_P[i, c] = s * PE[K - 1, i, c]
    return aE, bE, cE, PE, ag, bg, cg, Pg, E_const, g_const, id_const, terminal_c, terminal_P


@dataclass(frozen=True)
class LinearisedProblem:
    """Eqs. (26)-(27) on K intervals (or one, :meth:`segment`), for the numpy solvers.

    Attributes:
        alpha_E, beta_E, gamma_E: Coefficients of y'', y', y in E, shape ([K,] nE, f).
        P_E: Fitted time-dependent and constant terms of E, shape ([K,] nE, n).
        alpha_g, beta_g, gamma_g: Coefficients of y'', y', y in g, shape ([K,] p, f).
        P_g: Constant terms of g, shape ([K,] p, n).
        basis: The basis on the interval (phi and D).
        rows: Slices of E of each cost term (``tracking``, ``effort``, ...).
        E_offset: Constant (unfitted) part of E besides w_r r_d(t), shape ([K,] nE).
        g_offset: Constant part of g, shape ([K,] p).
        w_r: Weight of the tracking error [1/m].
        t_start: Absolute time of s = 0 [s].
        trajectory: The reference r_d.
        s_offsets: For stacked problems: start of each interval within the section [s].
        mass, d_dv, d_dq: M, d(M q'' + h)/dq', d(M q'' + h)/dq at the linearisation point,
            shape ([K,] f, f) (the full equation of motion, used by the torque-rate variant).
        id_const: Constant part of the linearised M q'' + h, shape ([K,] f).
        terminal_c, terminal_P: Rows of the terminal cost (see :class:`SectionArrays`).
        points_y: Deviations y_k of the linearisation points, shape ([K,] f).
    """

    alpha_E: np.ndarray
    beta_E: np.ndarray
    gamma_E: np.ndarray
    P_E: np.ndarray
    alpha_g: np.ndarray
    beta_g: np.ndarray
    gamma_g: np.ndarray
    P_g: np.ndarray
    basis: BasisOnInterval
    rows: dict
    E_offset: np.ndarray
    g_offset: np.ndarray
    w_r: float
    t_start: float
    trajectory: Trajectory
    s_offsets: np.ndarray | None = None
    mass: np.ndarray | None = None
    d_dv: np.ndarray | None = None
    d_dq: np.ndarray | None = None
    id_const: np.ndarray | None = None
    terminal_c: np.ndarray | None = None
    terminal_P: np.ndarray | None = None
    points_y: np.ndarray | None = None

    @property
    def f(self) -> int:
        """Degrees of freedom."""
        return self.alpha_E.shape[-1]

    @property
    def p(self) -> int:
        """Number of constraint rows (size of mu)."""
        return self.alpha_g.shape[-2]

    @property
    def torque_rows(self) -> slice:
        """Rows of E holding the effort term (w_tau tau, or w_tau (tau - tau_s))."""
        return self.rows["effort"]

    def exact_forcing(self, s: float) -> tuple[np.ndarray, ...]:
        """The unfitted terms of E and g and their first two derivatives at s.

        Returns:
            (E_f, E_f', E_f'', g_f, g_f', g_f''): the left-hand sides of Eqs. (22)-(23)
            before the least-squares fit (used by the integrated particular solution).
        """
        r, dr, ddr = self.trajectory.evaluate(self.t_start + s)
        l = r.size
        E = self.E_offset.copy()
        dE, ddE = np.zeros_like(E), np.zeros_like(E)
        E[:l] += self.w_r * r
        dE[:l] = self.w_r * dr
        ddE[:l] = self.w_r * ddr
        zg = np.zeros_like(self.g_offset)
        return E, dE, ddE, self.g_offset, zg, zg

    def segment(self, k: int) -> LinearisedProblem:
        """Interval k of a stacked problem (from :func:`linearise_segments`)."""
        names = ("alpha_E", "beta_E", "gamma_E", "P_E", "alpha_g", "beta_g", "gamma_g",
                 "P_g", "E_offset", "g_offset", "mass", "d_dv", "d_dq", "id_const",
                 "points_y")  # fmt: skip
        arrays = {
            name: getattr(self, name)[k] if getattr(self, name) is not None else None
            for name in names
        }
        return replace(
            self, **arrays, t_start=self.t_start + float(self.s_offsets[k]), s_offsets=None
        )


def stack_points(points) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Linearisation points as arrays (Q, V, A), shapes (K, nq), (K, f), (K, f)."""
    if isinstance(points, tuple) and len(points) == 3 and np.ndim(points[0]) == 2:
        return tuple(np.ascontiguousarray(x, dtype=float) for x in points)
    Q, V, A = zip(*points)
    return np.array(Q, dtype=float), np.array(V, dtype=float), np.array(A, dtype=float)


def deviations(model: pin.Model, q_ref: np.ndarray, Q: np.ndarray) -> np.ndarray:
    """y = q (-) q_ref for each row of Q, shape (K, f)."""
    if model.nq == model.nv:
        return Q - q_ref[None, :]
    return np.array([pin.difference(model, q_ref, q) for q in Q])


_EMPTY_STATIC = (np.zeros((0, 1)), np.zeros((0, 1, 1)))


class SectionLinearisation:
    """The linear models of one controller's sections: what every section shares (basis,
    fit times, torque map, cost coefficients, row layout) prepared once.

    Args:
        dynamics: Partitioned dynamics of the robot.
        task: Output frame and reference r_d(t).
        cost: The cost terms.
        basis: The basis on one segment.
        segments: Number of segments K.
    """

    def __init__(
        self,
        dynamics: PartitionedDynamics,
        task: TrackingTask,
        cost: SectionCost,
        basis: BasisOnInterval,
        segments: int,
    ):
        self.dynamics, self.task, self.cost, self.basis = dynamics, task, cost, basis
        self.segments = K = segments
        h = basis.length
        self.s_offsets = np.arange(K) * h
        self._fit_offsets = (self.s_offsets[:, None] + basis.fit_times[None, :]).ravel()
        self.frame_id = task.frame(dynamics)
        f, m = dynamics.nv, dynamics.torque_map.shape[0]
        self.rows = cost.row_layout(task.dim, m, f)
        nE = max(r.stop for r in self.rows.values())
        self._row_offsets = np.array(
            [self.rows[name].start if name in self.rows else -1
             for name in ("effort", "posture", "velocity", "limits")] + [nE],
            dtype=np.int64,
        )  # fmt: skip
        self.static_effort = bool(cost.weights.static_effort and dynamics.static_force_varies)
        self._zero_f = np.zeros(f)
        self._zero_km = np.zeros((K, m))
        # Writable C-contiguous copies: the compiled builder sees the argument types of
        # :func:`warm_up` (numba compiles one version per layout and flag).
        self._posture_w = np.array(cost.posture_weights, dtype=float)
        self._velocity_w = np.array(cost.velocity_weights, dtype=float)
        self._axes = np.array(task.axes, dtype=np.int64)
        self._fit = np.ascontiguousarray(basis.fit_matrix)
        self._ones = np.ascontiguousarray(basis.constant_coefficients)
        self._Tm = np.ascontiguousarray(dynamics.torque_map)
        self._Tu = np.ascontiguousarray(dynamics.T_u)
        self._terminal_scale = float(np.sqrt(cost.weights.terminal_weight_s))
        self._w_r, self._w_tau = float(cost.weights.w_r), float(cost.weights.w_tau)

    def point_models(self, q_ref: np.ndarray, points) -> PointModels:
        """The Pinocchio pass at the points (Q, V, A)."""
        dynamics = self.dynamics
        Q, V, Acc = stack_points(points)
        Dq, Dv, M, ID, R, J = dynamics.linearise_many(Q, V, Acc, self.frame_id)
        G, dG = dynamics.static_force_many(Q) if self.static_effort else _EMPTY_STATIC
        return PointModels(Dq, Dv, M, ID, R, J, deviations(dynamics.model, q_ref, Q), V, Acc,
                           G, dG)  # fmt: skip

    def arrays(
        self,
        t0: float,
        q_ref: np.ndarray,
        points,
        posture_offset: np.ndarray | None = None,
        limit_w: np.ndarray | None = None,
        limit_target: np.ndarray | None = None,
        disturbance: np.ndarray | None = None,
        joint_limits: tuple[np.ndarray, ...] | None = None,
        trust_weight: float = 0.0,
        plan_samples: PlanSamples | None = None,
    ) -> tuple[SectionArrays, PointModels]:
        """The coefficients of a section starting at t0 [s] with y measured from q_ref.

        Args:
            t0: Section start [s].
            q_ref: Configuration y is measured from (the section start), shape (nq,).
            points: Linearisation points (Q, V, A) or a list of (q, q', q'').
            posture_offset: q_ref (-) q_posture for the posture rows, shape (f,).
            limit_w, limit_target: Active torque-limit rows, shapes (K, m).
            joint_limits: The active joint-limit rows' (w_p, q_s - q_target, w_v,
                v_target), shapes (K, f) each
                (:func:`~predictive_control.problem.costs.add_joint_limit_rows`).
            disturbance: A generalised force d the model misses [N m], shape (f,):
                the plant obeys M q'' + h = H tau + d, so the linearised inverse dynamics
                becomes M q'' + h - d (Eq. (1) with d).
            trust_weight: Weight w_t [1/rad] of the trust-region rows
                (:func:`~predictive_control.problem.costs.add_trust_rows`), with them.
            plan_samples: A predicted motion on the sample grid of the segments: the
                constant terms then make the models exact along it
                (:mod:`~predictive_control.problem.plan_offsets`); None: the points'
                Taylor constants (the paper's).
        """
        lin = self.point_models(q_ref, points)
        if disturbance is not None:  # (in place: the pass's arrays are this section's own)
            np.subtract(lin.ID, disturbance[None, :], out=lin.ID)
        cost = self.cost_data(t0, posture_offset, limit_w, limit_target)
        arrays = linear_models(lin, cost)
        if plan_samples is not None:
            self._along(arrays, lin, cost, q_ref, plan_samples, disturbance)
        if "joint_position" in self.rows and joint_limits is not None:
            # (A term of its own after the builder: the compiled builder, and with it every
            # plan without these rows, is unchanged bit for bit.)
            add_joint_limit_rows(arrays.beta_E, arrays.gamma_E, arrays.P_E, arrays.E_const,
                                 self.rows["joint_position"].start,
                                 self.rows["joint_velocity"].start, self._ones,
                                 *joint_limits)  # fmt: skip
        if "trust" in self.rows:  # (likewise after the builder)
            add_trust_rows(arrays.gamma_E, arrays.P_E, arrays.E_const, self.rows["trust"].start,
                           self._ones, float(trust_weight), lin.Y)  # fmt: skip
        return arrays, lin

    def _along(self, arrays, lin, cost, q_ref, samples: PlanSamples, disturbance) -> None:
        """The constant terms along ``samples`` (:mod:`.plan_offsets`), in place."""
        dynamics = self.dynamics
        ID, R = dynamics.values_many(samples.Q, samples.V, samples.A, self.frame_id)
        if disturbance is not None:
            ID -= disturbance[None, :]
        G = dynamics.static_force_many(samples.Q)[0] if self.static_effort else None
        layout = {
            "axes": self._axes, "w_r": self._w_r, "w_tau": self._w_tau, "Tm": self._Tm,
            "Tu": self._Tu, "tracking": self.rows["tracking"], "effort": self.rows["effort"],
            "limits": self.rows.get("limits"), "limit_w": cost.limit_w,
            "terminal_scale": self._terminal_scale,
        }  # fmt: skip
        Y = deviations(dynamics.model, q_ref, samples.Q)
        add_plan_residuals(arrays, lin, samples, ID, R, Y, G, layout)

    def cost_data(
        self,
        t0: float,
        posture_offset: np.ndarray | None = None,
        limit_w: np.ndarray | None = None,
        limit_target: np.ndarray | None = None,
    ) -> CostData:
        """The cost terms' coefficients of a section starting at t0 [s] (arguments as
        :meth:`arrays`)."""
        K, n_fit = self.segments, self.basis.fit_times.size
        r_d = np.asarray(self.task.trajectory.position(t0 + self._fit_offsets))
        return CostData(
            self._axes, self._Tm, self._Tu,
            self._w_r, self._w_tau,
            np.ascontiguousarray(r_d.reshape(K, n_fit, -1)), self._fit, self._ones,
            self._posture_w, self._zero_f if posture_offset is None else posture_offset,
            self._velocity_w, self._zero_km if limit_w is None else limit_w,
            self._zero_km if limit_target is None else limit_target,
            self._terminal_scale, self._row_offsets,
        )  # fmt: skip

    def problem(self, t0: float, q_ref: np.ndarray, points, **terms) -> LinearisedProblem:
        """:meth:`arrays` as a :class:`LinearisedProblem` (numpy reference solvers)."""
        arrays, lin = self.arrays(t0, q_ref, points, **terms)
        return as_problem(arrays, lin, self, t0)


def as_problem(
    arrays: SectionArrays, lin: PointModels, section: SectionLinearisation, t0: float
) -> LinearisedProblem:
    """The numpy view of a section's coefficients."""
    return LinearisedProblem(
        alpha_E=arrays.alpha_E, beta_E=arrays.beta_E, gamma_E=arrays.gamma_E, P_E=arrays.P_E,
        alpha_g=arrays.alpha_g, beta_g=arrays.beta_g, gamma_g=arrays.gamma_g, P_g=arrays.P_g,
        basis=section.basis, rows=section.rows, E_offset=arrays.E_const,
        g_offset=arrays.g_const, w_r=float(section.cost.weights.w_r), t_start=t0,
        trajectory=section.task.trajectory, s_offsets=section.s_offsets,
        mass=symmetric_mass(lin.M), d_dv=lin.Dv, d_dq=lin.Dq, id_const=arrays.id_const,
        terminal_c=arrays.terminal_c, terminal_P=arrays.terminal_P, points_y=lin.Y,
    )  # fmt: skip


def symmetric_mass(M: np.ndarray) -> np.ndarray:
    upper = np.triu(M)
    return upper + np.swapaxes(np.triu(M, 1), -1, -2)


def as_cost(dynamics: PartitionedDynamics, weights: Weights | SectionCost) -> SectionCost:
    """A :class:`SectionCost` (uniform posture/velocity weights for plain Weights)."""
    if isinstance(weights, SectionCost):
        return weights
    return SectionCost.uniform(weights, dynamics.nv)


def linearise(
    dynamics: PartitionedDynamics,
    task: TrackingTask,
    weights: Weights | SectionCost,
    q_ref: np.ndarray,
    x_lin: tuple[np.ndarray, np.ndarray, np.ndarray],
    t0: float,
    basis: BasisOnInterval,
) -> LinearisedProblem:
    """Linearise E and g around ``x_lin`` on one interval [t0, t0 + L] (Eqs. (20)-(27)).

    Args:
        dynamics: Partitioned dynamics of the robot.
        task: Output frame and reference r_d(t).
        weights: The cost (W of Eq. (9) and the optional terms).
        q_ref: Configuration the deviation y is measured from, shape (nq,).
        x_lin: Linearisation point (q, q', q''), shapes (nq,), (f,), (f,).
        t0: Absolute time [s] of local time s = 0 of the interval.
        basis: The basis on the interval [0, L].
    """
    section = SectionLinearisation(dynamics, task, as_cost(dynamics, weights), basis, 1)
    return section.problem(t0, q_ref, [x_lin]).segment(0)


def linearise_segments(
    dynamics: PartitionedDynamics,
    task: TrackingTask,
    weights: Weights | SectionCost,
    q_ref: np.ndarray,
    points,
    t0: float,
    basis: BasisOnInterval,
) -> LinearisedProblem:
    """:func:`linearise` for K consecutive intervals of the basis' length at once; every
    array gets a leading axis K (use :meth:`LinearisedProblem.segment` for one)."""
    K = stack_points(points)[0].shape[0]
    section = SectionLinearisation(dynamics, task, as_cost(dynamics, weights), basis, K)
    return section.problem(t0, q_ref, points)


def synthetic_section(K: int) -> tuple[PointModels, CostData]:
    """A small synthetic section (K points, 2 DoF) with the argument types of a run
    (C-contiguous, writable): for the warm-ups of the compiled calls."""
    f, l, m, p, n, n_fit = 2, 2, 1, 1, 3, 8
    rng = np.random.default_rng(0)

    def r(*shape):
        return rng.standard_normal(shape)

    lin = PointModels(r(K, f, f), r(K, f, f), np.tile(np.eye(f), (K, 1, 1)), r(K, f), r(K, 3),
                      r(K, 3, f), r(K, f), r(K, f), r(K, f), r(K, f), r(K, f, f))  # fmt: skip
    rows = np.array([l, l + m, l + m + f, l + m + 2 * f, l + 2 * m + 2 * f])
    cost = CostData(np.arange(l, dtype=np.int64), r(m, f), r(p, f), 1.0, 1.0, r(K, n_fit, l),
                    r(n_fit, n), r(n), r(f), r(f), r(f), np.zeros((K, m)), np.zeros((K, m)),
                    0.1, rows)  # fmt: skip
    return lin, cost


def warm_up() -> None:
    """Load (the first time on a machine: compile) the compiled builder and the two terms
    written after it (joint-limit and trust-region rows), on synthetic arrays of the types
    a section passes (C-contiguous, writable; without them the first section whose joint
    limit binds compiled its kernel mid-run: 0.5 s on the Panda)."""
    lin, cost = synthetic_section(2)
    arrays = linear_models(lin, cost)
    zeros, ones = np.zeros_like(lin.Y), np.ones(arrays.P_E.shape[2])
    f = lin.Y.shape[1]  # (rows 0 .. 2 f - 1 of the synthetic section's 8, weight 0)
    add_joint_limit_rows(arrays.beta_E, arrays.gamma_E, arrays.P_E, arrays.E_const, 0, f,
                         ones, zeros, zeros, zeros, zeros)  # fmt: skip
    add_trust_rows(arrays.gamma_E, arrays.P_E, arrays.E_const, 0, ones, 0.0, lin.Y)


register_warm_up(__name__, warm_up)
