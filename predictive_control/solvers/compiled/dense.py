"""Small dense linear algebra for the compiled section solve (numba): pivoting, Gaussian
elimination, products. Plain loops on the 3x3 to 40x40 matrices of one segment, where a
numpy call would cost more in dispatch than in arithmetic."""

from __future__ import annotations

import numpy as np

from ...compiled import jit


@jit
def _pivot(A, j, m):
    """Row of the largest |A[i, j]|, j <= i < m (partial pivoting); -1 when that entry is
    zero or not finite."""
    piv, best = j, abs(A[j, j])
    for i in range(j + 1, m):
        if abs(A[i, j]) > best:
            piv, best = i, abs(A[i, j])
    return piv if (best > 0.0 and best < np.inf) else -1


@jit
def _gauss_solve(A, B):
    """Solve A X = B in place by Gaussian elimination with partial pivoting.

    A (n, n) and B (n, r) are overwritten; B holds X on return. Returns False when a
    pivot is exactly zero or not finite.
    """
    n, r = A.shape[0], B.shape[1]
    for j in range(n):
        piv = _pivot(A, j, n)
        if piv < 0:
            return False
        if piv != j:
            for c in range(n):
                A[j, c], A[piv, c] = A[piv, c], A[j, c]
            for c in range(r):
                B[j, c], B[piv, c] = B[piv, c], B[j, c]
        inv = 1.0 / A[j, j]
        for i in range(j + 1, n):
            fac = A[i, j] * inv
            if fac != 0.0:
                for c in range(j + 1, n):
                    A[i, c] -= fac * A[j, c]
                for c in range(r):
                    B[i, c] -= fac * B[j, c]
    for j in range(n - 1, -1, -1):
        inv = 1.0 / A[j, j]
        for c in range(r):
            acc = B[j, c]
            for i in range(j + 1, n):
                acc -= A[j, i] * B[i, c]
            B[j, c] = acc * inv
    return True


@jit
def _max_abs(A):
    """max |A_ij| of a 2-D array (NaN if any entry is NaN), without a temporary."""
    big = 0.0
    for i in range(A.shape[0]):
        for j in range(A.shape[1]):
            x = abs(A[i, j])
            if x > big:
                big = x
            elif x != x:
                return np.nan
    return big


@jit
def _matmul(A, B, out):
    """out = A @ B (loops ordered for contiguous inner access)."""
    n, m, r = A.shape[0], A.shape[1], B.shape[1]
    for i in range(n):
        for c in range(r):
            out[i, c] = 0.0
        for j in range(m):
            a = A[i, j]
            if a != 0.0:
                for c in range(r):
                    out[i, c] += a * B[j, c]


@jit
def _tmm(X, Y):
    """X^T Y for 2-D arrays."""
    out = np.empty((X.shape[1], Y.shape[1]))
    _tmm_into(X, Y, out)
    return out


@jit
def _tmm_into(X, Y, out):
    """out = X^T Y for 2-D arrays (no allocation)."""
    out[:, :] = 0.0
    for e in range(X.shape[0]):
        for i in range(X.shape[1]):
            x = X[e, i]
            if x != 0.0:
                for j in range(Y.shape[1]):
                    out[i, j] += x * Y[e, j]
