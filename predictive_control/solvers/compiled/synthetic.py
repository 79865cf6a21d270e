"""The small synthetic section the kernels' warm-ups run on (a run's argument types:
C-contiguous float64 arrays, Python floats), so that both warm-ups compile the same
signatures a run calls."""

from __future__ import annotations

import numpy as np

from ...problem.linearisation import SectionArrays
from .section import SegmentData


def synthetic_section() -> tuple[SectionArrays, SegmentData, np.random.Generator]:
    """A section of K = 2 segments, f = 2 DoF, p = 1 motor, n = 3 flat-output
    coefficients and nE = 3 task rows, with random values (seeded).

    Returns:
        The section's arrays, its segment data (D: the n x n derivative shift, h = 0.1 s)
        and the generator, for further arrays of the same section.
    """
    K, f, p, n, nE = 2, 2, 1, 3, 3
    rng = np.random.default_rng(1)

    def r(*shape):
        return rng.standard_normal(shape)

    aE = np.zeros((K, nE, f))
    aE[:, 2:, :] = 1.0
    arrays = SectionArrays(aE, r(K, nE, f), r(K, nE, f), r(K, nE, n), r(K, p, f),
                           r(K, p, f), r(K, p, f), r(K, p, n), r(K, nE), r(K, p), r(K, f),
                           r(2, f), r(2, n))  # fmt: skip
    D = np.diag(np.arange(1.0, n), -1)
    seg = SegmentData(D, 0.1, r(n), r(n), r(f), np.array([0.5, 0.55]), r(K, f), r(0, n))
    return arrays, seg, rng
