"""Block elimination of the junction system (numba).

The rows of :func:`~predictive_control.solvers.compiled.junction.junction_rows` are
equilibrated, then eliminated segment by segment: step k removes z_k from the s rows
carried over from step k - 1 and segment k's own rows (nz + s rows, nz pivots with
partial pivoting: the pivot candidates of a banded LU of the whole system; s = 2f start
rows, 2f + m with a torque-rate penalty), and the s rows left carry on to z_{k+1}; back
substitution gives every z_k. O(K nz^3), never the
whole matrix.

A step eliminates either one column at a time (:func:`eliminate`, the plain reference)
or in panels of :data:`PANEL` columns (:func:`eliminate_panels`): the panel's pivots are
found as before, but the rest of each row is updated once per panel, four multipliers per
pass, instead of once per column; the same pivots, the same arithmetic up to its order.
"""

from __future__ import annotations

import numpy as np

from ...compiled import jit
from .dense import _pivot

PANEL = 4
"""Columns eliminated together (rows updated once per panel)."""


@jit
def solve_junctions(X, Y, b, rows):
    """Solve the junction system by block elimination (module docstring), one column at a
    time: the plain reference of :func:`solve_junctions_blocked`.

    Args:
        X, Y (K, nz + s, nz), b (K, nz + s), rows (K,): as returned by
            :func:`~predictive_control.solvers.compiled.junction.junction_blocks`
            (overwritten).

    Returns:
        (Z (K, nz), ok).
    """
    return _solve(X, Y, b, rows, 1)


@jit
def solve_junctions_blocked(X, Y, b, rows):
    """:func:`solve_junctions` in panels of :data:`PANEL` columns (the same pivots)."""
    return _solve(X, Y, b, rows, PANEL)


@jit
def _solve(X, Y, b, rows, panel):
    """:func:`solve_junctions` with each step's elimination in panels of ``panel``
    columns (1: one column at a time, :func:`eliminate`; else :func:`eliminate_panels`)."""
    K, width, nz = X.shape
    row, col, ok = equilibration(X, Y, rows)
    if not ok:
        return np.zeros((K, nz)), False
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
        ck, cn = col[k], col[min(k + 1, K - 1)]  # (Y_(K-1) = 0)
        for i in range(rows[k]):  # equilibrated
            w, x, y, s = W[carry + i], X[k, i], Y[k, i], row[k, i]
            nonzero = False
            for c in range(nz):
                w[c] = (x[c] * s) * ck[c]
                w[nz + c] = (y[c] * s) * cn[c]
                nonzero = nonzero or y[c] != 0.0
            w[2 * nz] = b[k, i] * s
            coupled[carry + i] = nonzero
        if m < nz:
            return np.zeros((K, nz)), False
        done = (
            eliminate(W, m, nz, coupled)
            if panel <= 1
            else eliminate_panels(W, m, nz, coupled, panel)
        )
        if not done:
            return np.zeros((K, nz)), False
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
    return back_substitute(U, F, r, col)


@jit
def equilibration(X, Y, rows):
    """Scales of the junction rows, then of the columns of each z_k, to unit max-norm.

    Returns:
        (row (K, nz + s), col (K, nz), ok): the scaled system has entries
        (X_k)_ij row_ki col_kj and (Y_k)_ij row_ki col_(k+1)j, and z_k = col_k * its
        unknowns; ok is False when a row or a column is zero or not finite.
    """
    K, width, nz = X.shape
    row = np.zeros((K, width))
    col = np.zeros((K, nz))
    for k in range(K):
        for i in range(rows[k]):
            x, y = X[k, i], Y[k, i]
            big = 0.0
            for j in range(nz):
                big = max(big, abs(x[j]), abs(y[j]))
            if not (big > 0.0 and big < np.inf):
                return row, col, False
            row[k, i] = 1.0 / big
    # z_k's columns appear in X_k and Y_{k-1}.
    for k in range(K):
        for i in range(rows[k]):
            x, y, r = X[k, i], Y[k, i], row[k, i]
            ck = col[k]
            for j in range(nz):
                ck[j] = max(ck[j], abs(x[j] * r))
            if k + 1 < K:
                cn = col[k + 1]
                for j in range(nz):
                    cn[j] = max(cn[j], abs(y[j] * r))
    for k in range(K):
        for j in range(nz):
            if not col[k, j] > 0.0:
                return row, col, False
            col[k, j] = 1.0 / col[k, j]
    return row, col, True


@jit
def eliminate(W, m, nz, coupled):
    """Eliminate the first nz columns of W[:m] (columns nz...2nz - 1: z_{k+1}; the last:
    the right-hand side), one column at a time with partial pivoting. False when a pivot
    is zero or not finite."""
    for j in range(nz):
        piv = _pivot(W, j, m)
        if piv < 0:
            return False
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
    return True


