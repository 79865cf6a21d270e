r"""The torque-rate variant's first-order system of every segment, compiled.

The equations are those of :mod:`predictive_control.problem.torque_rate` (the numpy
reference, which derives them): the torque is a variable, the linearised equation of
motion F = M y'' + D_v y' + D_q y - H tau + c = 0 the constraint, and the state
z = [y'''; lam'; tau'; y''; lam; tau; y'; y] is z of Eq. (35) with p = f + m multipliers
mu = (lam, tau). So the first 2f + m rows of A are dense and the rest copy derivatives,
and the flows (:mod:`.shift_flow`), the junction rows (:func:`.junction.junction_rows`) and
their elimination (:mod:`.elimination`) are those of the plain variant.

The kernel reads the section's coefficients (:class:`~predictive_control.problem.
linearisation.SectionArrays`: the rows E_x of the terms that do not involve the torque, the
constant c of the linearised M q'' + h) and the linear model of M q'' + h at the points
(:class:`TorqueRateData`).
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

from ...compiled import jit
from .dense import _gauss_solve, _max_abs, _tmm_into
from .euler_lagrange import OK, SINGULAR_KKT


class TorqueRateData(NamedTuple):
    """What the torque-rate variant needs besides the section's coefficients.

    Attributes:
        M, Dv, Dq: M (symmetric), d(M q'' + h)/dq' and d(M q'' + h)/dq at the points,
            (K, f, f) (:class:`~predictive_control.problem.linearisation.PointModels`).
        H: Distribution matrix, (f, m).
        state_rows: Rows of E kept as they are (tracking, posture, velocity), (r,) int64
            (:func:`~predictive_control.problem.torque_rate.state_rows`).
        w_tau: Torque weight [1/(N m)]; w_rate: torque-rate weight w_d [s/(N m)], > 0.
        tau_start: Torque applied just before the section [N m], (m,): the plan's tau(0).
        ones: The basis coefficients of the constant 1, (n,) (c phi = c ones phi).
    """

    M: np.ndarray
    Dv: np.ndarray
    Dq: np.ndarray
    H: np.ndarray
    state_rows: np.ndarray
    w_tau: float
    w_rate: float
    tau_start: np.ndarray
    ones: np.ndarray


@jit
def torque_rate_system(bE, cE, PE, id_const, rate, D):
    """Augmented matrices [[A_k, P_k], [0, D]] and boundary rows of K segments with a
    torque-rate penalty (:mod:`predictive_control.problem.torque_rate`).

    Rows of A (x = M^-1 applied to the bracket; M = M^T):

        y''''  = M^-1 (-D_v y''' - D_q y'' + a H tau - b H H^T lam - c D^2 phi),
        lam''  = M^-1 (D_v^T lam' - D_q^T lam - 2 c^T c y - 2 (c^T b - b^T c) y'
                       + 2 b^T b y'' - 2 (c^T P - b^T P D) phi),
        tau''  = a tau - b H^T lam,      a = w_tau^2 / w_d^2,  b = 1 / (2 w_d^2),

    with b, c, P the rows ``rate.state_rows`` of beta_E, gamma_E, P_E. Boundary rows in
    the order y, y', tau, p1, p0, p_tau, F, F' (f, f, m, f, f, m, f, f rows):
    value = R z + C phi.

    Args:
        bE, cE, PE: beta_E, gamma_E, P_E of Eq. (26), (K, nE, f), (K, nE, f), (K, nE, n).
        id_const: c of the linearised M q'' + h, (K, f).
        rate: :class:`TorqueRateData`.
        D: Basis derivative matrix, (n, n).

    Returns:
        (aug (K, nz + n, nz + n), R (K, nz, nz), C (K, nz, n), status, segment), nz =
        6f + 2m: status is :data:`~.euler_lagrange.SINGULAR_KKT` with the failing segment
        when M is singular there.
    """
    K, f = id_const.shape
    H = rate.H
    m, n = H.shape[1], D.shape[0]
    nz = 6 * f + 2 * m
    y3, lam1, tau1 = 0, f, 2 * f
    y2, lam, tau = 2 * f + m, 3 * f + m, 4 * f + m
    y1, y0 = 4 * f + 2 * m, 5 * f + 2 * m
    a = rate.w_tau**2 / rate.w_rate**2
    b = 1.0 / (2.0 * rate.w_rate**2)
    p_tau_scale = 2.0 * rate.w_rate**2
    N = nz + n
    ones = rate.ones
    aug = np.zeros((K, N, N))
    Rr = np.zeros((K, nz, nz))
    Cr = np.zeros((K, nz, n))
    DD = D @ D
    ones_D = ones @ D  # phi coefficients of c' and c'' (c constant): ones D, ones D^2
    ones_DD = ones @ DD
    HHt = np.zeros((f, f))
    for i in range(f):
        for j in range(f):
            for c in range(m):
                HHt[i, j] += H[i, c] * H[j, c]
    rows = rate.state_rows
    n_rows = rows.shape[0]
    stacked = np.empty((n_rows, 2 * f + n))  # [b | c | P] of the state rows
    gram = np.empty((2 * f + n, 2 * f + n))
    bb, bc = gram[:f, :f], gram[:f, f : 2 * f]
    cc, bP, cP = gram[f : 2 * f, f : 2 * f], gram[:f, 2 * f :], gram[f : 2 * f, 2 * f :]
    Mk = np.empty((f, f))
    rhs = np.empty((f, 2 * N))  # [y'''' row | lam'' row] brackets, both times M^-1
    for k in range(K):
        M, Dv, Dq = rate.M[k], rate.Dv[k], rate.Dq[k]
        for e in range(n_rows):
            r = rows[e]
            for j in range(f):
                stacked[e, j] = bE[k, r, j]
                stacked[e, f + j] = cE[k, r, j]
            for c in range(n):
                stacked[e, 2 * f + c] = PE[k, r, c]
        _tmm_into(stacked, stacked, gram)
        rhs[:, :] = 0.0
        for i in range(f):
            for j in range(f):
                Mk[i, j] = M[i, j]
                rhs[i, y3 + j] = -Dv[i, j]
                rhs[i, y2 + j] = -Dq[i, j]
                rhs[i, lam + j] = -b * HHt[i, j]
                rhs[i, N + lam1 + j] = Dv[j, i]
                rhs[i, N + lam + j] = -Dq[j, i]
                rhs[i, N + y0 + j] = -2.0 * cc[i, j]
                rhs[i, N + y1 + j] = -2.0 * (bc[j, i] - bc[i, j])  # c^T b - b^T c
                rhs[i, N + y2 + j] = 2.0 * bb[i, j]
            for j in range(m):
                rhs[i, tau + j] = a * H[i, j]
            for c in range(n):
                rhs[i, nz + c] = -id_const[k, i] * ones_DD[c]
                acc = cP[i, c]
                for e in range(n):
                    acc -= bP[i, e] * D[e, c]
                rhs[i, N + nz + c] = -2.0 * acc
        big_a = _max_abs(Mk)
        if not np.isfinite(big_a) or not _gauss_solve(Mk, rhs):
            return aug, Rr, Cr, SINGULAR_KKT, k
        if not np.isfinite(_max_abs(rhs)):
            return aug, Rr, Cr, SINGULAR_KKT, k
        A = aug[k]
        for i in range(f):
            for j in range(nz):  # (no phi column: the phi part of each row follows)
                A[y3 + i, j] = rhs[i, j]
                A[lam1 + i, j] = rhs[i, N + j]
            for c in range(n):
                A[y3 + i, nz + c] = rhs[i, nz + c]
                A[lam1 + i, nz + c] = rhs[i, N + nz + c]
        for i in range(m):
            A[tau1 + i, tau + i] = a
            for j in range(f):
                A[tau1 + i, lam + j] = -b * H[j, i]
        # The derivative copies (Eq. (39)): y'' <- y''', y' <- y'', y <- y', lam <- lam',
        # tau <- tau'.
        for i in range(f):
            A[y2 + i, y3 + i] = 1.0
            A[y1 + i, y2 + i] = 1.0
            A[y0 + i, y1 + i] = 1.0
            A[lam + i, lam1 + i] = 1.0
        for i in range(m):
            A[tau + i, tau1 + i] = 1.0
        A[nz:, nz:] = D
        # Boundary rows (value = R z + C phi).
        R, C = Rr[k], Cr[k]
        r_y, r_dy, r_tau = 0, f, 2 * f
        r_p1, r_p0, r_ptau = 2 * f + m, 3 * f + m, 4 * f + m
        r_F, r_dF = 4 * f + 2 * m, 5 * f + 2 * m
        for i in range(f):
            R[r_y + i, y0 + i] = 1.0
            R[r_dy + i, y1 + i] = 1.0
            for j in range(f):
                R[r_p1 + i, lam + j] = M[j, i]  # p1 = M^T lam
                # p0 = D_v^T lam - M^T lam' + 2 b^T (b y' + c y + P phi)
                R[r_p0 + i, lam + j] = Dv[j, i]
                R[r_p0 + i, lam1 + j] = -M[j, i]
                R[r_p0 + i, y1 + j] = 2.0 * bb[i, j]
                R[r_p0 + i, y0 + j] = 2.0 * bc[i, j]
                # F = M y'' + D_v y' + D_q y - H tau + c; F' one derivative up
                R[r_F + i, y2 + j] = M[i, j]
                R[r_F + i, y1 + j] = Dv[i, j]
                R[r_F + i, y0 + j] = Dq[i, j]
                R[r_dF + i, y3 + j] = M[i, j]
                R[r_dF + i, y2 + j] = Dv[i, j]
                R[r_dF + i, y1 + j] = Dq[i, j]
            for j in range(m):
                R[r_F + i, tau + j] = -H[i, j]
                R[r_dF + i, tau1 + j] = -H[i, j]
            for c in range(n):
                C[r_p0 + i, c] = 2.0 * bP[i, c]
                C[r_F + i, c] = id_const[k, i] * ones[c]
                C[r_dF + i, c] = id_const[k, i] * ones_D[c]
        for i in range(m):
            R[r_tau + i, tau + i] = 1.0
            R[r_ptau + i, tau1 + i] = p_tau_scale  # p_tau = 2 w_d^2 tau'
    return aug, Rr, Cr, OK, -1
