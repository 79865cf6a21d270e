r"""Matrix exponentials of the segments' augmented systems (numba).

Each segment's state w = [z; phi] obeys w' = [[A_k, P_k], [0, D]] w (Van Loan), so one
exponential per segment gives its flow. The augmented matrices are badly scaled
(|h A|_1 ~ 5e4 with a spectral radius ~0.4 on the 3DoF arm) and sparse (below the f + p
rows of Eq. (36) only shifted identities, Eq. (39)). They are balanced by a diagonal
similarity in powers of two (Parlett-Reinsch, exact in floating point); then the Taylor
series of e^{B} is summed on just the columns the junction system needs (Phi_k and
Gamma_k phi(0)), each product costing only the nonzeros of B, for all segments at once
(:func:`segment_flow_batched`); a segment whose series would need many terms or cancel gets
scaling and squaring of its whole matrix (:func:`expm_balanced`). As with Al-Mohy and
Higham's expm_multiply, it is the growth of the powers B^k X, not ||B||, that decides: here
||B||_1 ~ 3 but the series converges in ~14 terms without scaling.
"""

from __future__ import annotations

import numpy as np

from ...compiled import jit
from .dense import _matmul

TAYLOR_GROWTH_MAX = 100.0
"""A Taylor term larger than this times the sum means cancellation: scale and square."""

TAYLOR_TOL = 1.1e-16
"""The series stops when a term's norm is below this times the sum's (balanced coordinates)."""

MAX_TAYLOR_TERMS = 30
"""More terms than this: scale and square."""

MAX_VECTOR_TERMS = 60
"""Most terms of a series on a state vector (the states within the segments): cheap, so
a light chain's segments (41 terms) need no exponential of the whole matrix."""

MAX_SUBSTEP_EXPONENT = 20


@jit
def balance(A):
    """Diagonal d (powers of two) such that diag(d)^-1 A diag(d) has balanced rows/columns.

    Parlett-Reinsch iteration (as LAPACK's gebal without permutations); exact in floating
    point, so any result is a valid similarity and only efficiency depends on it.
    """
    n = A.shape[0]
    B = A.copy()
    d = np.ones(n)
    for _ in range(100):
        done = True
        for i in range(n):
            c, r = 0.0, 0.0
            for j in range(n):
                if j != i:
                    c += abs(B[j, i])
                    r += abs(B[i, j])
            if c == 0.0 or r == 0.0:
                continue
            total = c + r
            scale = 1.0
            while c < 0.5 * r:
                scale *= 2.0
                c *= 4.0
            while c >= 2.0 * r:
                scale *= 0.5
                c *= 0.25
            if (c + r) / scale < 0.95 * total:
                done = False
                d[i] *= scale
                for j in range(n):
                    B[i, j] /= scale
                    B[j, i] *= scale
        if done:
            break
    return d


@jit
def _sparse_matmul(start, cols, vals, X, scale, out):
    """out = scale * B @ X with B given by its row pattern."""
    n, r = out.shape
    for i in range(n):
        o = out[i]
        o[:] = 0.0
        for e in range(start[i], start[i + 1]):
            a = vals[e] * scale
            x = X[cols[e]]
            for c in range(r):
                o[c] += a * x[c]


@jit
def _norm_fro(X):
    """Frobenius norm of a 2-D array (a sum of squares vectorises; a running max does not)."""
    total = 0.0
    for i in range(X.shape[0]):
        for c in range(X.shape[1]):
            total += X[i, c] * X[i, c]
    return np.sqrt(total)


@jit
def _balanced_pattern(A, t, d):
    """Row pattern (start offsets, columns, values) of B = t diag(d)^-1 A diag(d)."""
    n = A.shape[0]
    start = np.zeros(n + 1, dtype=np.int64)
    cols = np.empty(n * n, dtype=np.int64)
    vals = np.empty(n * n)
    nnz = 0
    for i in range(n):
        inv = t / d[i]
        for j in range(n):
            a = A[i, j]
            if a != 0.0:
                cols[nnz] = j
                vals[nnz] = a * d[j] * inv
                nnz += 1
        start[i + 1] = nnz
    return start, cols, vals


