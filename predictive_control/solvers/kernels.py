r"""Compiled kernels of the multi-segment section solve (numba).

One multi-segment section (design ``multi-segment-vpc.md``) is ~100 small-matrix
operations per segment: the linear models of Eqs. (20)-(27), the Euler-Lagrange system of
Eqs. (32)-(40), its boundary rows (Eq. (47)), one matrix exponential and one block of the
junction system. As numpy calls each costs 2-10 us of interpreter and dispatch overhead on
3x3 to 17x17 matrices; here they are loops compiled once (``cache=True``: the first import
on a machine compiles for ~40 s, later ones load the cache).

The equations are those of :mod:`~predictive_control.linearisation`,
:mod:`~predictive_control.euler_lagrange` and :mod:`~predictive_control.block_system`,
which stay the readable reference (and the paper's method); ``tests/test_segment_kernels.py``
checks that both agree to rounding, and the exponential against ``scipy.linalg.expm``.

Matrix exponential (:func:`segment_flow`). The augmented matrices [[A_k, P_k], [0, D]]
are badly scaled (|h A|_1 ~ 5e4 with a spectral radius ~0.4 on the 3DoF arm) and sparse
(below the f + p rows of Eq. (36) only shifted identities, Eq. (39)). They are balanced
by a diagonal similarity in powers of two (Parlett-Reinsch, exact in floating point); then
the Taylor series of e^{B} is summed on just the columns the junction system needs
(Phi_k and Gamma_k phi(0)), each product costing only the nonzeros of B, for all
segments at once (:func:`segment_flow_batched`); a segment whose series would need many
terms or cancel gets scaling and squaring of its whole matrix (:func:`expm_balanced`). As with
Al-Mohy and Higham's expm_multiply, it is the growth of the powers B^k X, not ||B||,
that decides: here ||B||_1 ~ 3 but the series converges in ~14 terms without scaling.
"""

from __future__ import annotations

import os

import numpy as np

from ..compiled import jit

OK, SINGULAR_KKT, SINGULAR_JUNCTION = 0, 1, 2
"""Status codes returned by :func:`plan_section`."""

KKT_GROWTH_MAX = 1e13
"""A lower bound of cond(A_ho) above this means A_ho (Eq. (36)) is numerically singular
(the value of :data:`predictive_control.euler_lagrange.KKT_GROWTH_MAX`)."""

TAYLOR_GROWTH_MAX = 100.0
"""A Taylor term larger than this times the sum means cancellation: scale and square."""

TAYLOR_TOL = 1.1e-16
"""The series stops when a term's norm is below this times the sum's (balanced coordinates)."""

MAX_TAYLOR_TERMS = 30
"""More terms than this: scale and square."""

MAX_SUBSTEP_EXPONENT = 20


# -- Small dense helpers -------------------------------------------------------------------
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
    for j in range(1, MAX_TAYLOR_TERMS + 1):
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
    where it needs more than :data:`MAX_TAYLOR_TERMS` terms or cancels, the state comes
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
        for j in range(1, MAX_TAYLOR_TERMS + 1):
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
def states_in_segments(A, starts, sigma, d):
    """w_k(sigma_k) = e^{sigma_k A_k} w_k(0) of every row k, shape (K, N)."""
    K, n = starts.shape
    out = np.empty((K, n))
    for k in range(K):
        out[k] = propagate(A[k], starts[k], sigma[k], d)
    return out


# -- Linear models, Eqs. (20)-(27) ----------------------------------------------------------
@jit
def _project(row, scale, M, Dv, Dq, const, ones, a_out, b_out, c_out, P_out):
    """One row of T applied to the linearised inverse dynamics: scale * row @ (M, D_v,
    D_q) into a_out, b_out, c_out, and the constant scale * row @ const on the basis."""
    f = M.shape[0]
    off = 0.0
    for j in range(f):
        a, b, g = 0.0, 0.0, 0.0
        for e in range(f):
            a += row[e] * M[e, j]
            b += row[e] * Dv[e, j]
            g += row[e] * Dq[e, j]
        a_out[j], b_out[j], c_out[j] = scale * a, scale * b, scale * g
        off += row[j] * const[j]
    for c in range(ones.shape[0]):
        P_out[c] = scale * off * ones[c]


