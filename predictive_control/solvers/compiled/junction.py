"""The junction system of a multi-segment section, compiled: its rows and their block
elimination (the numpy reference is :mod:`predictive_control.solvers.junction_system`)."""

from __future__ import annotations

import numpy as np

from ...compiled import jit
from .dense import _matmul, _max_abs, _pivot, _tmm


@jit
def junction_blocks(flow, Rr, Cr, phi0, phih, v0, f, p, terminal_c, terminal_P):
    """Rows of the junction system, grouped by the segment whose end they describe.

    Segment k owns the rows ``X_k z_k + Y_k z_{k+1} = b_k``: for k = 0 also the start
    rows y = 0, y' = q'_s; for k < K - 1 the rows g = g' = 0 at its end and the four
    continuity conditions (y, y', p1, p0) with segment k + 1; for k = K - 1 the end
    conditions p1 = p0 = g = g' = 0 (with the terminal cost's gradient in p0).

    Args:
        flow: Segment flows (:func:`~predictive_control.solvers.compiled.expm.segment_flow`),
            shape (K, N, nz + 1).
        Rr, Cr: Boundary rows of every segment (value = R z + C phi), (K, nz, nz), (K, nz, n).
        phi0, phih: phi(0), phi(h); v0: measured velocity q'_s, (f,).
        terminal_c, terminal_P: Rows of the terminal cost |c y(H) + P phi(h)|^2, (l, f),
            (l, n); zero rows add nothing.

    Returns:
        X, Y (K, nz + 2f, nz), b (K, nz + 2f), rows (K,): the number of rows of each.
    """
    K = flow.shape[0]
    nz = 4 * f + 2 * p
    n = Cr.shape[2]
    y0 = 3 * f + 2 * p
    width = nz + 2 * f
    X = np.zeros((K, width, nz))
    Y = np.zeros((K, width, nz))
    b = np.zeros((K, width))
    rows = np.zeros(K, dtype=np.int64)
    L = np.empty((nz, nz))
    e = np.empty(nz)
    gam = np.empty(nz)
    for k in range(K):
        Phi = flow[k, :nz, :nz]  # z_k(h) = Phi_k z_k(0) + gamma_k
        for i in range(nz):
            gam[i] = flow[k, i, nz]
        _matmul(Rr[k], Phi, L)  # rows at the end of segment k, on z_k(0)
        for i in range(nz):
            acc = 0.0
            for j in range(nz):
                acc += Rr[k, i, j] * gam[j]
            for c in range(n):
                acc += Cr[k, i, c] * phih[c]
            e[i] = acc
        r = 0
        if k == 0:  # y = 0, y' = q'_s (the y and y' rows of R are selections)
            for i in range(2 * f):
                X[k, r, :] = Rr[0, i, :]
                b[k, r] = 0.0 if i < f else v0[i - f]
                r += 1
        if k < K - 1:
            for i in range(4 * f, nz):  # g = g' = 0 at the end of segment k
                X[k, r, :] = L[i, :]
                b[k, r] = -e[i]
                r += 1
            for i in range(4 * f):  # continuity of y, y', p1, p0
                X[k, r, :] = L[i, :]
                for j in range(nz):
                    Y[k, r, j] = -Rr[k + 1, i, j]
                acc = -e[i]
                for c in range(n):
                    acc += Cr[k + 1, i, c] * phi0[c]
                b[k, r] = acc
                r += 1
        else:
            for i in range(2 * f, nz):  # p1 = p0 = g = g' = 0 at s = H
                X[k, r, :] = L[i, :]
                b[k, r] = -e[i]
                r += 1
            if _max_abs(terminal_c) > 0.0:
                # p0 + 2 c^T (c y(H) + P phi(h)) = 0 (gradient of the terminal cost);
                # p0 follows the f rows of p1.
                p0_row = (2 * f if K == 1 else 0) + f
                G = 2.0 * _tmm(terminal_c, terminal_c)
                cP = 2.0 * _tmm(terminal_c, terminal_P)
                for i in range(f):
                    for j in range(nz):
                        acc = 0.0
                        for a in range(f):
                            acc += G[i, a] * Phi[y0 + a, j]
                        X[k, p0_row + i, j] += acc
                    acc = 0.0
                    for a in range(f):
                        acc += G[i, a] * gam[y0 + a]
                    for c in range(n):
                        acc += cP[i, c] * phih[c]
                    b[k, p0_row + i] -= acc
        rows[k] = r
    return X, Y, b, rows