@jit
def expm_balanced(A, t, d):
    """e^{t A} by balanced Taylor series with scaling and squaring (the whole matrix).

    B = t diag(d)^-1 A diag(d); the series of B / 2^s is summed until its terms fall
    below the round-off, then squared s times. s starts from ||B||_1 / 2^s <= 4 and grows
    when the series needs more than :data:`MAX_TAYLOR_TERMS` terms or cancels.

    Returns:
        (e^{t A}, s).
    """
    n = A.shape[0]
    start, cols, vals = _balanced_pattern(A, t, d)
    col_sums = np.zeros(n)  # ||B||_1 from the pattern
    for i in range(n):
        for e in range(start[i], start[i + 1]):
            col_sums[cols[e]] += abs(vals[e])
    norm = np.max(col_sums)
    s = 0
    while norm > 4.0 * 2.0**s and s < MAX_SUBSTEP_EXPONENT:
        s += 1
    S = np.empty((n, n))
    T = np.empty((n, n))
    T_next = np.empty((n, n))
    while True:
        scale = 2.0 ** (-s)
        S[:, :] = 0.0
        for i in range(n):
            S[i, i] = 1.0
        T[:, :] = S
        biggest, total = 0.0, 1.0
        converged = False
        for k in range(1, MAX_TAYLOR_TERMS + 1):
            _sparse_matmul(start, cols, vals, T, scale / k, T_next)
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
        _matmul(S, S, T_next)
        S, T_next = T_next, S
    E = np.empty((n, n))
    for i in range(n):
        for j in range(n):
            E[i, j] = S[i, j] * d[i] / d[j]
    return E, s


@jit
def segment_flow(A, t, d, nz, phi0):
    """e^{t A_k} [I_nz, 0; 0, phi0] of every segment, shape (K, N, nz + 1), one segment at
    a time by :func:`expm_balanced` (the path for segments whose series needs scaling).

    Column j < nz is the flow of the unit state e_j, column nz that of [0; phi(0)]: so
    w_k(t) = F_k[:, :nz] z_k(0) + F_k[:, nz] (Van Loan: z_k(t) = Phi_k z_k(0) +
    Gamma_k phi(0) and phi(t) below).

    Returns:
        (F (K, N, nz + 1), s (K,)): the flows and the squarings used.
    """
    K, N = A.shape[0], A.shape[1]
    F = np.empty((K, N, nz + 1))
    steps = np.empty(K, dtype=np.int64)
    for k in range(K):
        E, steps[k] = expm_balanced(A[k], t, d)
        for i in range(N):
            for j in range(nz):
                F[k, i, j] = E[i, j]
            acc = 0.0
            for c in range(N - nz):
                acc += E[i, nz + c] * phi0[c]
            F[k, i, nz] = acc
    return F, steps


@jit
def balanced_stack(A, t, d):
    """t diag(d)^-1 A_k diag(d) of every segment with the segment index last, (N, N, K),
    and the union of the rows' nonzero patterns (start offsets, columns)."""
    K, N = A.shape[0], A.shape[1]
    B = np.empty((N, N, K))
    start = np.zeros(N + 1, dtype=np.int64)
    cols = np.empty(N * N, dtype=np.int64)
    nnz = 0
    for i in range(N):
        for j in range(N):
            scale = t * d[j] / d[i]
            used = False
            for k in range(K):
                B[i, j, k] = A[k, i, j] * scale
                used = used or A[k, i, j] != 0.0
            if used:
                cols[nnz] = j
                nnz += 1
        start[i + 1] = nnz
    return B, start, cols


