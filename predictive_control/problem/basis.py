"""Function systems phi(s) with phi' = D phi (paper Sec. 2.7, Eqs. (22)-(23), (49)).

The time-dependent and constant terms of the linearised problem are fitted on a basis
whose derivative stays in its span, ``phi'(s) = D phi(s)`` with a constant matrix D. Two
families: polynomials ``[1, s, ..., s^n]`` (the paper's default ``[1, t, t^2]``, Eq. (49))
and trigonometric ``[1, sin(w s), cos(w s), ..., sin(K w s), cos(K w s)]``.

Polynomials are scaled by the interval length L (``(s / L)^k``), which keeps the fit and
D well conditioned for any horizon; this changes neither the span nor the solution.
The least-squares fit is the continuous L2 fit over the interval, evaluated with
Gauss-Legendre quadrature, so it minimises the integral of the squared fit error.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from functools import cached_property, lru_cache

import numpy as np

from ..errors import SettingsError


@dataclass(frozen=True)
class TimeBasis:
    """A family of basis functions, instantiated on an interval by :meth:`on`.

    Attributes:
        kind: "polynomial" or "trigonometric".
        order: Highest power (polynomial) or number of harmonics K (trigonometric).
        period_factor: Trigonometric only: the base period is ``period_factor * L``.
        fit_nodes: Gauss-Legendre nodes of the least-squares fit (0: automatic).
    """

    kind: str = "polynomial"
    order: int = 2
    period_factor: float = 2.0
    fit_nodes: int = 0

    def __post_init__(self) -> None:
        if self.kind not in ("polynomial", "trigonometric"):
            raise SettingsError("basis", self.kind, "use 'polynomial' or 'trigonometric'")
        if not isinstance(self.order, int) or self.order < 0 or self.order > 12:
            raise SettingsError("basis order", self.order, "an integer in [0, 12]")
        if self.kind == "trigonometric" and self.order < 1:
            raise SettingsError("basis order", self.order, "trigonometric needs >= 1 harmonic")
        if not self.period_factor > 0:
            raise SettingsError("period_factor", self.period_factor, "must be positive")

    @property
    def size(self) -> int:
        """Number of functions n."""
        return self.order + 1 if self.kind == "polynomial" else 2 * self.order + 1

    def describe(self) -> str:
        """Short text such as ``poly2`` or ``trig1``."""
        return f"poly{self.order}" if self.kind == "polynomial" else f"trig{self.order}"

    def on(self, length_s: float) -> BasisOnInterval:
        """The basis on [0, length_s] [s]."""
        return _on_interval(self, float(length_s))


@lru_cache(maxsize=64)
def _on_interval(basis: TimeBasis, length: float) -> BasisOnInterval:
    return BasisOnInterval(basis, length)


class BasisOnInterval:
    """phi(s) on [0, L], its derivative operator D and the least-squares fit."""

    def __init__(self, basis: TimeBasis, length: float):
        self.basis = basis
        self.length = length
        n = basis.size
        D = np.zeros((n, n))
        if basis.kind == "polynomial":
            for k in range(1, n):
                D[k, k - 1] = k / length
        else:
            w = 2 * math.pi / (basis.period_factor * length)
            for k in range(1, basis.order + 1):
                i_sin, i_cos = 2 * k - 1, 2 * k
                D[i_sin, i_cos] = k * w
                D[i_cos, i_sin] = -k * w
            self._omega = w
        self.D = D
        nodes = basis.fit_nodes or max(2 * n + 2, 8)
        x, wts = np.polynomial.legendre.leggauss(nodes)
        self.fit_times = 0.5 * length * (x + 1.0)
        self.fit_weights = 0.5 * length * wts
        Phi = self.values(self.fit_times)  # (N, n)
        gram = Phi.T @ (self.fit_weights[:, None] * Phi)
        self.fit_matrix = np.linalg.solve(gram, (self.fit_weights[:, None] * Phi).T).T
        """(N, n): P = F @ fit_matrix for samples F of shape (rows, N)."""
        self.constant_coefficients = self.fit_matrix.sum(axis=0)
        """(n,): the fit of the constant function 1 (exactly e_0 for a basis with 1)."""

    @property
    def size(self) -> int:
        """Number of functions n."""
        return self.D.shape[0]

    @cached_property
    def at_start(self) -> np.ndarray:
        """phi(0), shape (n,)."""
        return self.values(0.0)

    @cached_property
    def at_end(self) -> np.ndarray:
        """phi(L), shape (n,)."""
        return self.values(self.length)

    def values(self, s: float | np.ndarray) -> np.ndarray:
        """phi(s), shape (n,) for scalar s or (N, n) for an array."""
        s_arr = np.atleast_1d(np.asarray(s, dtype=float))
        n = self.size
        if self.basis.kind == "polynomial":
            x = s_arr / self.length
            out = x[:, None] ** np.arange(n)[None, :]
        else:
            out = np.empty((s_arr.size, n))
            out[:, 0] = 1.0
            for k in range(1, self.basis.order + 1):
                out[:, 2 * k - 1] = np.sin(k * self._omega * s_arr)
                out[:, 2 * k] = np.cos(k * self._omega * s_arr)
        return out[0] if np.ndim(s) == 0 else out

    def fit(self, samples: np.ndarray) -> np.ndarray:
        """Least-squares coefficients P with P phi(s) ~ F(s) (Eqs. (22)-(23)).

        Args:
            samples: F at :attr:`fit_times`, shape (rows, N).

        Returns:
            P, shape (rows, n).
        """
        return samples @ self.fit_matrix
