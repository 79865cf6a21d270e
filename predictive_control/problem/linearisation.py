"""Linearisation of the error vector E and the constraint g (paper Eqs. (8)-(9), (20)-(27)).

Around a state ``x_k = (q_k, q'_k, q''_k)`` the weighted error vector of Eq. (8),

    E = W [r_d(t) - r(q);  H_a^+ (M_a q'' + h_a)],   W = diag(w_r I_l, w_tau I_m)  (Eq. (9)),

and the unactuated rows ``g = M_u q'' + h_u`` (Eq. (3)) are replaced by their first-order
Taylor polynomials (Eqs. (20)-(21)), and the terms that do not multiply the unknown motion
(the reference r_d(t) and the constants) are fitted on the basis phi (Eqs. (22)-(23)):

    E ~ alpha_E y'' + beta_E y' + gamma_E y + P_E phi(s)     (Eq. (26))
    g ~ alpha_g y'' + beta_g y' + gamma_g y + P_g phi(s)     (Eq. (27))

Coordinates: the linear problem is written in the deviation ``y = q (-) q_ref`` from a
reference configuration (the section start; Pinocchio's ``difference``, i.e. y = q - q_ref
for revolute joints), in the robot's joint (URDF, relative) coordinates. The paper writes
Eqs. (20)-(27) in q itself; the two differ by the constant shift q_ref, absorbed in the
fitted terms, and the shift keeps the numbers small. The local time is s = t - t_0.

All derivatives are analytical (``computeRNEADerivatives`` and frame Jacobians).
"""

from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np
import pinocchio as pin

from ..model.dynamics import PartitionedDynamics
from ..task.tracking_task import TrackingTask
from ..task.trajectory import Trajectory
from .basis import BasisOnInterval


@dataclass(frozen=True)
class Weights:
    """The diagonal weighting W of Eq. (9).

    Attributes:
        w_r: Weight of the tracking error [1/m].
        w_tau: Weight of the actuator torques [1/(N m)].
    """

    w_r: float = 2000.0
    w_tau: float = 1.0


