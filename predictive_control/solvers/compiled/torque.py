"""The linearised torque of a plan at a few times of every segment (numba).

The torque-limit active set (:mod:`~predictive_control.control.torque_limits`) reads it
after every plan; in numpy it was a dozen small products per section.
"""

from __future__ import annotations

import numpy as np

from ...compiled import jit


@jit
def torque_samples(Tm, M, Dv, Dq, c, states, y2, y1, y0):
    """tau = T_m (M y'' + D_v y' + D_q y + c) (Eq. (5) linearised on each segment) at the
    given states of every segment.

    Args:
        Tm: Torque map H_a^+ T_a, (m, f).
        M, Dv, Dq: Mass matrix and derivatives of ID at the segments' points, (K, f, f).
        c: Constant part of the linearised ID, (K, f).
        states: States z of every segment at S times, (S, K, >= nz).
        y2, y1, y0: First indices of y'', y', y in z.

    Returns:
        tau [N m], shape (K, S, m).
    """
    S, K = states.shape[0], states.shape[1]
    m, f = Tm.shape
    out = np.empty((K, S, m))
    rows = np.empty(f)
    for k in range(K):
        for s in range(S):
            z = states[s, k]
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
