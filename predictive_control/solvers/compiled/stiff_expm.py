r"""The exponential of a stiff segment, scaled and squared less (numba).

A light planar chain's balanced segment matrix B = h diag(d)^-1 A diag(d) is far from
normal: ||B||_1 ~ 2000 while its spectral radius is ~8 and ||B^k||_1^{1/k} falls to ~35
by k = 4 (the 8-link chain of the scaling study). :func:`~.expm.expm_balanced` scales by
||B||_1 (s = 9 to 12 squarings there); here s comes from
alpha = max(||B^3||^{1/3}, ||B^4||^{1/4}) instead, the bound on the Taylor series' tail
of Al-Mohy and Higham (SIAM J. Matrix Anal. Appl. 31, 2009), with the same target
alpha / 2^s <= 4 and the same acceptance of the series (converged within
:data:`~.expm.MAX_TAYLOR_TERMS` terms, no cancellation beyond
:data:`~.expm.TAYLOR_GROWTH_MAX`; else one more squaring). The powers B^2 ... B^4 that the
estimate needs are the series' first terms. Each squaring costs a dense product of N^3,
a term of the series only the nonzeros of B times N.

:func:`~.expm.expm_balanced` stays the exponential of the paper's method (its figures bit
for bit); this one serves the multi-segment controller's stiff segments
(:func:`~.shift_flow.flows_direct`).
"""

from __future__ import annotations

import numpy as np

from ...compiled import jit
from .expm import (
    MAX_SUBSTEP_EXPONENT,
    MAX_TAYLOR_TERMS,
    TAYLOR_GROWTH_MAX,
    TAYLOR_TOL,
    _balanced_pattern,
    _norm_fro,
)

ESTIMATE_POWERS = 4
"""The powers of B whose norms give the scaling (B^3 and B^4: alpha_3 of Al-Mohy and
Higham)."""


@jit
def _norm_1(X):
    """max column sum of |X|."""
    best = 0.0
    sums = np.zeros(X.shape[1])
    for i in range(X.shape[0]):
        for c in range(X.shape[1]):
            sums[c] += abs(X[i, c])
    for c in range(X.shape[1]):
        best = max(best, sums[c])
    return best


@jit
def _square_into(S, out):
    """out = S @ S, four rows of out per pass (each row of S loaded once per four)."""
    n = S.shape[0]
    i = 0
    while i + 3 < n:
        o0, o1, o2, o3 = out[i], out[i + 1], out[i + 2], out[i + 3]
        o0[:] = 0.0
        o1[:] = 0.0
        o2[:] = 0.0
        o3[:] = 0.0
        for j in range(n):
            a0, a1, a2, a3, row = S[i, j], S[i + 1, j], S[i + 2, j], S[i + 3, j], S[j]
            for c in range(n):
                x = row[c]
                o0[c] += a0 * x
                o1[c] += a1 * x
                o2[c] += a2 * x
                o3[c] += a3 * x
        i += 4
    while i < n:
        o = out[i]
        o[:] = 0.0
        for j in range(n):
            a, row = S[i, j], S[j]
            for c in range(n):
                o[c] += a * row[c]
        i += 1


@jit
def _sparse_times(start, cols, vals, X, scale, out):
    """out = scale * B @ X with B given by its row pattern (as :func:`~.expm._sparse_matmul`),
    four nonzeros of a row per pass over the output row (fewer loads and stores of it)."""
    n, r = out.shape
    for i in range(n):
        o = out[i]
        o[:] = 0.0
        e, end = start[i], start[i + 1]
        while e + 3 < end:
            a0, a1 = vals[e] * scale, vals[e + 1] * scale
            a2, a3 = vals[e + 2] * scale, vals[e + 3] * scale
            x0, x1, x2, x3 = X[cols[e]], X[cols[e + 1]], X[cols[e + 2]], X[cols[e + 3]]
            for c in range(r):
                o[c] += a0 * x0[c] + a1 * x1[c] + a2 * x2[c] + a3 * x3[c]
            e += 4
        while e < end:
            a, x = vals[e] * scale, X[cols[e]]
            for c in range(r):
                o[c] += a * x[c]
            e += 1


@jit
def expm_stiff(A, t, d):
    """e^{t A} by balanced Taylor series with scaling and squaring, the scaling from the
    norms of B's powers (module docstring).

    Args:
        A: (N, N). t: Time [s]. d: Balancing diagonal (powers of two), (N,).

    Returns:
        (e^{t A}, s): the exponential and the squarings used.
    """
    n = A.shape[0]
    start, cols, vals = _balanced_pattern(A, t, d)
    powers = np.empty((ESTIMATE_POWERS + 1, n, n))  # B^0 ... B^4
    powers[0] = 0.0
    for i in range(n):
        powers[0, i, i] = 1.0
    alpha = 0.0
    for k in range(1, ESTIMATE_POWERS + 1):
        _sparse_times(start, cols, vals, powers[k - 1], 1.0, powers[k])
        if k >= ESTIMATE_POWERS - 1:
            alpha = max(alpha, _norm_1(powers[k]) ** (1.0 / k))
    s = 0
    while alpha > 4.0 * 2.0**s and s < MAX_SUBSTEP_EXPONENT:
        s += 1
    S = np.empty((n, n))
    T = np.empty((n, n))
    T_next = np.empty((n, n))
    while True:
        scale = 2.0 ** (-s)
        S[:, :] = powers[0]
        biggest, total, factor = 0.0, 1.0, 1.0
        converged = False
        for k in range(1, MAX_TAYLOR_TERMS + 1):
            factor *= scale / k
            if k <= ESTIMATE_POWERS:  # B^k / (2^(sk) k!) from the powers
                for i in range(n):
                    for c in range(n):
                        T[i, c] = powers[k, i, c] * factor
            else:
                _sparse_times(start, cols, vals, T, scale / k, T_next)
                T, T_next = T_next, T
            S += T
            size = _norm_fro(T)
            total = _norm_fro(S)
            biggest = max(biggest, size)
            if size <= TAYLOR_TOL * total:
                converged = True
                break
        if (converged and biggest <= TAYLOR_GROWTH_MAX * total) or s >= MAX_SUBSTEP_EXPONENT:
            break
        s += 1
    for _ in range(s):
        _square_into(S, T_next)
        S, T_next = T_next, S
    E = np.empty((n, n))
    for i in range(n):
        for j in range(n):
            E[i, j] = S[i, j] * d[i] / d[j]
    return E, s
