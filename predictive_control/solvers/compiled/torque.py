"""The linearised torque of a plan at a few times of every segment (numba).

The torque-limit active set (:mod:`~predictive_control.control.torque_limits`) reads it
after every plan; in numpy it was a dozen small products per section.
"""

from __future__ import annotations

import numpy as np

from ...compiled import jit


@jit
def torque_samples(Tm, M, Dv, Dq, c, starts, mids, flow, y2, y1, y0):
    """tau = T_m (M y'' + D_v y' + D_q y + c) (Eq. (5) linearised on each segment) at the
    start, the middle and the end of every segment.

    Args:
        Tm: Torque map H_a^+ T_a, (m, f).
        M, Dv, Dq: Mass matrix and derivatives of ID at the segments' points, (K, f, f).
        c: Constant part of the linearised ID, (K, f).
        starts, mids: States at the segments' starts and middles, (K, >= nz).
        flow: The segments' flows (the ends: flow[k, :, :nz] z_k(0) + flow[k, :, nz]),
            (K, N, nz + 1).
        y2, y1, y0: First indices of y'', y', y in z.

    Returns:
        tau [N m], shape (K, 3, m).
    """
    K = starts.shape[0]
    m, f = Tm.shape
    nz = flow.shape[2] - 1
    out = np.empty((K, 3, m))
    rows = np.empty(f)
    end = np.empty(nz)
    for k in range(K):
        for i in (y2, y1, y0):  # the end's y'', y', y
            for r in range(i, i + f):
                acc = flow[k, r, nz]
                for j in range(nz):
                    acc += flow[k, r, j] * starts[k, j]
                end[r] = acc
        for s in range(3):
            z = starts[k] if s == 0 else (mids[k] if s == 1 else end)
            for i in range(f):
                acc = c[k, i]
                for j in range(f):
                    acc += M[k, i, j] * z[y2 + j] + Dv[k, i, j] * z[y1 + j]
                    acc += Dq[k, i, j] * z[y0 + j]
                rows[i] = acc
            for a in range(m):
                acc = 0.0
                for i in range(f):
                    acc += Tm[a, i] * rows[i]
                out[k, s, a] = acc
    return out
