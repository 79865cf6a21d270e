"""Block elimination of the junction system (numba).

The rows of :func:`~predictive_control.solvers.compiled.junction.junction_blocks` are
equilibrated, then eliminated segment by segment: step k removes z_k from the 2f rows
carried over from step k - 1 and segment k's own rows (nz + 2f rows, nz pivots with
partial pivoting: the pivot candidates of a banded LU of the whole system), and the 2f
rows left carry on to z_{k+1}; back substitution gives every z_k. O(K nz^3), never the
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
        X, Y (K, nz + 2f, nz), b (K, nz + 2f), rows (K,): as returned by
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
    col, ok = equilibrate(X, Y, b, rows)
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
def equilibrate(X, Y, b, rows):
    """Scale the junction rows, then the columns of each z_k, to unit max-norm (in place).

    Returns:
        (col (K, nz), ok): the column scales (z_k = col_k * the scaled unknowns); ok is
        False when a row or a column is zero or not finite.
    """
    K, _, nz = X.shape
    col = np.zeros((K, nz))
    for k in range(K):
        for i in range(rows[k]):
            big = 0.0
            for j in range(nz):
                big = max(big, abs(X[k, i, j]), abs(Y[k, i, j]))
            if not (big > 0.0 and big < np.inf):
                return col, False
            inv = 1.0 / big
            for j in range(nz):
                X[k, i, j] *= inv
                Y[k, i, j] *= inv
            b[k, i] *= inv
    # z_k's columns appear in X_k and Y_{k-1} (rows scanned in storage order).
    for k in range(K):
        for i in range(rows[k]):
            for j in range(nz):
                col[k, j] = max(col[k, j], abs(X[k, i, j]))
                if k + 1 < K:
                    col[k + 1, j] = max(col[k + 1, j], abs(Y[k, i, j]))
    for k in range(K):
        for j in range(nz):
            if not col[k, j] > 0.0:
                return col, False
            col[k, j] = 1.0 / col[k, j]
    for k in range(K):
        for i in range(rows[k]):
            for j in range(nz):
                X[k, i, j] *= col[k, j]
                if k + 1 < K:
                    Y[k, i, j] *= col[k + 1, j]
    return col, True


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

    Within a panel, each pivot is found and applied to the panel's columns only, its
    multipliers kept in the eliminated entries; then the panel's pivot rows are finished
    (a triangular update) and every row below gets the panel's updates of its remaining
    columns in one pass.
    """
    rhs = 2 * nz
    for j0 in range(0, nz, panel):
        j1 = min(j0 + panel, nz)
        any_coupled = False
        for j in range(j0, j1):
            piv = _pivot(W, j, m)
            if piv < 0:
                return False
            if piv != j:  # (the panel's multipliers move with their rows)
                for c in range(j0, rhs + 1):
                    W[j, c], W[piv, c] = W[piv, c], W[j, c]
                coupled[j], coupled[piv] = coupled[piv], coupled[j]
            inv = 1.0 / W[j, j]
            any_coupled = any_coupled or coupled[j]
            for i in range(j + 1, m):
                fac = W[i, j] * inv
                W[i, j] = fac
                if fac != 0.0:
                    for c in range(j + 1, j1):
                        W[i, c] -= fac * W[j, c]
                    coupled[i] = coupled[i] or coupled[j]
        end = rhs if any_coupled else nz
        for t in range(j0 + 1, j1):  # the panel's pivot rows: a triangular update
            row = W[t]
            for s in range(j0, t):
                fac = row[s]
                if fac != 0.0:
                    u = W[s]
                    for c in range(j1, end):
                        row[c] -= fac * u[c]
                    row[rhs] -= fac * u[rhs]
        n = j1 - j0
        for i in range(j1, m):  # every row below, in one pass per row
            row = W[i]
            if n == 4:
                l0, l1, l2, l3 = row[j0], row[j0 + 1], row[j0 + 2], row[j0 + 3]
                u0, u1, u2, u3 = W[j0], W[j0 + 1], W[j0 + 2], W[j0 + 3]
                for c in range(j1, end):
                    row[c] -= l0 * u0[c] + l1 * u1[c] + l2 * u2[c] + l3 * u3[c]
                row[rhs] -= l0 * u0[rhs] + l1 * u1[rhs] + l2 * u2[rhs] + l3 * u3[rhs]
            else:
                for s in range(j0, j1):
                    fac = row[s]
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
