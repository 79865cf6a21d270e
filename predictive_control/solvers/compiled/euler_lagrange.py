"""The Euler-Lagrange system of every segment, compiled (paper Eqs. (32)-(40), (47)).

The equations are those of :mod:`predictive_control.problem.euler_lagrange` (the numpy
reference, which derives them); here one loop over the K segments builds each augmented
matrix [[A_k, P_k], [0, D]] and the boundary rows from the section's coefficients
(:class:`~predictive_control.problem.linearisation.SectionArrays`).
"""

from __future__ import annotations

import numpy as np

from ...compiled import jit
from ...problem.euler_lagrange import KKT_GROWTH_MAX
from .dense import _gauss_solve, _max_abs, _tmm_into

OK, SINGULAR_KKT, SINGULAR_JUNCTION = 0, 1, 2
"""Status codes of the compiled section solve."""


@jit
def euler_lagrange(aE, bE, cE, PE, ag, bg, cg, Pg, D, null=None):
    """Augmented matrices [[A_k, P_k], [0, D]] and boundary rows of K segments.

    z = [y'''; mu'; y''; mu; y'; y] (Eq. (35)). The boundary rows are stacked in the
    order y, y', p1, p0, g, g' (f, f, f, f, p, p rows): value = R z + C phi.

    ``null`` (K, p) bool, optional, marks the constraint slots that hold no constraint on
    a segment (their rows all zero: the hard torque bounds' inactive motors,
    :mod:`~predictive_control.solvers.hard_torque`): their mu obeys mu'' = 0 with mu =
    mu' = 0 at the segment's end, so mu = 0. Without it (None) numba prunes those
    branches when it compiles, so the plain build is the code it was before the slots.

    Returns:
        (aug (K, nz + n, nz + n), R (K, nz, nz), C (K, nz, n), status, segment): status is
        :data:`SINGULAR_KKT` with the failing segment when A_ho is singular.
    """
    K, _, f = aE.shape
    p, n = ag.shape[1], D.shape[0]
    nz = 4 * f + 2 * p
    y3, mu1, y2, mu, y1, y0 = 0, f, f + p, 2 * f + p, 2 * f + 2 * p, 3 * f + 2 * p
    N = nz + n
    aug = np.zeros((K, N, N))
    Rr = np.zeros((K, nz, nz))
    Cr = np.zeros((K, nz, n))
    DD = D @ D
    q = f + p
    nE = aE.shape[1]
    stacked = np.empty((nE, 3 * f + n))  # [a_E | b_E | c_E | P_E] of one segment
    gram = np.empty((3 * f + n, 3 * f + n))  # its Gram matrix: every product below
    aa, ab, ac = gram[:f, :f], gram[:f, f : 2 * f], gram[:f, 2 * f : 3 * f]
    bb, bc, cc = (
        gram[f : 2 * f, f : 2 * f],
        gram[f : 2 * f, 2 * f : 3 * f],
        gram[2 * f : 3 * f, 2 * f : 3 * f],
    )
    aP, bP, cP = gram[:f, 3 * f :], gram[f : 2 * f, 3 * f :], gram[2 * f : 3 * f, 3 * f :]
    Aho = np.empty((q, q))
    rhs = np.empty((q, nz + n))
    for k in range(K):
        for e in range(nE):
            for j in range(f):
                stacked[e, j] = aE[k, e, j]
                stacked[e, f + j] = bE[k, e, j]
                stacked[e, 2 * f + j] = cE[k, e, j]
            for c in range(n):
                stacked[e, 3 * f + c] = PE[k, e, c]
        _tmm_into(stacked, stacked, gram)
        Aho[:, :] = 0.0
        rhs[:, :] = 0.0
        for i in range(f):
            for j in range(f):
                Aho[i, j] = 2.0 * aa[i, j]
                # -A_z, top rows (Eq. (36)); ba = ab^T.
                rhs[i, y3 + j] = -2.0 * (ab[i, j] - ab[j, i])
                rhs[i, y2 + j] = -2.0 * (ac[i, j] - bb[i, j] + ac[j, i])
                rhs[i, y1 + j] = -2.0 * (bc[j, i] - bc[i, j])
                rhs[i, y0 + j] = -2.0 * cc[i, j]
            for j in range(p):
                Aho[i, f + j] = ag[k, j, i]
                Aho[f + j, i] = ag[k, j, i]
                rhs[i, mu1 + j] = bg[k, j, i]
                rhs[i, mu + j] = -cg[k, j, i]
        for i in range(p):
            if null is not None:
                if null[k, i]:  # mu_i'' = 0 in place of g_i'' = 0
                    Aho[f + i, f + i] = 1.0
            for j in range(f):
                rhs[f + i, y3 + j] = -bg[k, i, j]
                rhs[f + i, y2 + j] = -cg[k, i, j]
        # P of Eq. (36): -2 (c_E^T P_E - b_E^T P_E D + a_E^T P_E D^2); -P_g D^2.
        for i in range(f):
            for c in range(n):
                acc = cP[i, c]
                for e in range(n):
                    acc -= bP[i, e] * D[e, c] - aP[i, e] * DD[e, c]
                rhs[i, nz + c] = -2.0 * acc
        for i in range(p):
            for c in range(n):
                acc = 0.0
                for e in range(n):
                    acc += Pg[k, i, e] * DD[e, c]
                rhs[f + i, nz + c] = -acc
        big_a = _max_abs(Aho)
        big_b = max(_max_abs(rhs), 1e-300)
        if not np.isfinite(big_a):
            return aug, Rr, Cr, SINGULAR_KKT, k
        if not _gauss_solve(Aho, rhs):
            return aug, Rr, Cr, SINGULAR_KKT, k
        big_x = _max_abs(rhs)
        if not (np.isfinite(big_x) and big_x * big_a / big_b < KKT_GROWTH_MAX):
            return aug, Rr, Cr, SINGULAR_KKT, k
        aug[k, :q, :] = rhs
        # Eq. (39): the lower rows copy y''', mu', y'' and y' (derivatives of y'', mu, y', y).
        for i in range(f):
            aug[k, y2 + i, y3 + i] = 1.0
            aug[k, y1 + i, y2 + i] = 1.0
            aug[k, y0 + i, y1 + i] = 1.0
        for i in range(p):
            aug[k, mu + i, mu1 + i] = 1.0
        aug[k, nz:, nz:] = D
        # Boundary rows (value = R z + C phi).
        R, C = Rr[k], Cr[k]
        for i in range(f):
            R[i, y0 + i] = 1.0  # y
            R[f + i, y1 + i] = 1.0  # y'
            for j in range(f):
                # p1 = 2 a_E^T E + a_g^T mu
                R[2 * f + i, y2 + j] = 2.0 * aa[i, j]
                R[2 * f + i, y1 + j] = 2.0 * ab[i, j]
                R[2 * f + i, y0 + j] = 2.0 * ac[i, j]
                # p0 = 2 b_E^T E + b_g^T mu - 2 a_E^T E' - a_g^T mu'
                R[3 * f + i, y3 + j] = -2.0 * aa[i, j]
                R[3 * f + i, y2 + j] = 2.0 * (ab[j, i] - ab[i, j])
                R[3 * f + i, y1 + j] = 2.0 * (bb[i, j] - ac[i, j])
                R[3 * f + i, y0 + j] = 2.0 * bc[i, j]
            for j in range(p):
                R[2 * f + i, mu + j] = ag[k, j, i]
                R[3 * f + i, mu + j] = bg[k, j, i]
                R[3 * f + i, mu1 + j] = -ag[k, j, i]
            for c in range(n):
                C[2 * f + i, c] = 2.0 * aP[i, c]
                acc = bP[i, c]
                for e in range(n):
                    acc -= aP[i, e] * D[e, c]
                C[3 * f + i, c] = 2.0 * acc
        for i in range(p):
            g, dg = 4 * f + i, 4 * f + p + i
            if null is not None:
                if null[k, i]:  # mu_i = mu_i' = 0 at the segment's end, for g_i = g_i' = 0
                    R[g, mu + i], R[dg, mu1 + i] = 1.0, 1.0
                    continue
            for j in range(f):
                R[g, y2 + j], R[g, y1 + j], R[g, y0 + j] = ag[k, i, j], bg[k, i, j], cg[k, i, j]
                R[dg, y3 + j], R[dg, y2 + j] = ag[k, i, j], bg[k, i, j]
                R[dg, y1 + j] = cg[k, i, j]
            for c in range(n):
                C[g, c] = Pg[k, i, c]
                acc = 0.0
                for e in range(n):
                    acc += Pg[k, i, e] * D[e, c]
                C[dg, c] = acc
    return aug, Rr, Cr, OK, -1
