"""Weighted least squares on the regressor: excitation, estimates, confidence intervals.

The rows of :class:`~predictive_control.identification.regressor.Regressor` stacked over
the samples, ``A x = y``, are solved in three steps:

1. **Excitation.** The columns are scaled to unit RMS and the singular values of the
   scaled matrix taken. A column that is zero, or a direction whose singular value is below
   :data:`RANK_TOL` times the largest, is a parameter (or a combination) the motion does
   not excite. A link's inertial parameter there is held at the file's value (with a
   warning naming it: a planar arm cannot excite a link's inertia about its long axis);
   a spring's parameter is refused (:class:`~predictive_control.errors.UnexcitedParameterError`).
   A condition number above :data:`CONDITION_WARNING` is warned about, naming the
   parameters of the weakest direction.
2. **Weights.** An ordinary least-squares pass gives each equation's (joint's) residual
   RMS sigma_r; the rows are weighted by 1/sigma_r, so that a noisy motor row does not drown
   a clean spring row.
3. **Confidence.** The filter makes neighbouring residuals correlated, so the covariance
   is the sandwich ``B S B`` with ``B = (A^T W A)^-1`` and S the Newey-West sum of the
   scores' autocovariances up to a lag of the smoothing kernel's width (Bartlett weights): with
   independent residuals it is the textbook ``sigma^2 (A^T A)^-1``. The intervals are
   ``+- 1.96 sqrt(diag)`` (95 %, normal residuals).

Least squares is unbiased only if the regressor is exact. :func:`noise_bias` estimates the
bias that noise in q, q', q'' causes (errors in variables) from one replay of the estimated
noise through the filter and the regressor: ``E[x_hat - x] ~ (A^T W A - dA^T W dA)^-1
(dA^T W dy - dA^T W dA x_hat)`` (for one noisy column this is the attenuation
x_hat s^2 / var, exactly).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from ..errors import UnexcitedParameterError

RANK_TOL = 1e-8
"""A direction of the column-scaled regressor whose singular value is below this times
the largest is not excited (a structural zero is ~1e-15; noise does not lift one: it
leaves a planar motion planar)."""
CONDITION_WARNING = 1e3
"""Condition number of the column-scaled regressor above which the estimates are weak."""
SHARE = 0.3
"""A parameter takes part in a direction when its share of the direction's unit vector
is at least this times the largest share."""
Z_95 = 1.959963984540054
"""The two-sided 95 % quantile of the normal distribution."""


@dataclass(frozen=True)
class Excitation:
    """What the motion excites.

    Attributes:
        free: Mask of the parameters estimated, shape (P,).
        held: Parameters held at their nominal values, with the reason.
        condition: Condition number of the column-scaled regressor of the free parameters.
        weak: The parameters of its weakest direction when ``condition`` exceeds
            :data:`CONDITION_WARNING` (else empty).
    """

    free: np.ndarray
    held: tuple[tuple[str, str], ...]
    condition: float
    weak: tuple[str, ...]


def check_excitation(
    A: np.ndarray, names: Sequence[str], holdable: np.ndarray, file: str | None = None
) -> Excitation:
    """Which parameters the rows ``A`` (shape (rows, P)) excite.

    Args:
        A: The stacked regressor.
        names: The parameters' names.
        holdable: Mask of the parameters that may be held at the nominal value when not
            excited (a link's inertial parameters); the others are refused.
        file: The record, for the error.

    Raises:
        UnexcitedParameterError: A parameter that may not be held is not excited.
    """
    P = A.shape[1]
    free = np.ones(P, dtype=bool)
    held: list[tuple[str, str]] = []
    scale = np.sqrt(np.mean(A**2, axis=0))
    zero = scale <= 1e-12 * max(float(scale.max(initial=0.0)), 1e-300)
    refused = [names[j] for j in np.flatnonzero(zero & ~holdable)]
    if refused:
        why = "its regressor column is" if len(refused) == 1 else "their regressor columns are"
        raise UnexcitedParameterError(refused, f"{why} zero", file=file)
    for j in np.flatnonzero(zero):
        free[j] = False
        held.append((names[j], "its column is zero"))
    while True:
        cols = np.flatnonzero(free)
        scaled = A[:, cols] / scale[cols]
        _, s, vt = np.linalg.svd(scaled, full_matrices=False)
        if s[-1] > RANK_TOL * s[0]:
            break
        direction = np.abs(vt[-1])
        involved = direction >= SHARE * direction.max()
        candidates = [i for i in range(cols.size) if holdable[cols[i]]]
        if not candidates:
            names_in = [names[cols[i]] for i in np.flatnonzero(involved)]
            raise UnexcitedParameterError(
                names_in,
                f"these columns are linearly dependent: singular value {s[-1] / s[0]:.1e} "
                "of the largest",
                file=file,
            )
        pick = max(candidates, key=lambda i: direction[i])
        others = [names[cols[i]] for i in np.flatnonzero(involved) if i != pick]
        free[cols[pick]] = False
        why = "a combination of " + ", ".join(others) if others else "not excited"
        held.append((names[cols[pick]], why))
    condition = float(s[0] / s[-1])
    weak: tuple[str, ...] = ()
    if condition > CONDITION_WARNING:
        direction = np.abs(vt[-1])
        weak = tuple(names[cols[i]] for i in np.flatnonzero(direction >= SHARE * direction.max()))
    return Excitation(free, tuple(held), condition, weak)


@dataclass(frozen=True)
class Fit:
    """A weighted least-squares solution.

    Attributes:
        x: Estimates, held parameters at their nominal values, shape (P,).
        cov: Their covariance (zero rows and columns for the held ones), shape (P, P).
        residual: y - A x per sample and equation, shape (n, R).
        row_rms: RMS residual of each equation, shape (R,).
        weights: The rows' weights 1/sigma_r, shape (R,).
    """

    x: np.ndarray
    cov: np.ndarray
    residual: np.ndarray
    row_rms: np.ndarray
    weights: np.ndarray

    @property
    def ci95(self) -> np.ndarray:
        """Half-widths of the 95 % confidence intervals, shape (P,)."""
        return Z_95 * np.sqrt(np.clip(np.diag(self.cov), 0.0, None))


def solve(A: np.ndarray, y: np.ndarray, free: np.ndarray, nominal: np.ndarray, lag: int) -> Fit:
    """Weighted least squares of ``A x = y`` over the free parameters.

    Args:
        A: Regressor, shape (n, R, P).
        y: Right-hand side, shape (n, R).
        free: Mask of the estimated parameters, shape (P,).
        nominal: Values of the held parameters (the others are ignored), shape (P,).
        lag: Correlation length of the residuals [samples] (the smoothing kernel's width).
    """
    n, R, P = A.shape
    cols = np.flatnonzero(free)
    x = np.array(nominal, dtype=float)
    rhs = y - A[:, :, ~free] @ x[~free]
    Af = A[:, :, cols]
    scale = np.sqrt(np.mean(Af.reshape(n * R, -1) ** 2, axis=0))
    scale[scale == 0] = 1.0
    weights = np.ones(R)
    row_rms = np.ones(R)
    for weighted in (False, True):  # ordinary, then weighted by the rows' residual RMS
        if weighted:
            floor = max(float(row_rms.max()), 1e-300) * 1e-6
            weights = 1.0 / np.maximum(row_rms, floor)
        W = weights[None, :, None]
        z, *_ = np.linalg.lstsq(
            (Af * W / scale).reshape(n * R, -1), (rhs * weights).reshape(-1), rcond=None
        )
        x[cols] = z / scale
        residual = rhs - Af @ x[cols]
        row_rms = np.sqrt(np.mean(residual**2, axis=0))
    W2 = (weights**2)[None, :, None]
    bread = np.linalg.pinv(np.einsum("nrp,nrq->pq", Af * W2, Af))
    scores = np.einsum("nrp,nr->np", Af * W2, residual)
    meat = scores.T @ scores
    for lag_k in range(1, min(lag, n - 1) + 1):
        gamma = scores[lag_k:].T @ scores[:-lag_k]
        meat += (1.0 - lag_k / (lag + 1.0)) * (gamma + gamma.T)
    cov = np.zeros((P, P))
    cov[np.ix_(cols, cols)] = bread @ meat @ bread
    return Fit(x, cov, residual, row_rms, weights)


def noise_bias(
    A: np.ndarray, dA: np.ndarray, dy: np.ndarray, fit: Fit, free: np.ndarray
) -> np.ndarray:
    """The bias of the estimates that noise in the regressor causes, shape (P,) (0 for the
    held parameters).

    Args:
        A: The regressor, shape (n, R, P).
        dA, dy: The change of A and y under one replay of the noise, shapes as A and y.
        fit: The solution.
        free: Mask of the estimated parameters.
    """
    cols = np.flatnonzero(free)
    W2 = (fit.weights**2)[None, :, None]
    Af, dAf = A[:, :, cols], dA[:, :, cols]
    normal = np.einsum("nrp,nrq->pq", Af * W2, Af)
    noise_normal = np.einsum("nrp,nrq->pq", dAf * W2, dAf)
    noise_cross = np.einsum("nrp,nr->p", dAf * W2, dy - dA[:, :, ~free] @ fit.x[~free])
    clean = normal - noise_normal  # the normal matrix of the noise-free regressor
    if np.linalg.eigvalsh(0.5 * (clean + clean.T)).min() <= 0:
        clean = normal  # noise as large as the signal: the first-order estimate
    bias = np.zeros(A.shape[2])
    bias[cols] = np.linalg.solve(clean, noise_cross - noise_normal @ fit.x[cols])
    return bias
