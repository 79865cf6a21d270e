r"""Segment flows of the multi-segment controller, stiff segments included (numba).

The same flows as :func:`~.shift_flow.segment_flow_shifted` (the Taylor series of the
f + p + 1 columns, the other columns derived by the shift structure of Eq. (39)), with a
different redo of the segments whose series needs scaling or whose derived columns cancel:
where the summed series took more than :data:`~.expm.MAX_TAYLOR_TERMS` terms, such a
segment goes straight to the scaled and squared exponential
(:func:`~.stiff_expm.expm_stiff`). :func:`~.shift_flow.segment_flow_shifted` first sums it
column by column (:func:`~.expm.segment_flow_batched`), which stops at that many terms
unconverged and then scales and squares anyway: on the light planar chains of the scaling
study every segment, half the time of the flows (chain f = 8: 3.7 of 7.7 ms a section).

The series is a copy of :func:`~.shift_flow.flows_shifted`'s, which stays as it is: it is
the paper's method's (via :func:`~.shift_flow.shared_segment_flow`), whose figures are
kept bit for bit, and numba's fast-math code generation of a kernel can change with its
callers' and callees' code.
"""

from __future__ import annotations

import numpy as np

from ...compiled import jit
from .expm import (
    MAX_TAYLOR_TERMS,
    TAYLOR_GROWTH_MAX,
    TAYLOR_TOL,
    balanced_stack,
    segment_flow_batched,
)
from .shift_flow import DERIVATION_GROWTH_MAX, MAX_SHIFTED_TERMS, _tail_below, _times
from .stiff_expm import expm_stiff


@jit
def flows_direct(A, t, d, f, p, phi0, stack):
    """e^{t A_k} [I_nz, 0; 0, phi0] of every segment (as
    :func:`~.shift_flow.segment_flow_shifted`, arguments and result alike), stiff segments
    straight by :func:`~.stiff_expm.expm_stiff` (module docstring).

    Returns:
        (F (K, N, nz + 1), s (K,)): the flows and the squarings used.
    """
    F, redo, terms = _summed(A, t, d, f, p, phi0.reshape(1, -1), stack)
    K, N = A.shape[0], A.shape[1]
    nz = 4 * f + 2 * p
    steps = np.zeros(K, dtype=np.int64)
    idx = np.flatnonzero(redo)
    if idx.size == 0:
        return F, steps
    if terms <= MAX_TAYLOR_TERMS:  # column by column (and scaled and squared if need be)
        sub = np.ascontiguousarray(A[idx])
        Fr, sr = segment_flow_batched(sub, t, d, nz, phi0, balanced_stack(sub, t, d))
        for r in range(idx.size):
            F[idx[r]] = Fr[r]
            steps[idx[r]] = sr[r]
        return F, steps
    for k in idx:
        E, steps[k] = expm_stiff(A[k], t, d)
        for i in range(N):
            for j in range(nz):
                F[k, i, j] = E[i, j]
            acc = 0.0
            for c in range(N - nz):
                acc += E[i, nz + c] * phi0[c]
            F[k, i, nz] = acc
    return F, steps


