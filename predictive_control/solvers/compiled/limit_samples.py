"""Whether a plan's samples leave the joint limits' edges (numba).

The joint limits' active set (:mod:`~predictive_control.control.joint_limits`) asks it of
every plan while no row is active: most plans stay inside, and in numpy the question was
a fifth of a 3DoF arm's whole plan call.
"""

from __future__ import annotations

import numpy as np

from ...compiled import jit_exact


@jit_exact
def samples_leave_edges(
    samples, q_start, q_index, y0, y1, high, low, vmax, position_rows, velocity_rows,
    window, velocity_window,
):  # fmt: skip
    """Whether coordinate j's planned position ``q_start[q_index[j]] + y_j`` leaves
    [low_j, high_j] on a segment of ``window`` (where ``position_rows[j]``), or its
    velocity ``|y'_j|`` exceeds ``vmax_j`` on a segment of ``velocity_window`` (where
    ``velocity_rows[j]``), at any of the sampled times.

    Args:
        samples: The plan's states at S times of every segment, a tuple of S arrays
            (K, >= nz) (the starts, the quarter points, the ends).
        q_start: Configuration at the section start, (nq,).
        q_index: Index in q of each coordinate (-1: none), (f,).
        y0, y1: First indices of y and y' in z.
        high, low: The edges [rad or m], (f,).
        vmax: The velocity edges [rad/s or m/s], (f,).
        position_rows, velocity_rows: Which coordinates are limited, (f,) bool.
        window, velocity_window: The segments where rows may enter, (K,) bool.

    Returns:
        True when some sample leaves an edge (the same verdict as the numpy test, exact
        comparisons: compiled without fast-math).
    """
    f = q_index.shape[0]
    for W in samples:
        K = W.shape[0]
        for k in range(K):
            for j in range(f):
                if window[k] and position_rows[j] and q_index[j] >= 0:
                    x = q_start[q_index[j]] + W[k, y0 + j]
                    if x > high[j] or x < low[j]:
                        return True
                if velocity_window[k] and velocity_rows[j] and abs(W[k, y1 + j]) > vmax[j]:
                    return True
    return False


def warm_up() -> None:
    """Compile or load :func:`samples_leave_edges` for the argument types of a run."""
    K, f = 2, 2
    W = np.zeros((K, 4 * f + 2))
    rows = np.ones(f, dtype=np.bool_)
    window = np.ones(K, dtype=np.bool_)
    edge = np.ones(f)
    samples_leave_edges((W, W, W, W, W), np.zeros(f), np.arange(f, dtype=np.int64), 2 * f,
                        f, edge, -edge, edge, rows, rows, window, window)  # fmt: skip