@jit
def segment_flow_batched(A, t, d, nz, phi0, stack):
    """:func:`segment_flow` with the segment index innermost, so that every product of
    the Taylor series is one loop over all K segments at once (SIMD across segments).

    All segments share the union of their nonzero patterns and the balancing d
    (``stack`` from :func:`balanced_stack`). The phi rows of the block vanish outside
    column nz, so the phi columns of B act on that column alone. The series runs until
    every segment's term is below the round-off; a segment whose series would need
    scaling (or cancels) is redone alone by :func:`segment_flow`.

    Returns:
        (F (K, N, nz + 1), s (K,)) as :func:`segment_flow`.
    """
    K, N = A.shape[0], A.shape[1]
    W = nz + 1
    B, start, cols = stack
    # Two slots for the terms (alternating) and one for the sum: the loops below touch
    # two arrays only, few enough for LLVM to vectorise them with its runtime alias checks.
    X = np.zeros((3, N, W, K))
    for j in range(nz):
        X[0, j, j, :] = 1.0  # unit states (balanced coordinates)
    for c in range(N - nz):
        X[0, nz + c, nz, :] = phi0[c] / d[nz + c]
    X[2] = X[0]
    # Rows 0..W-1: one row of the next term; rows W, W + 1: |term|^2 and |sum|^2.
    acc = np.empty((W + 2, K))
    biggest = np.zeros(K)
    converged = np.zeros(K, dtype=np.bool_)
    hopeless = np.zeros(K, dtype=np.bool_)
    previous = np.full(K, np.inf)
    for term in range(1, MAX_TAYLOR_TERMS + 1):
        inv = 1.0 / term
        old, new = (term - 1) & 1, term & 1
        acc[W:, :] = 0.0
        for i in range(N):
            acc[:W, :] = 0.0
            for e in range(start[i], start[i + 1]):
                j = cols[e]
                b = B[i, j]
                if j < nz:
                    for c in range(W):
                        for k in range(K):
                            acc[c, k] += b[k] * X[old, j, c, k]
                else:
                    for k in range(K):
                        acc[nz, k] += b[k] * X[old, j, nz, k]
            for c in range(W):
                for k in range(K):
                    x = acc[c, k] * inv
                    X[new, i, c, k] = x
                    x_sum = X[2, i, c, k] + x
                    X[2, i, c, k] = x_sum
                    acc[W, k] += x * x
                    acc[W + 1, k] += x_sum * x_sum
        done = True
        for k in range(K):
            size, total = acc[W, k], acc[W + 1, k]
            biggest[k] = max(biggest[k], size)
            converged[k] = size <= TAYLOR_TOL**2 * total
            # A series still growing after a dozen terms needs scaling: give it up here.
            hopeless[k] = hopeless[k] or (term >= 12 and size > previous[k])
            previous[k] = size
            done = done and (converged[k] or hopeless[k])
        if done:
            break
    S = X[2]
    total = acc[W + 1]
    F = np.empty((K, N, W))
    steps = np.zeros(K, dtype=np.int64)
    for i in range(N):
        for j in range(nz):
            ratio = d[i] / d[j]
            for k in range(K):
                F[k, i, j] = S[i, j, k] * ratio
        for k in range(K):
            F[k, i, nz] = S[i, nz, k] * d[i]
    for k in range(K):  # segments that need scaling or cancel are redone alone
        if not (converged[k] and biggest[k] <= TAYLOR_GROWTH_MAX**2 * total[k]):
            Fk, sk = segment_flow(A[k : k + 1], t, d, nz, phi0)
            F[k] = Fk[0]
            steps[k] = sk[0]
    return F, steps


@jit
def states_within_batched(A, starts, t, d, thetas, stack):
    """:func:`states_within` with the segment index innermost (one vector series for all
    segments and fractions; ``stack`` from :func:`balanced_stack`)."""
    K, N = starts.shape
    n_theta = thetas.shape[0]
    B, start, cols = stack
    # Slots 0, 1: the terms (alternating); 2: their sum; 3...: the states at the thetas.
    # (Few arrays in the loops: LLVM vectorises them.)
    X = np.empty((3 + n_theta, N, K))
    for i in range(N):
        for k in range(K):
            X[0, i, k] = starts[k, i] / d[i]
    for s in range(1, 3 + n_theta):
        X[s] = X[0]
    norms = np.empty((2, K))  # |term|^2, |sum|^2
    biggest = np.zeros(K)
    converged = np.zeros(K, dtype=np.bool_)
    power = np.ones(n_theta)
    for j in range(1, MAX_VECTOR_TERMS + 1):
        inv = 1.0 / j
        old, new = (j - 1) & 1, j & 1
        for m in range(n_theta):
            power[m] *= thetas[m]
        norms[:, :] = 0.0
        for i in range(N):
            for k in range(K):
                X[new, i, k] = 0.0
            for e in range(start[i], start[i + 1]):
                c = cols[e]
                for k in range(K):
                    X[new, i, k] += B[i, c, k] * X[old, c, k]
            for k in range(K):
                x = X[new, i, k] * inv
                X[new, i, k] = x
                x_sum = X[2, i, k] + x
                X[2, i, k] = x_sum
                norms[0, k] += x * x
                norms[1, k] += x_sum * x_sum
            for m in range(n_theta):
                pm = power[m]
                for k in range(K):
                    X[3 + m, i, k] += pm * X[new, i, k]
        done = True
        for k in range(K):
            biggest[k] = max(biggest[k], norms[0, k])
            converged[k] = norms[0, k] <= TAYLOR_TOL**2 * norms[1, k]
            done = done and converged[k]
        if done:
            break
    acc = X[3:]
    norm = norms[1]
    out = np.empty((n_theta, K, N))
    for m in range(n_theta):
        for i in range(N):
            for k in range(K):
                out[m, k, i] = acc[m, i, k] * d[i]
    for k in range(K):
        if not (converged[k] and biggest[k] <= TAYLOR_GROWTH_MAX**2 * norm[k]):
            out[:, k] = states_within(A[k : k + 1], starts[k : k + 1], t, d, thetas)[:, 0]
    return out