@jit
def linear_models(Dq, Dv, M, ID, R, J, Y, V, Acc, Tm, Tu, w_r, w_tau, r_fit, ones):
    """Coefficients of Eqs. (26)-(27) for K linearisation points.

    Args:
        Dq, Dv, M: d(M q'' + h)/dq, d(M q'' + h)/dq', M (upper triangle suffices), (K, f, f).
        ID: M q'' + h at the points (K, f); R, J: output and its Jacobian (K, l), (K, l, f).
        Y, V, Acc: the points as (y, q', q'') (K, f).
        Tm, Tu: torque map H_a^+ T_a (m, f) and T_u (p, f).
        w_r, w_tau: weights of Eq. (9).
        r_fit: fitted reference w_r r_d on the basis, (K, l, n).
        ones: basis coefficients of the constant 1, (n,).

    Returns:
        aE, bE, cE (K, nE, f), PE (K, nE, n), ag, bg, cg (K, p, f), Pg (K, p, n).
    """
    K, f = ID.shape
    l, m, p, n = R.shape[1], Tm.shape[0], Tu.shape[0], ones.shape[0]
    nE = l + m
    aE = np.zeros((K, nE, f))
    bE = np.zeros((K, nE, f))
    cE = np.zeros((K, nE, f))
    PE = np.empty((K, nE, n))
    ag = np.empty((K, p, f))
    bg = np.empty((K, p, f))
    cg = np.empty((K, p, f))
    Pg = np.empty((K, p, n))
    Ms = np.empty((f, f))
    const = np.empty(f)
    for k in range(K):
        for i in range(f):
            for j in range(f):
                Ms[i, j] = M[k, i, j] if j >= i else M[k, j, i]
        # Constant part of the linearised inverse dynamics: ID - Dq y - Dv q' - M q''.
        for i in range(f):
            acc = ID[k, i]
            for j in range(f):
                acc -= Dq[k, i, j] * Y[k, j] + Dv[k, i, j] * V[k, j] + Ms[i, j] * Acc[k, j]
            const[i] = acc
        for i in range(l):
            off = R[k, i]
            for j in range(f):
                cE[k, i, j] = -w_r * J[k, i, j]
                off -= J[k, i, j] * Y[k, j]
            for c in range(n):
                PE[k, i, c] = -w_r * off * ones[c] + r_fit[k, i, c]
        for i in range(m):  # torque rows: w_tau H_a^+ T_a (M y'' + D_v y' + D_q y + c)
            _project(Tm[i], w_tau, Ms, Dv[k], Dq[k], const, ones, aE[k, l + i], bE[k, l + i],
                     cE[k, l + i], PE[k, l + i])  # fmt: skip
        for i in range(p):  # constraint rows g = T_u (...)
            _project(Tu[i], 1.0, Ms, Dv[k], Dq[k], const, ones, ag[k, i], bg[k, i], cg[k, i],
                     Pg[k, i])  # fmt: skip
    return aE, bE, cE, PE, ag, bg, cg, Pg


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


# -- Euler-Lagrange system, Eqs. (32)-(40), and boundary rows, Eq. (47) ----------------------
@jit
def euler_lagrange(aE, bE, cE, PE, ag, bg, cg, Pg, D):
    """Augmented matrices [[A_k, P_k], [0, D]] and boundary rows of K segments.

    z = [y'''; mu'; y''; mu; y'; y] (Eq. (35)). The boundary rows are stacked in the
    order y, y', p1, p0, g, g' (f, f, f, f, p, p rows): value = R z + C phi.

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
    grams = np.empty((6, f, f))
    aa, ab, ac, bb, bc, cc = grams[0], grams[1], grams[2], grams[3], grams[4], grams[5]
    aP, bP, cP = np.empty((f, n)), np.empty((f, n)), np.empty((f, n))
    Aho = np.empty((q, q))
    rhs = np.empty((q, nz + n))
    for k in range(K):
        _tmm_into(aE[k], aE[k], aa)
        _tmm_into(aE[k], bE[k], ab)
        _tmm_into(aE[k], cE[k], ac)
        _tmm_into(bE[k], bE[k], bb)
        _tmm_into(bE[k], cE[k], bc)
        _tmm_into(cE[k], cE[k], cc)
        _tmm_into(aE[k], PE[k], aP)
        _tmm_into(bE[k], PE[k], bP)
        _tmm_into(cE[k], PE[k], cP)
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


# -- Junction system (block elimination), design doc and block_system.py --------------------
@jit
def junction_blocks(flow, Rr, Cr, phi0, phih, v0, f, p, terminal_gain, cE_last, PE_last, l):
    """Rows of the junction system, grouped by the segment whose end they describe.

    Segment k owns the rows ``X_k z_k + Y_k z_{k+1} = b_k``: for k = 0 also the start
    rows y = 0, y' = q'_s; for k < K - 1 the rows g = g' = 0 at its end and the four
    continuity conditions (y, y', p1, p0) with segment k + 1; for k = K - 1 the end
    conditions p1 = p0 = g = g' = 0 (with the terminal cost's gradient in p0).

    Args:
        flow: Segment flows from :func:`segment_flow`, shape (K, N, nz + 1).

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
            if terminal_gain > 0.0:
                # p0 + w gamma_r^T (gamma_r y(H) + P_r phi(h)) = 0 (gradient of the
                # terminal cost), gamma_r = cE_last[:l]; p0 follows the f rows of p1.
                p0_row = (2 * f if K == 1 else 0) + f
                G = terminal_gain * _tmm(cE_last[:l], cE_last[:l])
                cP = terminal_gain * _tmm(cE_last[:l], PE_last[:l])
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


