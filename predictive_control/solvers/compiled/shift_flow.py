r"""Segment flows from a few columns: the shift structure of Eq. (39) (numba).

Below its f + p dense rows (Eq. (36)) the augmented matrix M = [[A_k, P_k], [0, D]] only
copies derivatives (Eq. (39)): y'' ' = y''', mu' = mu', y' ' = y'', y ' = y'. So column
y'''_i of M is its dense top part plus one entry in row y''_i, and likewise column y''_i
reaches row y'_i, column y'_i row y_i, column mu'_i row mu_i. Since E = e^{t M} commutes
with M, column j of E M = M E gives, for such a pair (j -> i with the shift entry
M[i, j]),

    E e_i = (M E e_j - sum_{r < f + p} M[r, j] E e_r) / M[i, j],

so the f + p columns of the unit states y'''_i and mu'_i (and the column of phi(0)) are all
the Taylor series has to sum: the other 3f + p columns follow, level by level (y'' from
y''', mu from mu', y' from y'', y from y'), at the cost of one product with M each.
On the 3DoF arm that is 5 of 15 columns, on the UR5 9 of 29.

Each level multiplies by M and divides by a shift entry, which amplifies the series'
rounding errors by the cancellation in that sum. It is measured (the largest term's norm
over the result's norm, per level) and a segment whose levels would lose more than
:data:`DERIVATION_GROWTH_MAX` overall is summed column by column instead
(:func:`~predictive_control.solvers.compiled.expm.segment_flow_batched`); so is a segment
whose series needs scaling. All in balanced coordinates (as the rest of
:mod:`~predictive_control.solvers.compiled.expm`), all segments at once (the segment
index innermost).
"""

from __future__ import annotations

import numpy as np

from ...compiled import jit
from .expm import (
    TAYLOR_GROWTH_MAX,
    TAYLOR_TOL,
    balanced_stack,
    expm_balanced,
    segment_flow_batched,
)

DERIVATION_GROWTH_MAX = 100.0
"""Most cancellation a derived column may carry: the product over its levels of |M E e_j|
over |M[i, j] E e_i|, by which the summed columns' rounding errors grow. Measured against
40-digit exponentials: 2-20 on the benchmark arms, the UR5 and the Panda (derived columns
within 1e-13 of the exact ones), 58 on a light 4-link chain (2e-14), 240-940 on an 8-link
one (errors up to 6e-8: summed column by column instead)."""

TAIL_RATIO_MAX = 0.25
"""Largest ratio of successive Taylor terms for which the series may stop on its
predicted tail (:func:`_tail_below`)."""

MAX_SHIFTED_TERMS = 60
"""Most Taylor terms of the few summed columns (cheap: a light 4-link chain needs 41
without scaling, where the whole matrix would be scaled and squared three times)."""


@jit
def _tail_below(size, previous, before, norm):
    """Whether the rest of a Taylor series is below the round-off already: the geometric
    tail of the term (|term|^2 = ``size``) with the larger of the last two term ratios r
    (from ``previous``, ``before``) is |term| r / (1 - r) <= TAYLOR_TOL |sum| (|sum|^2 =
    ``norm``). Trusted only for r <= :data:`TAIL_RATIO_MAX`, where the terms fall fast
    (a term ratio is about rho(B) / j); the plain test |term| <= TAYLOR_TOL |sum| stops
    one term later at most."""
    r2 = max(size / previous, previous / before)
    if not r2 <= TAIL_RATIO_MAX**2:
        return False
    r = np.sqrt(r2)
    return size * r2 <= (TAYLOR_TOL * (1.0 - r)) ** 2 * norm


@jit
def _rows_times(B, start, cols, nz, X, out):
    """out[i, c, k] = sum_j B[i, j, k] X[j, c, k] over the row pattern's columns j < nz,
    for every row i, column c and segment k (four nonzeros per pass: fewer loads and
    stores of the output row). X and out are distinct arrays."""
    K, C = out.shape[2], out.shape[1]
    for i in range(out.shape[0]):
        acc = out[i]
        acc[:, :] = 0.0
        e, end = start[i], start[i + 1]
        while end > e and cols[end - 1] >= nz:
            end -= 1
        while e + 3 < end:
            b0, b1, b2, b3 = B[i, cols[e]], B[i, cols[e + 1]], B[i, cols[e + 2]], B[i, cols[e + 3]]
            x0, x1, x2, x3 = X[cols[e]], X[cols[e + 1]], X[cols[e + 2]], X[cols[e + 3]]
            for c in range(C):
                a, p0, p1, p2, p3 = acc[c], x0[c], x1[c], x2[c], x3[c]
                for k in range(K):
                    a[k] += b0[k] * p0[k] + b1[k] * p1[k] + b2[k] * p2[k] + b3[k] * p3[k]
            e += 4
        while e < end:
            b, x = B[i, cols[e]], X[cols[e]]
            for c in range(C):
                a, p0 = acc[c], x[c]
                for k in range(K):
                    a[k] += b[k] * p0[k]
            e += 1