@jit
def states_within(A, starts, t, d, thetas):
    """w_k(theta t) of every segment for fractions theta in (0, 1]: shape (n_theta, K, N).

    One vector series per segment serves all fractions (its terms B^k w / k! are shared);
    where it needs more than :data:`MAX_VECTOR_TERMS` terms or cancels, the state comes
    from the scaled and squared exponential (:func:`expm_balanced`).
    """
    K, N = starts.shape
    n_theta = thetas.shape[0]
    out = np.empty((n_theta, K, N))
    term = np.empty(N)
    nxt = np.empty(N)
    total = np.empty(N)
    power = np.empty(n_theta)
    for k in range(K):
        start, cols, vals = _balanced_pattern(A[k], t, d)
        for i in range(N):
            term[i] = starts[k, i] / d[i]
            total[i] = term[i]
        for m in range(n_theta):
            power[m] = 1.0
            for i in range(N):
                out[m, k, i] = term[i]
        biggest, size, norm = 0.0, 0.0, 0.0
        converged = False
        for j in range(1, MAX_VECTOR_TERMS + 1):
            size, norm = 0.0, 0.0
            for i in range(N):
                acc = 0.0
                for e in range(start[i], start[i + 1]):
                    acc += vals[e] * term[cols[e]]
                nxt[i] = acc / j
                size += nxt[i] * nxt[i]
                total[i] += nxt[i]
                norm += total[i] * total[i]
            term, nxt = nxt, term
            for m in range(n_theta):
                power[m] *= thetas[m]
                pm = power[m]
                for i in range(N):
                    out[m, k, i] += pm * term[i]
            biggest = max(biggest, size)
            if size <= TAYLOR_TOL**2 * norm:
                converged = True
                break
        if converged and biggest <= TAYLOR_GROWTH_MAX**2 * norm:
            for m in range(n_theta):
                for i in range(N):
                    out[m, k, i] *= d[i]
        else:  # the series needs scaling: exponentials of the whole matrix
            for m in range(n_theta):
                E, _ = expm_balanced(A[k], thetas[m] * t, d)
                out[m, k] = E @ starts[k]
    return out


@jit
def propagate(A, w0, sigma, d):
    """e^{sigma A} w0 (balanced Taylor series of sparse matrix-vector products)."""
    n = A.shape[0]
    one = states_within(A.reshape(1, n, n), w0.reshape(1, n), sigma, d, np.ones(1))
    return one[0, 0]


@jit
def propagate_chain(A, w0, sigma, d, count):
    """w0, e^{sigma A} w0, e^{2 sigma A} w0, ...: ``count`` states, each :func:`propagate`
    of the one before, shape (count, N) (row 0 is w0).

    The same arithmetic as ``count - 1`` calls of :func:`propagate` (so the same numbers),
    with the balanced pattern of sigma A built once and no arrays allocated per step."""
    n = w0.shape[0]
    out = np.empty((count, n))
    for i in range(n):
        out[0, i] = w0[i]
    if count <= 1:
        return out
    start, cols, vals = _balanced_pattern(A, sigma, d)
    term = np.empty(n)
    nxt = np.empty(n)
    total = np.empty(n)
    for row in range(1, count):
        for i in range(n):
            term[i] = out[row - 1, i] / d[i]
            total[i] = term[i]
        biggest, norm = 0.0, 0.0
        converged = False
        for j in range(1, MAX_VECTOR_TERMS + 1):
            size, norm = 0.0, 0.0
            for i in range(n):
                acc = 0.0
                for e in range(start[i], start[i + 1]):
                    acc += vals[e] * term[cols[e]]
                nxt[i] = acc / j
                size += nxt[i] * nxt[i]
                total[i] += nxt[i]
                norm += total[i] * total[i]
            term, nxt = nxt, term
            biggest = max(biggest, size)
            if size <= TAYLOR_TOL**2 * norm:
                converged = True
                break
        if converged and biggest <= TAYLOR_GROWTH_MAX**2 * norm:
            for i in range(n):
                out[row, i] = total[i] * d[i]
        else:  # as propagate: the exponential of the whole matrix
            E, _ = expm_balanced(A, 1.0 * sigma, d)
            out[row] = E @ out[row - 1]
    return out


@jit
def states_in_segments(A, starts, sigma, d):
    """w_k(sigma_k) = e^{sigma_k A_k} w_k(0) of every row k, shape (K, N)."""
    K, n = starts.shape
    out = np.empty((K, n))
    for k in range(K):
        out[k] = propagate(A[k], starts[k], sigma[k], d)
    return out