# -- One section ----------------------------------------------------------------------------
@jit
def plan_section(
    Dq, Dv, M, ID, R, J, axes, Y, V, Acc, Tm, Tu, w_r, w_tau, r_d, fit, ones, D,
    h, phi0, phih, v0, terminal_gain, thetas,
):  # fmt: skip
    """The whole multi-segment section after the Pinocchio pass, in one compiled call.

    Args:
        Dq, Dv, M, ID: Inverse-dynamics derivatives, mass matrix (upper triangle) and value
            at the K points, (K, f, f) and (K, f).
        R, J: Output frame position and translational Jacobian, (K, 3), (K, 3, f).
        axes: World axes of the task outputs (l,).
        Y, V, Acc: The points as (y, q', q''), (K, f).
        Tm, Tu: Torque map (m, f) and T_u (p, f).
        w_r, w_tau: Weights of Eq. (9).
        r_d: Reference r_d at the basis' fit times of each segment, (K, N_fit, l).
        fit: Least-squares fit matrix of the basis (N_fit, n); ones: fit of 1 (n,).
        D: Basis derivative matrix (n, n).
        h: Segment length [s]; phi0, phih: phi(0), phi(h).
        v0: Measured velocity q'_s (f,).
        terminal_gain: 2 x terminal weight [s] (0: no terminal cost).
        thetas: Fractions of a segment at which every segment's state is wanted too;
            the first must be 1/2.

    Returns:
        (status, segment, aug, flow, starts, states, d, aE, bE, cE, PE, gap): status
        :data:`OK`, :data:`SINGULAR_KKT` (with the segment) or :data:`SINGULAR_JUNCTION`;
        ``states[m, k]`` is w_k(thetas[m] h); ``d`` the balancing diagonal; ``gap`` the
        largest |y_k(h / 2) - Y_k| (the plan against its linearisation points).
    """
    K, f = Y.shape
    l = axes.shape[0]
    n = ones.shape[0]
    p = Tu.shape[0]
    nz = 4 * f + 2 * p
    Rl = np.empty((K, l))
    Jl = np.empty((K, l, f))
    r_fit = np.zeros((K, l, n))
    for k in range(K):
        for i in range(l):
            Rl[k, i] = R[k, axes[i]]
            for j in range(f):
                Jl[k, i, j] = J[k, axes[i], j]
            for e in range(r_d.shape[1]):
                x = w_r * r_d[k, e, i]
                for c in range(n):
                    r_fit[k, i, c] += x * fit[e, c]
    aE, bE, cE, PE, ag, bg, cg, Pg = linear_models(
        Dq, Dv, M, ID, Rl, Jl, Y, V, Acc, Tm, Tu, w_r, w_tau, r_fit, ones
    )
    N = nz + n
    n_theta = thetas.shape[0]
    starts = np.empty((K, N))
    states = np.empty((n_theta, K, N))
    aug, Rr, Cr, status, bad = euler_lagrange(aE, bE, cE, PE, ag, bg, cg, Pg, D)
    if status != OK:
        return (
            status,
            bad,
            aug,
            np.empty((K, N, nz + 1)),
            starts,
            states,
            np.ones(N),
            aE,
            bE,
            cE,
            PE,
            np.nan,
        )
    d = balance(aug[0])
    stack = balanced_stack(aug, h, d)
    flow, _ = segment_flow_batched(aug, h, d, nz, phi0, stack)
    X, Yb, b, rows = junction_blocks(
        flow, Rr, Cr, phi0, phih, v0, f, p, terminal_gain, cE[K - 1], PE[K - 1], l
    )
    Z, ok = solve_junctions(X, Yb, b, rows)
    if not ok:
        return SINGULAR_JUNCTION, -1, aug, flow, starts, states, d, aE, bE, cE, PE, np.nan
    for k in range(K):
        starts[k, :nz] = Z[k]
        starts[k, nz:] = phi0
    states = states_within_batched(aug, starts, h, d, thetas, stack)
    # How far the plan's mid-segment configurations are from the points (thetas[0] = 1/2).
    gap, y0 = 0.0, 3 * f + 2 * p
    for k in range(K):
        for i in range(f):
            gap = max(gap, abs(states[0, k, y0 + i] - Y[k, i]))
    return OK, -1, aug, flow, starts, states, d, aE, bE, cE, PE, gap


def compiled_here() -> bool:
    """Whether numba's cache holds this module's kernels already (else the first call
    compiles them, ~40 s)."""
    cache = getattr(plan_section, "_cache", None)
    path = getattr(cache, "_cache_path", None)
    if path is None or not os.path.isdir(path):
        return False
    return any(
        name.startswith("kernels.plan_section") and name.endswith(".nbi")
        for name in os.listdir(path)
    )
