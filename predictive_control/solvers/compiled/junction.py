"""The junction system of a multi-segment section, compiled: its rows, grouped by segment
(the numpy reference is :mod:`predictive_control.solvers.junction_system`; the block
elimination is :mod:`.elimination`)."""

from __future__ import annotations

import numpy as np

from ...compiled import jit
from .dense import _matmul, _max_abs, _tmm


@jit
def junction_blocks(flow, Rr, Cr, phi0, phih, v0, f, p, terminal_c, terminal_P):
    """The junction rows of the plain variant (:func:`junction_rows` with its boundary
    rows of :func:`~.euler_lagrange.euler_lagrange`: start values y = 0, y' = q'_s; the
    first 4f rows y, y', p1, p0 continuous).

    Args:
        flow: Segment flows (:func:`~predictive_control.solvers.compiled.expm.segment_flow`),
            shape (K, N, nz + 1).
        Rr, Cr: Boundary rows of every segment (value = R z + C phi), (K, nz, nz), (K, nz, n).
        phi0, phih: phi(0), phi(h); v0: measured velocity q'_s, (f,).
        f, p: Sizes of y and mu (nz = 4f + 2p).
        terminal_c, terminal_P: Rows of the terminal cost |c y(H) + P phi(h)|^2, (l, f),
            (l, n); zero rows add nothing.

    Returns:
        As :func:`junction_rows` (here nz + 2f rows wide).
    """
    start_values = np.zeros(2 * f)
    start_values[f:] = v0
    return junction_rows(flow, Rr, Cr, phi0, phih, start_values, 4 * f, f, p, terminal_c,
                         terminal_P)  # fmt: skip


@jit
def junction_rows(flow, Rr, Cr, phi0, phih, start_values, n_continuity, f, p, terminal_c,
                  terminal_P):  # fmt: skip
    """Rows of the junction system, grouped by the segment whose end they describe.

    The boundary rows ``Rr, Cr`` of a variant are ordered [start quantities | the other
    continuous quantities, p1 and p0 first | the conditions at every segment end]: the
    first ``start_values.size`` rows are fixed at s = 0 (selections of z: y, y', and
    with the torque-rate penalty tau), the first ``n_continuity`` rows are continuous at
    the junctions, the rows from ``n_continuity`` on vanish at every segment end, and all
    rows past the start quantities vanish at s = H (the plain variant: y, y' | p1, p0 |
    g, g'; the torque-rate variant: y, y', tau | p1, p0, p_tau | F, F').

    Segment k owns the rows ``X_k z_k + Y_k z_{k+1} = b_k``: for k = 0 also the start
    rows; for k < K - 1 the end rows and the continuity rows with segment k + 1; for
    k = K - 1 the final rows (with the terminal cost's gradient in p0).

    Args:
        flow: Segment flows (:func:`~predictive_control.solvers.compiled.expm.segment_flow`),
            shape (K, N, nz + 1).
        Rr, Cr: Boundary rows of every segment (value = R z + C phi), (K, nz, nz), (K, nz, n).
        phi0, phih: phi(0), phi(h).
        start_values: Values of the start quantities at s = 0, (n_start,).
        n_continuity: Number of continuous quantities' rows.
        f, p: Sizes of y and mu (nz = 4f + 2p; y at 3f + 2p, Eq. (35)).
        terminal_c, terminal_P: Rows of the terminal cost |c y(H) + P phi(h)|^2, (l, f),
            (l, n); zero rows add nothing.

    Returns:
        X, Y (K, nz + n_start, nz), b (K, nz + n_start), rows (K,): the number of rows of
        each (the rows past them are not set).
    """
    K = flow.shape[0]
    nz = 4 * f + 2 * p
    width = nz + start_values.shape[0]
    X = np.empty((K, width, nz))
    Y = np.empty((K, width, nz))
    b = np.empty((K, width))
    rows = np.zeros(K, dtype=np.int64)
    work = (np.empty((nz, nz)), np.empty(nz), np.empty(nz))
    for k in range(K):
        rows[k] = segment_rows(k, flow, Rr, Cr, phi0, phih, start_values, n_continuity, f, p,
                               terminal_c, terminal_P, X[k], Y[k], b[k], work)  # fmt: skip
    return X, Y, b, rows


@jit
def segment_rows(k, flow, Rr, Cr, phi0, phih, start_values, n_continuity, f, p, terminal_c,
                 terminal_P, X, Y, b, work):  # fmt: skip
    """Segment k's rows of :func:`junction_rows` into X, Y (>= nz + n_start, nz) and b;
    returns their number. ``work``: scratch arrays (nz, nz), (nz,), (nz,)."""
    K = flow.shape[0]
    nz = 4 * f + 2 * p
    n = Cr.shape[2]
    n_start = start_values.shape[0]
    y0 = 3 * f + 2 * p
    L, e, gam = work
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
    if k == 0:  # the start quantities (their rows of R are selections of z)
        for i in range(n_start):
            X[r, :] = Rr[0, i, :]
            Y[r, :] = 0.0
            b[r] = start_values[i]
            r += 1
    if k < K - 1:
        for i in range(n_continuity, nz):  # the conditions at the end of segment k
            X[r, :] = L[i, :]
            Y[r, :] = 0.0
            b[r] = -e[i]
            r += 1
        for i in range(n_continuity):  # continuity with segment k + 1
            X[r, :] = L[i, :]
            for j in range(nz):
                Y[r, j] = -Rr[k + 1, i, j]
            acc = -e[i]
            for c in range(n):
                acc += Cr[k + 1, i, c] * phi0[c]
            b[r] = acc
            r += 1
    else:
        for i in range(n_start, nz):  # the final conditions at s = H (p1, p0 first)
            X[r, :] = L[i, :]
            Y[r, :] = 0.0
            b[r] = -e[i]
            r += 1
        if _max_abs(terminal_c) > 0.0:
            # p0 + 2 c^T (c y(H) + P phi(h)) = 0 (gradient of the terminal cost);
            # p0 follows the f rows of p1.
            p0_row = (n_start if K == 1 else 0) + f
            G = 2.0 * _tmm(terminal_c, terminal_c)
            cP = 2.0 * _tmm(terminal_c, terminal_P)
            for i in range(f):
                for j in range(nz):
                    acc = 0.0
                    for a in range(f):
                        acc += G[i, a] * Phi[y0 + a, j]
                    X[p0_row + i, j] += acc
                acc = 0.0
                for a in range(f):
                    acc += G[i, a] * gam[y0 + a]
                for c in range(n):
                    acc += cP[i, c] * phih[c]
                b[p0_row + i] -= acc
    return r
