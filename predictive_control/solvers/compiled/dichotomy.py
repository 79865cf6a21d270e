"""The multi-segment section by each segment's dichotomy, compiled (numba + LAPACK).

The construction of the numpy path :mod:`predictive_control.solvers.dichotomy` (its
reference, which states the method): per segment the augmented matrix
B_k = [[A_k, P_k], [0, D]] balanced, its real Schur form ordered so that the modes with
Re(lambda) above a threshold near DICHOTOMY_GROWTH / h are split from the others
(``dtrsen``, the slow ones first), the Sylvester equation that decouples the two blocks
(``dtrsyl``), and

    Z_k(sigma) = diag(d) [V_1 e^{sigma S_1}, V_2 e^{(sigma - h) S_2}]

at the segment's quarter points from two exponentials and their powers; then the junction
rows in the unknowns c_k (Z_k(sigma) c_k = w_k(sigma)) in the reference's order and its
equilibrated banded LU (``dgbsv``). One call per section instead of some hundred numpy and
scipy calls; the LAPACK routines are scipy's (:mod:`.lapack`).

A segment's two blocks are kept in one square array each: ``V[k]`` = [V_1 | V_2] and
``S[k]`` = diag(S_1, S_2) with S_1 of size ``m[k]`` (m = N: no growing mode, V = I,
S_1 the balanced B_k).
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

from ...compiled import jit
from ..homogeneous_solution import DICHOTOMY_GROWTH
from .dichotomy_basis import (
    QUARTERS,
    _quarter_matrices,
    _state,
    dichotomy_chain,
    dichotomy_matrix,
)
from .euler_lagrange import OK, SINGULAR_JUNCTION, euler_lagrange
from .lapack import balance_scaling, real_schur, reorder_schur, solve_band, sylvester_triangular

SCHUR_FAILED = 3
"""Status: LAPACK could not compute or reorder a segment's Schur form (close
eigenvalues); the caller solves the section by the numpy path, which falls back to a
sorted Schur form."""


class DichotomySection(NamedTuple):
    """The result of :func:`dichotomy_section`.

    Attributes:
        status: ``OK``, ``SINGULAR_KKT`` (A_ho of ``segment`` singular),
            ``SINGULAR_JUNCTION`` or :data:`SCHUR_FAILED` (at ``segment``).
        segment: The failing segment, else -1.
        aug: B_k, (K, N, N).
        scale: Balancing diagonal d of every segment, (K, N).
        V, S: The blocks [V_1 | V_2] and diag(S_1, S_2) of every segment, (K, N, N).
        m: Size of S_1 of every segment, (K,).
        quarters: Z_k(j h / 4), j = 0 .. 4, (K, QUARTERS + 1, N, N).
        c: The coefficients c_k, (K, N).
        A, b: The junction system in the c_k (dense storage), (K N, K N), (K N,).
        states: w_k(sigma) at the given sigmas, (n_sigma, K, N).
    """

    status: int
    segment: int
    aug: np.ndarray
    scale: np.ndarray
    V: np.ndarray
    S: np.ndarray
    m: np.ndarray
    quarters: np.ndarray
    c: np.ndarray
    A: np.ndarray
    b: np.ndarray
    states: np.ndarray


@jit
def split_threshold(real, h):
    """A growth rate in a gap of the spectrum near DICHOTOMY_GROWTH / h [1/s] (the numpy
    path's ``_split_threshold``: the middle of the widest gap among the real parts within
    (0.3, 3) times the target)."""
    target = DICHOTOMY_GROWTH / h
    lo, hi = 0.3 * target, 3.0 * target
    window = np.sort(real[(real > lo) & (real < hi)])
    if window.size == 0:
        return target
    edges = np.empty(window.size + 2)
    edges[0], edges[1:-1], edges[-1] = lo, window, hi
    best, i_best = -1.0, 0
    for i in range(edges.size - 1):
        gap = edges[i + 1] - edges[i]
        if gap > best:
            best, i_best = gap, i
    return 0.5 * (edges[i_best] + edges[i_best + 1])


@jit
def segment_dichotomy(B, h, V, S):
    """The ordered split of one segment's B (N, N) into V = [V_1 | V_2], S = diag(S_1,
    S_2) (written into V, S), as the numpy path's: the slow modes reordered first,
    T = [[S_1, X], [0, S_2]], V_1 = Q's leading columns, V_2 = Q_1 Y + Q_2 with
    S_1 Y - Y S_2 = -X; returns (d, m, ok).

    (Moving the growing modes first takes fewer swaps, the QR iteration leaving the fast
    ones near the top, but then V_1 carries Y and meets e^{sigma S_1}, which grows: on the
    test chain the parametrisation's growth was 7x the numpy path's.)"""
    N = B.shape[0]
    d = balance_scaling(B)
    A = np.empty((N, N))
    for i in range(N):
        for j in range(N):
            A[i, j] = B[i, j] / d[i] * d[j]
    V[:, :] = 0.0
    S[:, :] = 0.0
    T, Q, info = real_schur(A)
    if info != 0:
        return d, N, False
    real = np.empty(N)
    for i in range(N):
        real[i] = T[i, i]  # (LAPACK's standard 2x2 blocks have equal diagonal entries)
    sigma = split_threshold(real, h)
    select = (real <= sigma).astype(np.int32)
    if np.all(select == 1):  # no growing mode: Z(sigma) = d e^{sigma A}
        for i in range(N):
            V[i, i] = 1.0
        S[:, :] = A
        return d, N, True
    m, info = reorder_schur(T, Q, select)
    if info != 0:
        return d, N, False
    S11 = np.ascontiguousarray(T[:m, :m])
    S22 = np.ascontiguousarray(T[m:, m:])
    Y, _ = sylvester_triangular(S11, S22, -np.ascontiguousarray(T[:m, m:]))
    Q1 = np.ascontiguousarray(Q[:, :m])
    V[:, :m] = Q1
    V[:, m:] = Q1 @ Y + Q[:, m:]
    S[:m, :m] = S11
    S[m:, m:] = S22
    return d, m, True


@jit
def dichotomy_section(arrays, D, h, phi0, phih, v0, sigmas):
    """The section by the segments' dichotomies, in one compiled call (module docstring).

    Args:
        arrays: :class:`~predictive_control.problem.linearisation.SectionArrays`.
        D: Basis derivative matrix (n, n); h: segment length [s].
        phi0, phih: phi(0), phi(h), (n,); v0: measured velocity q'_s, (f,).
        sigmas: Segment times [s] at which every segment's state is wanted, (n_sigma,).

    Returns:
        :class:`DichotomySection`'s fields (a plain tuple).
    """
    aE, ag = arrays.alpha_E, arrays.alpha_g
    aug, Rr, Cr, status, bad = euler_lagrange(aE, arrays.beta_E, arrays.gamma_E, arrays.P_E,
                                              ag, arrays.beta_g, arrays.gamma_g, arrays.P_g,
                                              D)  # fmt: skip
    K, N = aug.shape[0], aug.shape[1]
    f, p, n = ag.shape[2], ag.shape[1], D.shape[0]
    nz = N - n
    scale = np.ones((K, N))
    V = np.zeros((K, N, N))
    S = np.zeros((K, N, N))
    m = np.zeros(K, dtype=np.int64)
    quarters = np.zeros((K, QUARTERS + 1, N, N))
    c = np.zeros((K, N))
    total = K * N
    A = np.zeros((total, total))
    b = np.zeros(total)
    states = np.zeros((sigmas.shape[0], K, N))
    if status != OK:
        return status, bad, aug, scale, V, S, m, quarters, c, A, b, states
    for k in range(K):
        d, m[k], ok = segment_dichotomy(aug[k], h, V[k], S[k])
        if not ok:
            return SCHUR_FAILED, k, aug, scale, V, S, m, quarters, c, A, b, states
        scale[k] = d
        _quarter_matrices(d, V[k], S[k], m[k], h, quarters[k])
    W = np.empty((K, nz, N))  # boundary rows: their values are [R, C] w
    W[:, :, :nz] = Rr
    W[:, :, nz:] = Cr
    n_start = 2 * f
    row = 0
    for k in range(K):
        Z0, Zh = quarters[k, 0], quarters[k, QUARTERS]
        cols = slice(k * N, (k + 1) * N)
        A[row : row + n, cols] = Z0[nz:, :]  # the basis part: [0 I] w_k(0) = phi(0)
        b[row : row + n] = phi0
        row += n
        if k == 0:  # y = 0, y' = q'_s (Eqs. (14)-(15))
            A[row : row + n_start, cols] = np.ascontiguousarray(W[0, :n_start]) @ Z0
            b[row + f : row + n_start] = v0
            row += n_start
        if k + 1 < K:  # y, y', p1, p0 continuous; g = g' = 0 at the segment's end
            nxt = slice((k + 1) * N, (k + 2) * N)
            A[row : row + 4 * f, cols] = np.ascontiguousarray(W[k, : 4 * f]) @ Zh
            A[row : row + 4 * f, nxt] = -(np.ascontiguousarray(W[k + 1, : 4 * f])
                                          @ quarters[k + 1, 0])  # fmt: skip
            row += 4 * f
            A[row : row + nz - 4 * f, cols] = np.ascontiguousarray(W[k, 4 * f :]) @ Zh
            row += nz - 4 * f
        else:  # p1 = p0 = 0, g = g' = 0 at s = H (Eqs. (16)-(17), (45)-(46))
            A[row : row + nz - 2 * f, cols] = np.ascontiguousarray(W[k, 2 * f :]) @ Zh
            tc, tP = arrays.terminal_c, arrays.terminal_P
            if np.any(tc != 0.0):  # p0 + 2 c^T (c y(H) + P phi(h)) = 0
                G = 2.0 * (tc.T @ tc)
                p0 = row + f
                A[p0 : p0 + f, cols] += G @ np.ascontiguousarray(Zh[3 * f + 2 * p : nz])
                b[p0 : p0 + f] -= 2.0 * (tc.T @ (tP @ phih))
            row += nz - 2 * f
    kl, ku = min(N + n_start - 1, total - 1), min(2 * N - 1, total - 1)
    x, ok = _solve_equilibrated_banded(A, b, kl, ku)
    if not ok:
        return SINGULAR_JUNCTION, -1, aug, scale, V, S, m, quarters, c, A, b, states
    for k in range(K):
        c[k] = x[k * N : (k + 1) * N]
    for i in range(sigmas.shape[0]):
        for k in range(K):
            states[i, k] = _state(scale[k], V[k], S[k], m[k], h, sigmas[i], c[k],
                                  quarters[k])  # fmt: skip
    return OK, -1, aug, scale, V, S, m, quarters, c, A, b, states


@jit
def _solve_equilibrated_banded(A, b, kl, ku):
    """A x = b (A of bandwidths kl, ku in dense storage) as the numpy path's
    ``solve_equilibrated_banded``: rows, then the band's columns scaled to unit max-norm,
    banded LU. Returns (x, ok: LU regular and x finite)."""
    n = A.shape[0]
    r = np.empty(n)
    for i in range(n):
        r[i] = 1.0 / max(np.max(np.abs(A[i])), 1e-300)
    band = np.zeros((kl + ku + 1, n))
    for j in range(n):
        for dd in range(kl + ku + 1):
            i = j + dd - ku
            if 0 <= i < n:
                band[dd, j] = A[i, j] * r[i]
    col = np.empty(n)
    for j in range(n):
        col[j] = 1.0 / max(np.max(np.abs(band[:, j])), 1e-300)
        band[:, j] *= col[j]
    x, info = solve_band(band, kl, ku, b * r)
    if info != 0 or not np.all(np.isfinite(x)):
        return x, False
    return col * x, True


def warm_up(arrays, D: np.ndarray) -> None:
    """Load (the first time on a machine: compile) the kernels on the small synthetic
    section of :func:`..compiled.warm_up` (its arrays and D: a run's argument types)."""
    rng = np.random.default_rng(1)
    n, f = D.shape[0], arrays.alpha_E.shape[2]
    out = DichotomySection(*dichotomy_section(arrays, D, 0.1, rng.standard_normal(n),
                                              rng.standard_normal(n), rng.standard_normal(f),
                                              np.array([0.05, 0.055])))  # fmt: skip
    dichotomy_matrix(out.scale[0], out.V[0], out.S[0], int(out.m[0]), 0.1, 0.03)
    dichotomy_chain(out.scale[0], out.V[0], out.S[0], int(out.m[0]), 0.1, out.c[0], 0.01, 3)