@jit
def _rows_times_one(B, start, cols, nz, X, out):
    """:func:`_rows_times` for one segment (K = 1): the columns innermost, four nonzeros
    per pass."""
    N, C = out.shape[0], out.shape[1]
    B2, X2, out2 = B.reshape(N, B.shape[1]), X.reshape(X.shape[0], C), out.reshape(N, C)
    for i in range(N):
        acc, b = out2[i], B2[i]
        acc[:] = 0.0
        e, end = start[i], start[i + 1]
        while end > e and cols[end - 1] >= nz:
            end -= 1
        while e + 3 < end:
            j0, j1, j2, j3 = cols[e], cols[e + 1], cols[e + 2], cols[e + 3]
            b0, b1, b2, b3 = b[j0], b[j1], b[j2], b[j3]
            x0, x1, x2, x3 = X2[j0], X2[j1], X2[j2], X2[j3]
            for c in range(C):
                acc[c] += b0 * x0[c] + b1 * x1[c] + b2 * x2[c] + b3 * x3[c]
            e += 4
        while e < end:
            bj, x = b[cols[e]], X2[cols[e]]
            for c in range(C):
                acc[c] += bj * x[c]
            e += 1


@jit
def _times(B, start, cols, nz, X, out):
    """out = M X over the columns j < nz (:func:`_rows_times`; one segment: its own loop)."""
    if out.shape[2] == 1:
        _rows_times_one(B, start, cols, nz, X, out)
    else:
        _rows_times(B, start, cols, nz, X, out)


@jit
def segment_flow_shifted(A, t, d, f, p, phi0, stack):
    """e^{t A_k} [I_nz, 0; 0, phi0] of every segment (as
    :func:`~predictive_control.solvers.compiled.expm.segment_flow`), from the Taylor
    series of f + p + 1 columns and the shift structure (module docstring).

    Args:
        A: Augmented matrices [[A_k, P_k], [0, D]], (K, N, N), N = nz + n, nz = 4f + 2p.
        t: Segment length [s]. d: Balancing diagonal, (N,). f, p: Sizes of y and mu.
        phi0: phi(0), (n,). stack: :func:`~.expm.balanced_stack` of (A, t, d).

    Returns:
        (F (K, N, nz + 1), s (K,)): the flows and the squarings used.
    """
    F, steps, _ = flows_shifted(A, t, d, f, p, phi0.reshape(1, -1), stack)
    return F, steps


@jit
def shared_segment_flow(A, t, d, f, p, phi_starts, phih):
    """The flows of K segments whose matrices are one matrix moved along the basis:
    A_k = [[A, P e^{kh D}], [0, D]] (the sub-intervals of one linearisation,
    :mod:`~predictive_control.solvers.one_linearisation`). Then A_k = S_k^-1 A_0 S_k with
    S_k = diag(I, e^{kh D}), so e^{t A_k} = S_k^-1 e^{t A_0} S_k: every segment has the
    unit columns of segment 0, and its phi column is segment 0's flow of
    [0; e^{kh D} phi(0)] = [0; phi(kh)] (whose phi part e^{t D} phi(0) = phi(t)). One
    series for all segments, on f + p + K columns.

    Args:
        A: The segments' augmented matrices, (K, N, N) (only A[0] is read).
        t, d, f, p: As :func:`segment_flow_shifted`.
        phi_starts: phi(kh) of every segment, (K, n). phih: phi(t), (n,).

    Returns:
        (F (K, N, nz + 1), s (K,)) as :func:`segment_flow_shifted`.
    """
    K, N = A.shape[0], A.shape[1]
    nz = 4 * f + 2 * p
    first = np.ascontiguousarray(A[:1])
    one, steps, _ = flows_shifted(first, t, d, f, p, phi_starts, balanced_stack(first, t, d))
    F = np.empty((K, N, nz + 1))
    for k in range(K):
        for i in range(nz):
            for j in range(nz):
                F[k, i, j] = one[0, i, j]
            F[k, i, nz] = one[0, i, nz + k]
        for i in range(nz, N):
            for j in range(nz):
                F[k, i, j] = 0.0
            F[k, i, nz] = phih[i - nz]
    return F, np.full(K, steps[0])


@jit
def flows_shifted(A, t, d, f, p, phis, stack):
    """e^{t A_k} [I_nz, 0; 0, phis^T] of every segment: the unit columns and one column
    per row of ``phis`` (n_phi, n), from the Taylor series of f + p + n_phi columns.

    Returns:
        (F (K, N, nz + n_phi), s (K,), growth (K,)): the flows, the squarings used and
        each segment's measured cancellation of the derived columns (those above
        :data:`DERIVATION_GROWTH_MAX` were summed column by column instead).
    """
    F, redo, _, growth = _summed(A, t, d, f, p, phis, stack)
    K, nz, n_phi = A.shape[0], 4 * f + 2 * p, phis.shape[0]
    steps = np.zeros(K, dtype=np.int64)
    idx = np.flatnonzero(redo)
    if idx.size > 0 and n_phi == 1:  # column by column (and scaled and squared if need be)
        sub = np.ascontiguousarray(A[idx])
        Fr, sr = segment_flow_batched(sub, t, d, nz, phis[0], balanced_stack(sub, t, d))
        for r in range(idx.size):
            F[idx[r]] = Fr[r]
            steps[idx[r]] = sr[r]
    elif idx.size > 0:  # the whole exponential, scaled and squared
        for k in idx:
            E, steps[k] = expm_balanced(A[k], t, d)
            F[k, :, :nz] = E[:, :nz]
            F[k, :, nz:] = np.ascontiguousarray(E[:, nz:]) @ np.ascontiguousarray(phis.T)
    return F, steps, growth


@jit
def _summed(A, t, d, f, p, phis, stack):
    """The series and derived columns of :func:`flows_shifted`, without its redo.

    Returns:
        (F (K, N, nz + n_phi), redo (K,), terms, growth (K,)): the flows (not valid where
        redo); the segments whose series needs scaling or whose derived columns cancel
        beyond :data:`DERIVATION_GROWTH_MAX`; the number of terms summed; each segment's
        measured cancellation of the derived columns.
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
    return F, redo, n_terms, growth
