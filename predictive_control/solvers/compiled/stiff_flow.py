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

The series is :func:`~.shift_flow.flows_shifted`'s (:func:`~.shift_flow._summed`); only
the redo differs.
"""

from __future__ import annotations

import numpy as np

from ...compiled import jit
from .expm import (
    MAX_TAYLOR_TERMS,
    balanced_stack,
    segment_flow_batched,
)
from .shift_flow import _summed
from .stiff_expm import expm_stiff


@jit
def flows_direct(A, t, d, f, p, phi0, stack):
    """e^{t A_k} [I_nz, 0; 0, phi0] of every segment (as
    :func:`~.shift_flow.segment_flow_shifted`, arguments and result alike), stiff segments
    straight by :func:`~.stiff_expm.expm_stiff` (module docstring).

    Returns:
        (F (K, N, nz + 1), s (K,)): the flows and the squarings used.
    """
    F, redo, terms, _ = _summed(A, t, d, f, p, phi0.reshape(1, -1), stack)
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