@jit
def solve_junctions(X, Y, b, rows):
    """Solve the junction system by block elimination with partial pivoting.

    Equilibrated first (rows, then columns, to unit max-norm). Step k eliminates z_k from
    the 2f rows carried over from step k - 1 and segment k's own rows (nz + 2f rows
    in all, nz pivots, the same pivot candidates as a banded LU of the whole system);
    the 2f rows left carry on to z_{k+1}. O(K nz^3), never the whole matrix.

    Returns:
        (Z (K, nz), ok).
    """
    K, width, nz = X.shape
    # Row equilibration.
    for k in range(K):
        for i in range(rows[k]):
            big = 0.0
            for j in range(nz):
                big = max(big, abs(X[k, i, j]), abs(Y[k, i, j]))
            if not (big > 0.0 and big < np.inf):
                return np.zeros((K, nz)), False
            inv = 1.0 / big
            for j in range(nz):
                X[k, i, j] *= inv
                Y[k, i, j] *= inv
            b[k, i] *= inv
    # Column equilibration: z_k's columns appear in X_k and Y_{k-1} (rows scanned in
    # storage order).
    col = np.zeros((K, nz))
    for k in range(K):
        for i in range(rows[k]):
            for j in range(nz):
                col[k, j] = max(col[k, j], abs(X[k, i, j]))
                if k + 1 < K:
                    col[k + 1, j] = max(col[k + 1, j], abs(Y[k, i, j]))
    for k in range(K):
        for j in range(nz):
            if not col[k, j] > 0.0:
                return np.zeros((K, nz)), False
            col[k, j] = 1.0 / col[k, j]
    for k in range(K):
        for i in range(rows[k]):
            for j in range(nz):
                X[k, i, j] *= col[k, j]
                if k + 1 < K:
                    Y[k, i, j] *= col[k + 1, j]
    U = np.empty((K, nz, nz))
    F = np.empty((K, nz, nz))
    r = np.empty((K, nz))
    W = np.empty((width + nz, 2 * nz + 1))
    # Whether a row of W has a nonzero z_{k+1} part: rows without one (the carried rows,
    # g = g' = 0, the end conditions) need no update of those columns.
    coupled = np.zeros(width + nz, dtype=np.bool_)
    carry = 0
    for k in range(K):
        m = carry + rows[k]
        # carried rows (already in W[:carry], z_k part in the first nz columns)
        for i in range(rows[k]):
            W[carry + i, :nz] = X[k, i]
            W[carry + i, nz : 2 * nz] = Y[k, i]
            W[carry + i, 2 * nz] = b[k, i]
            nonzero = False
            for c in range(nz):
                nonzero = nonzero or Y[k, i, c] != 0.0
            coupled[carry + i] = nonzero
        if m < nz:
            return np.zeros((K, nz)), False
        for j in range(nz):
            piv = _pivot(W, j, m)
            if piv < 0:
                return np.zeros((K, nz)), False
            if piv != j:
                for c in range(j, 2 * nz + 1):
                    W[j, c], W[piv, c] = W[piv, c], W[j, c]
                coupled[j], coupled[piv] = coupled[piv], coupled[j]
            inv = 1.0 / W[j, j]
            end = 2 * nz if coupled[j] else nz
            for i in range(j + 1, m):
                fac = W[i, j] * inv
                if fac != 0.0:
                    for c in range(j + 1, end):
                        W[i, c] -= fac * W[j, c]
                    W[i, 2 * nz] -= fac * W[j, 2 * nz]
                    coupled[i] = coupled[i] or coupled[j]
        U[k] = W[:nz, :nz]
        F[k] = W[:nz, nz : 2 * nz]
        r[k] = W[:nz, 2 * nz]
        carry = m - nz
        # The remaining rows act on z_{k+1} only: move them to the front.
        for i in range(carry):
            W[i, :nz] = W[nz + i, nz : 2 * nz]
            W[i, nz:] = 0.0
            W[i, 2 * nz] = W[nz + i, 2 * nz]
            coupled[i] = False
    if carry != 0:
        return np.zeros((K, nz)), False
    Z = np.empty((K, nz))
    x = np.zeros(nz)  # z_{k+1} in equilibrated units
    rhs = np.empty(nz)
    for k in range(K - 1, -1, -1):
        for i in range(nz):
            acc = r[k, i]
            if k < K - 1:
                for j in range(nz):
                    acc -= F[k, i, j] * x[j]
            rhs[i] = acc
        for i in range(nz - 1, -1, -1):
            acc = rhs[i]
            for j in range(i + 1, nz):
                acc -= U[k, i, j] * rhs[j]
            rhs[i] = acc / U[k, i, i]
        for j in range(nz):
            x[j] = rhs[j]
            Z[k, j] = x[j] * col[k, j]
    ok = True
    for k in range(K):
        for j in range(nz):
            if not np.isfinite(Z[k, j]):
                ok = False
    return Z, ok