@jit
def eliminate_panels(W, m, nz, coupled, panel):
    """:func:`eliminate` in panels of ``panel`` columns.

    A panel's columns are copied out transposed (contiguous over the rows), so that its
    pivot searches and updates run down whole columns; each pivot is applied to the
    panel's columns only and its multipliers are kept there. Then the panel's pivot rows
    are finished (a triangular update) and the rows below get the panel's updates of
    their remaining columns, two rows per pass.
    """
    rhs = 2 * nz
    P = np.empty((panel, m))  # the panel's columns, transposed; multipliers below pivots
    for j0 in range(0, nz, panel):
        j1 = min(j0 + panel, nz)
        n = j1 - j0
        for c in range(n):
            for i in range(j0, m):
                P[c, i] = W[i, j0 + c]
        any_coupled = False
        for j in range(j0, j1):
            col = P[j - j0]
            piv, best = j, abs(col[j])
            for i in range(j + 1, m):
                if abs(col[i]) > best:
                    piv, best = i, abs(col[i])
            if not (best > 0.0 and best < np.inf):
                return False
            if piv != j:
                for c in range(n):
                    P[c, j], P[c, piv] = P[c, piv], P[c, j]
                a, b = W[j], W[piv]
                for c in range(j1, rhs + 1):
                    a[c], b[c] = b[c], a[c]
                coupled[j], coupled[piv] = coupled[piv], coupled[j]
            inv = 1.0 / col[j]
            for i in range(j + 1, m):
                col[i] *= inv
            for c in range(j - j0 + 1, n):
                other, u = P[c], P[c, j]
                for i in range(j + 1, m):
                    other[i] -= col[i] * u
            if coupled[j]:
                any_coupled = True
                for i in range(j + 1, m):
                    coupled[i] = coupled[i] or col[i] != 0.0
        for t in range(j0, j1):  # the panel's pivot rows: U, then a triangular update
            row = W[t]
            for c in range(n):
                row[j0 + c] = P[c, t]
        end = rhs if any_coupled else nz
        for t in range(j0 + 1, j1):
            row = W[t]
            for s in range(j0, t):
                fac = P[s - j0, t]
                if fac != 0.0:
                    u = W[s]
                    for c in range(j1, end):
                        row[c] -= fac * u[c]
                    row[rhs] -= fac * u[rhs]
        if n == 4:  # the rows below, two per pass (each pivot row loaded once per pair)
            u0, u1, u2, u3 = W[j0], W[j0 + 1], W[j0 + 2], W[j0 + 3]
            i = j1
            while i + 1 < m:
                ra, rb = W[i], W[i + 1]
                a0, a1, a2, a3 = P[0, i], P[1, i], P[2, i], P[3, i]
                b0, b1, b2, b3 = P[0, i + 1], P[1, i + 1], P[2, i + 1], P[3, i + 1]
                for c in range(j1, end):
                    x0, x1, x2, x3 = u0[c], u1[c], u2[c], u3[c]
                    ra[c] -= a0 * x0 + a1 * x1 + a2 * x2 + a3 * x3
                    rb[c] -= b0 * x0 + b1 * x1 + b2 * x2 + b3 * x3
                x0, x1, x2, x3 = u0[rhs], u1[rhs], u2[rhs], u3[rhs]
                ra[rhs] -= a0 * x0 + a1 * x1 + a2 * x2 + a3 * x3
                rb[rhs] -= b0 * x0 + b1 * x1 + b2 * x2 + b3 * x3
                i += 2
            if i < m:
                ra = W[i]
                a0, a1, a2, a3 = P[0, i], P[1, i], P[2, i], P[3, i]
                for c in range(j1, end):
                    ra[c] -= a0 * u0[c] + a1 * u1[c] + a2 * u2[c] + a3 * u3[c]
                ra[rhs] -= a0 * u0[rhs] + a1 * u1[rhs] + a2 * u2[rhs] + a3 * u3[rhs]
        else:
            for i in range(j1, m):
                row = W[i]
                for s in range(j0, j1):
                    fac = P[s - j0, i]
                    if fac != 0.0:
                        u = W[s]
                        for c in range(j1, end):
                            row[c] -= fac * u[c]
                        row[rhs] -= fac * u[rhs]
    return True


@jit
def back_substitute(U, F, r, col):
    """z_k from the eliminated steps, last to first: U_k x_k = r_k - F_k x_{k+1}, then
    z_k = col_k x_k. Returns (Z (K, nz), ok)."""
    K, nz = r.shape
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
