"""The warm start of a receding-horizon peer: the previous plan shifted in time."""

from __future__ import annotations

import numpy as np
import pinocchio as pin


def shift_guess(
    model: pin.Model, xs: np.ndarray, us: np.ndarray, shift_nodes: float
) -> tuple[np.ndarray, np.ndarray]:
    """The previous plan seen from ``shift_nodes`` nodes later, as a warm start.

    New node k starts at old fractional node p = k + shift. States are interpolated
    linearly between the old nodes (``pin.interpolate`` for q); the new control is the
    time average of the old piecewise-constant control over the new node. Beyond the old
    horizon the last state and control are held (the solver closes the resulting gaps).

    Args:
        model: Pinocchio model (configuration interpolation).
        xs: Old states, shape (N+1, nq+nv).
        us: Old controls, shape (N, m).
        shift_nodes: The shift in nodes, e.g. 0.5 for 5 ms with 10 ms nodes.

    Returns:
        (xs, us) of the same shapes.
    """
    N, nq = us.shape[0], model.nq
    p = np.minimum(np.arange(N + 1) + shift_nodes, float(N))
    j = np.minimum(np.floor(p).astype(int), N - 1)
    a = (p - j)[:, None]
    x0, x1 = xs[j], xs[j + 1]
    new_xs = (1 - a) * x0 + a * x1
    if model.nq != model.nv:  # non-Euclidean joints: interpolate q on the manifold
        for k in range(N + 1):
            new_xs[k, :nq] = pin.interpolate(model, x0[k, :nq], x1[k, :nq], float(a[k, 0]))
    u_ext = np.vstack([us, us[-1:]])
    j = np.floor(p[:N]).astype(int)
    a = (p[:N] - j)[:, None]
    new_us = (1 - a) * u_ext[j] + a * u_ext[np.minimum(j + 1, N)]
    return new_xs, new_us


class ShiftedGuess:
    """:func:`shift_guess` for a Euclidean configuration (nq = nv), with the interpolation
    indices and weights cached per shift: every re-plan of a run shifts by the same whole
    number of plant steps, so the weights are computed once. The arithmetic is that of
    :func:`shift_guess` (the same results, bit for bit).

    Args:
        n_nodes: Nodes N of the plans.
    """

    SHIFT_DIGITS = 9
    """Shifts are rounded to this many decimals (they are plant steps over node durations:
    a whole number of steps, up to the rounding of the simulation's times)."""

    def __init__(self, n_nodes: int):
        self.n_nodes = n_nodes
        self._weights: dict[float, tuple[np.ndarray, ...]] = {}

    def __call__(
        self, xs: np.ndarray, us: np.ndarray, shift_nodes: float
    ) -> tuple[np.ndarray, np.ndarray]:
        """The plan (xs (N+1, n), us (N, m)) seen ``shift_nodes`` nodes later."""
        shift = round(float(shift_nodes), self.SHIFT_DIGITS)
        weights = self._weights.get(shift)
        if weights is None:
            N = self.n_nodes
            p = np.minimum(np.arange(N + 1) + shift, float(N))
            j = np.minimum(np.floor(p).astype(int), N - 1)
            a = (p - j)[:, None]
            ju = np.floor(p[:N]).astype(int)
            au = (p[:N] - ju)[:, None]
            # (the old control held beyond the horizon: index N - 1 for shift_guess's N)
            held = N - 1
            weights = (
                j,
                j + 1,
                1 - a,
                a,
                np.minimum(ju, held),
                np.minimum(ju + 1, held),
                1 - au,
                au,
            )
            self._weights[shift] = weights
        j0, j1, b, a, ju0, ju1, bu, au = weights
        new_xs = b * xs[j0] + a * xs[j1]
        new_us = bu * us[ju0] + au * us[ju1]
        return new_xs, new_us