@dataclass(frozen=True)
class LinearisedProblem:
    """Eqs. (26)-(27) on one interval [0, L] of local time.

    E has the rows ``[w_r E_r (l); w_tau tau (m)]``.

    Attributes:
        alpha_E, beta_E, gamma_E: Coefficients of y'', y', y in E, shape (nE, f).
        P_E: Fitted time-dependent and constant terms of E, shape (nE, n).
        alpha_g, beta_g, gamma_g: Coefficients of y'', y', y in g, shape (p, f).
        P_g: Constant terms of g, shape (p, n).
        basis: The basis on the interval (phi and D).
        torque_rows: Slice of E holding w_tau * tau.
        E_offset: Constant (unfitted) part of E besides w_r r_d(t), shape (nE,).
        g_offset: Constant part of g, shape (p,).
        w_r: Weight of the tracking error [1/m].
        t_start: Absolute time of s = 0 [s].
        trajectory: The reference r_d.
        s_offsets: For stacked problems: start of each interval within the section [s].
        mass, d_dv, d_dq: M, d(M q'' + h)/dq', d(M q'' + h)/dq at the linearisation point,
            shape (f, f) (the full equation of motion, used by the torque-rate variant).
        id_const: Constant part of the linearised M q'' + h, shape (f,).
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
    torque_rows: slice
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

    @property
    def f(self) -> int:
        """Degrees of freedom."""
        return self.alpha_E.shape[-1]

    @property
    def p(self) -> int:
        """Number of constraint rows (size of mu)."""
        return self.alpha_g.shape[-2]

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
        arrays = {
            name: getattr(self, name)[k] if getattr(self, name) is not None else None
            for name in (
                "alpha_E",
                "beta_E",
                "gamma_E",
                "P_E",
                "alpha_g",
                "beta_g",
                "gamma_g",
                "P_g",
                "E_offset",
                "g_offset",
                "mass",
                "d_dv",
                "d_dq",
                "id_const",
            )
        }
        return replace(
            self, **arrays, t_start=self.t_start + float(self.s_offsets[k]), s_offsets=None
        )


def linearise(
    dynamics: PartitionedDynamics,
    task: TrackingTask,
    weights: Weights,
    q_ref: np.ndarray,
    x_lin: tuple[np.ndarray, np.ndarray, np.ndarray],
    t0: float,
    basis: BasisOnInterval,
    s_offset: float = 0.0,
) -> LinearisedProblem:
    """Linearise E and g around ``x_lin`` and fit the remaining terms (Eqs. (20)-(27)).

    Args:
        dynamics: Partitioned dynamics of the robot.
        task: Output frame and reference r_d(t).
        weights: W of Eq. (9).
        q_ref: Configuration the deviation y is measured from, shape (nq,).
        x_lin: Linearisation point (q, q', q''), shapes (nq,), (f,), (f,).
        t0: Absolute time [s] of local time s = 0 of the interval.
        basis: The basis on the interval [0, L].
        s_offset: Local time of the interval's start within the section [s] (the
            reference is fitted on [t0 + s_offset, t0 + s_offset + L]).

    Returns:
        The coefficient matrices; their ``s`` is measured from the interval's start.
    """
    stacked = linearise_segments(
        dynamics, task, weights, q_ref, [x_lin], t0, basis, np.array([s_offset])
    )
    return stacked.segment(0)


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


def linearise_segments(
    dynamics: PartitionedDynamics,
    task: TrackingTask,
    weights: Weights,
    q_ref: np.ndarray,
    points: list[tuple[np.ndarray, np.ndarray, np.ndarray]],
    t0: float,
    basis: BasisOnInterval,
    s_offsets: np.ndarray,
) -> LinearisedProblem:
    """:func:`linearise` for K intervals at once; every array gets a leading axis K.

    One stacked Pinocchio pass for all intervals; the algebra is batched.
    ``t_start`` of the result is ``t0`` (the section start): use :meth:`segment` for one.
    """
    Q, V, Acc = stack_points(points)
    K, f = V.shape
    Tm, Tu = dynamics.torque_map, dynamics.T_u
    l, m = task.dim, Tm.shape[0]
    nE = l + m
    D_q, D_v, M, ID, R, J = dynamics.linearise_many(Q, V, Acc, task.frame(dynamics))
    R, J = R[:, task.axes], J[:, task.axes]
    Y = deviations(dynamics.model, q_ref, Q)

    alpha_E, beta_E, gamma_E = (np.zeros((K, nE, f)) for _ in range(3))
    gamma_E[:, :l] = -weights.w_r * J
    tau_rows = slice(l, l + m)
    alpha_E[:, tau_rows] = weights.w_tau * (Tm @ M)
    beta_E[:, tau_rows] = weights.w_tau * (Tm @ D_v)
    gamma_E[:, tau_rows] = weights.w_tau * (Tm @ D_q)
    # Constant part of the linearised inverse dynamics: ID_k - D_q y_k - D_v v_k - M a_k.
    jac = np.concatenate([D_q, D_v, M], axis=2)  # (K, f, 3f)
    id_const = ID - (jac @ np.concatenate([Y, V, Acc], axis=1)[:, :, None])[:, :, 0]

    times = t0 + s_offsets[:, None] + basis.fit_times[None, :]  # (K, N)
    r_d = np.asarray(task.trajectory.position(times.ravel())).reshape(K, times.shape[1], l)
    E_offset = np.concatenate(
        [-weights.w_r * (R - (J @ Y[:, :, None])[:, :, 0]), weights.w_tau * id_const @ Tm.T],
        axis=1,
    )
    ones = basis.constant_coefficients  # fit of the constant 1, shape (n,)
    P_E = E_offset[:, :, None] * ones[None, None, :]
    P_E[:, :l] += weights.w_r * np.swapaxes(r_d, 1, 2) @ basis.fit_matrix
    g_const = id_const @ Tu.T
    return LinearisedProblem(
        alpha_E=alpha_E,
        beta_E=beta_E,
        gamma_E=gamma_E,
        P_E=P_E,
        alpha_g=Tu @ M,
        beta_g=Tu @ D_v,
        gamma_g=Tu @ D_q,
        P_g=g_const[:, :, None] * ones[None, None, :],
        basis=basis,
        torque_rows=tau_rows,
        mass=M,
        d_dv=D_v,
        d_dq=D_q,
        id_const=id_const,
        E_offset=E_offset,
        g_offset=g_const,
        w_r=weights.w_r,
        t_start=t0,
        trajectory=task.trajectory,
        s_offsets=np.asarray(s_offsets, dtype=float),
    )