@jit
def _summed(A, t, d, f, p, phis, stack):
    """The series and derived columns of :func:`~.shift_flow.flows_shifted` (its code),
    without its redo.

    Returns:
        (F (K, N, nz + n_phi), redo (K,), terms): the flows (not valid where redo); the
        segments whose series needs scaling or whose derived columns cancel beyond
        :data:`~.shift_flow.DERIVATION_GROWTH_MAX`; the number of terms summed.
    """
    K, N = A.shape[0], A.shape[1]
    nz, q, n_phi = 4 * f + 2 * p, f + p, phis.shape[0]
    W = q + n_phi  # the summed columns: e_r for r < q, then the [0; phi]
    B, start, cols = stack
    X = np.zeros((3, N, W, K))  # two slots for the terms (alternating), one for the sum
    for j in range(q):
        X[0, j, j, :] = 1.0
    for r in range(n_phi):
        for c in range(N - nz):
            X[0, nz + c, q + r, :] = phis[r, c] / d[nz + c]
    X[2] = X[0]
    norms = np.zeros((2, K))  # |term|^2, |sum|^2
    lanes = np.empty((2, W * K))  # the same per column and segment
    biggest = np.zeros(K)
    converged = np.zeros(K, dtype=np.bool_)
    hopeless = np.zeros(K, dtype=np.bool_)
    previous = np.full(K, np.inf)
    before = np.full(K, np.inf)  # |term|^2 of the two terms before
    total = X[2]
    n_terms = 0
    for term in range(1, MAX_SHIFTED_TERMS + 1):
        n_terms = term
        inv = 1.0 / term
        old, new = X[(term - 1) & 1], X[term & 1]
        _times(B, start, cols, nz, old, new)
        for i in range(N):  # the phi columns of M (last in each row) act on the phi columns
            e = start[i + 1] - 1
            while e >= start[i] and cols[e] >= nz:
                b = B[i, cols[e]]
                for r in range(q, W):
                    x, o = old[cols[e], r], new[i, r]
                    for k in range(K):
                        o[k] += b[k] * x[k]
                e -= 1
        norms[:, :] = 0.0
        if K == 1:  # one segment: one flat loop
            x, s = new.reshape(N * W), total.reshape(N * W)
            size, norm = 0.0, 0.0
            for i in range(N * W):
                v = x[i] * inv
                x[i] = v
                s[i] += v
                size += v * v
                norm += s[i] * s[i]
            norms[0, 0], norms[1, 0] = size, norm
        else:  # per lane (column, segment) first: one long loop per row of the terms
            lanes[:, :] = 0.0
            xf, sf = new.reshape(N, W * K), total.reshape(N, W * K)
            term_sq, sum_sq = lanes[0], lanes[1]
            for i in range(N):
                x, s = xf[i], sf[i]
                for c in range(W * K):
                    v = x[c] * inv
                    x[c] = v
                    u = s[c] + v
                    s[c] = u
                    term_sq[c] += v * v
                    sum_sq[c] += u * u
            for c in range(W):
                for k in range(K):
                    norms[0, k] += term_sq[c * K + k]
                    norms[1, k] += sum_sq[c * K + k]
        done = True
        for k in range(K):
            size = norms[0, k]
            biggest[k] = max(biggest[k], size)
            converged[k] = size <= TAYLOR_TOL**2 * norms[1, k] or (
                term >= 3 and _tail_below(size, previous[k], before[k], norms[1, k])
            )
            # A series still growing after a dozen terms needs scaling: give it up here.
            hopeless[k] = hopeless[k] or (term >= 12 and size > previous[k])
            before[k] = previous[k]
            previous[k] = size
            done = done and (converged[k] or hopeless[k])
        if done:
            break
    # The derived columns, level by level (Eq. (35)): y3|mu1 give y2|mu, y2 gives y1, y1
    # gives y; each level's columns from the previous level's.
    summed = np.empty((N, q, K))
    for i in range(N):
        for r in range(q):
            summed[i, r] = total[i, r]
    levels = (summed, np.empty((N, q, K)), np.empty((N, f, K)), np.empty((N, f, K)))
    firsts = (0, q, 2 * q, 2 * q + f)  # first column of each level in z
    growth = np.ones(K)  # product over the levels of each level's largest cancellation
    lost = np.empty(K)
    level_norms = np.empty((2, q, K))  # |M E e_j|^2, |M[i, j] E e_i|^2 per column
    for level in range(3):
        source, derived = levels[level], levels[level + 1]
        src0, dst0, n_level = firsts[level], firsts[level + 1], derived.shape[1]
        _times(B, start, cols, nz, np.ascontiguousarray(source[:, :n_level]), derived)
        level_norms[:, :, :] = 0.0
        for i in range(N):
            for c in range(n_level):
                g = derived[i, c]
                for k in range(K):
                    level_norms[0, c, k] += g[k] * g[k]
                r = 0
                while r + 3 < q:
                    b0, b1 = B[r, src0 + c], B[r + 1, src0 + c]
                    b2, b3 = B[r + 2, src0 + c], B[r + 3, src0 + c]
                    g0, g1 = summed[i, r], summed[i, r + 1]
                    g2, g3 = summed[i, r + 2], summed[i, r + 3]
                    for k in range(K):
                        g[k] -= b0[k] * g0[k] + b1[k] * g1[k] + b2[k] * g2[k] + b3[k] * g3[k]
                    r += 4
                while r < q:
                    b, g0 = B[r, src0 + c], summed[i, r]
                    for k in range(K):
                        g[k] -= b[k] * g0[k]
                    r += 1
                for k in range(K):
                    level_norms[1, c, k] += g[k] * g[k]
        lost[:] = 1.0
        for c in range(n_level):
            shift = B[dst0 + c, src0 + c]
            for i in range(N):
                g = derived[i, c]
                for k in range(K):
                    g[k] /= shift[k]
            for k in range(K):
                ratio = np.sqrt(level_norms[0, c, k] / max(level_norms[1, c, k], 1e-300))
                lost[k] = max(lost[k], ratio)
        for k in range(K):
            growth[k] *= lost[k]
    F = np.empty((K, N, nz + n_phi))  # out of balanced coordinates
    for i in range(N):
        for level in range(4):
            block, first = levels[level], firsts[level]
            for c in range(block.shape[1]):
                ratio, g = d[i] / d[first + c], block[i, c]
                for k in range(K):
                    F[k, i, first + c] = g[k] * ratio
        for r in range(n_phi):
            for k in range(K):
                F[k, i, nz + r] = total[i, q + r, k] * d[i]
    redo = np.zeros(K, dtype=np.bool_)
    for k in range(K):
        scaled = not (converged[k] and biggest[k] <= TAYLOR_GROWTH_MAX**2 * norms[1, k])
        redo[k] = scaled or not (growth[k] <= DERIVATION_GROWTH_MAX)
    return F, redo, n_terms
