"""A dichotomy segment's solution basis Z(sigma), compiled: the Pade exponentials of its
two Schur blocks and Z at any time, at the quarter points and on a grid of stage times.

``Z(sigma) = diag(d) [V_1 e^{sigma S_1}, V_2 e^{(sigma - h) S_2}]`` (:mod:`.dichotomy`,
whose section solve builds d, V, S and m); every exponential here contracts (S_1's modes
are the slow ones, -S_2's decay), so Z stays bounded on [0, h] whatever the segment's
growth.
"""

from __future__ import annotations

import numpy as np

from ...compiled import jit

QUARTERS = 4
"""Z(sigma) is kept at sigma = j h / QUARTERS, j = 0 .. QUARTERS (as the numpy path's)."""

PADE13 = np.array([64764752532480000.0, 32382376266240000.0, 7771770303897600.0,
                   1187353796428800.0, 129060195264000.0, 10559470521600.0, 670442572800.0,
                   33522128640.0, 1323241920.0, 40840800.0, 960960.0, 16380.0, 182.0,
                   1.0])  # fmt: skip
"""Coefficients of the [13/13] Pade approximant of e^x (Higham 2005, as scipy's expm)."""

PADE13_THETA = 5.371920351148152
"""Largest ||X||_1 at which the [13/13] approximant is exact to double precision."""


@jit
def expm_pade(A, t):
    """e^{t A} by the [13/13] Pade approximant with scaling and squaring (Higham 2005:
    t A / 2^s within :data:`PADE13_THETA`), on dense products (BLAS): the Schur blocks
    are dense upper quasi-triangular, unlike the sparse augmented matrices of
    :mod:`.expm`."""
    n = A.shape[0]
    X = t * A
    norm = 0.0
    for j in range(n):
        col = 0.0
        for i in range(n):
            col += abs(X[i, j])
        norm = max(norm, col)
    s = 0
    while norm > PADE13_THETA * 2.0**s and s < 64:
        s += 1
    X *= 2.0 ** (-s)
    b = PADE13
    X2 = X @ X
    X4 = X2 @ X2
    X6 = X4 @ X2
    eye = np.eye(n)
    U = X @ (X6 @ (b[13] * X6 + b[11] * X4 + b[9] * X2) + b[7] * X6 + b[5] * X4
             + b[3] * X2 + b[1] * eye)  # fmt: skip
    V = X6 @ (b[12] * X6 + b[10] * X4 + b[8] * X2) + b[6] * X6 + b[4] * X4 + b[2] * X2
    V += b[0] * eye
    R = np.ascontiguousarray(np.linalg.solve(V - U, V + U))
    for _ in range(s):
        R = R @ R
    return R


@jit
def _block_exponentials(S, m, t1, t2):
    """(e^{t1 S_1}, e^{t2 S_2}) of a segment's blocks."""
    N = S.shape[0]
    S1 = np.ascontiguousarray(S[:m, :m])
    S2 = np.ascontiguousarray(S[m:, m:])
    E1 = expm_pade(S1, t1)
    if m == N:
        return E1, np.empty((0, 0))
    return E1, expm_pade(S2, t2)


@jit
def _assemble_z(d, V, m, E1, E2, out):
    """out = diag(d) [V_1 E1, V_2 E2]."""
    N = V.shape[0]
    out[:, :m] = np.ascontiguousarray(V[:, :m]) @ E1
    if m < N:
        out[:, m:] = np.ascontiguousarray(V[:, m:]) @ E2
    for i in range(N):
        for j in range(N):
            out[i, j] *= d[i]


@jit
def dichotomy_matrix(d, V, S, m, h, sigma):
    """Z(sigma) of one segment, (N, N) (sigma in [0, h])."""
    E1, E2 = _block_exponentials(S, m, sigma, sigma - h)
    out = np.empty(V.shape)
    _assemble_z(d, V, m, E1, E2, out)
    return out


@jit
def _quarter_matrices(d, V, S, m, h, out):
    """Z(j h / 4), j = 0 .. 4, into out (QUARTERS + 1, N, N): e^{h S_1 / 4} and
    e^{-h S_2 / 4} and their powers (each contracts: S_1's modes are the slow ones, -S_2's
    decay)."""
    F1, G2 = _block_exponentials(S, m, 0.25 * h, -0.25 * h)
    e1 = [np.eye(F1.shape[0])]
    e2 = [np.eye(G2.shape[0])]
    for _ in range(QUARTERS):
        e1.append(e1[-1] @ F1)
        e2.append(e2[-1] @ G2 if G2.shape[0] > 0 else G2)
    for j in range(QUARTERS + 1):
        _assemble_z(d, V, m, e1[j], e2[QUARTERS - j], out[j])


@jit
def _state(d, V, S, m, h, sigma, c, quarters):
    """w(sigma) = Z(sigma) c of one segment: from the quarter points' Z, or the blocks'
    exponentials on c's parts."""
    j = _quarter_index(sigma, h)
    if j >= 0:
        return quarters[j] @ c
    N = V.shape[0]
    E1, E2 = _block_exponentials(S, m, sigma, sigma - h)
    w = np.ascontiguousarray(V[:, :m]) @ (E1 @ c[:m])
    if m < N:
        w += np.ascontiguousarray(V[:, m:]) @ (E2 @ c[m:])
    return d * w


@jit
def _quarter_index(sigma, h):
    """j with sigma = j h / 4 (to rounding: the numpy path's cache keys), else -1."""
    for j in range(QUARTERS + 1):
        if abs(sigma - j * (h / QUARTERS)) <= 1e-12 * h:
            return j
    return -1


@jit
def dichotomy_chain(d, V, S, m, h, c, step, count):
    """w(j step) = Z(j step) c for j = 0 .. count - 1 (j step <= h), (count, N), by
    vector recursions that only contract: e^{step S_1} forward on c_1 from the start,
    e^{-step S_2} backward on e^{((count - 1) step - h) S_2} c_2 from the last one."""
    N = V.shape[0]
    F1, G2 = _block_exponentials(S, m, step, -step)
    k = N - m
    u1 = c[:m].copy()
    u2 = np.zeros((count, k))
    if k > 0:
        E_last = expm_pade(np.ascontiguousarray(S[m:, m:]), (count - 1) * step - h)
        u2[count - 1] = E_last @ c[m:]
        for j in range(count - 2, -1, -1):
            u2[j] = G2 @ u2[j + 1]
    V1 = np.ascontiguousarray(V[:, :m])
    V2 = np.ascontiguousarray(V[:, m:])
    out = np.empty((count, N))
    for j in range(count):
        w = V1 @ u1
        if k > 0:
            w += V2 @ u2[j]
        out[j] = d * w
        u1 = F1 @ u1
    return out
