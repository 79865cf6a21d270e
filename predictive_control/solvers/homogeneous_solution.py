"""The homogeneous solution of a section, z_h(s) = Z(s) c (paper Eq. (41)).

``method="direct"`` is Eq. (41) literally, Z(s) = e^{s A_fof}. Over a 0.4 s horizon that
matrix can grow by ~1e9 (4DoF arm), so the default ``"dichotomy"`` orders the real Schur
form of A_fof and decouples the modes with Re(lambda) <= sigma, anchored at s = 0, from
the fast-growing ones, anchored at the section end:
``Z(s) = [V_1 e^{s S_1}, V_2 e^{(s - L) S_2}]``. Both are the same solution space; only
the parametrisation of c differs, and every entry stays bounded.
"""

from __future__ import annotations

import numpy as np
import scipy.linalg as sla

DICHOTOMY_GROWTH = 3.0
"""Modes with Re(lambda) * L above about this are anchored at the section end."""


class HomogeneousSolution:
    """z_h(s) = Z(s) c with Z(s) = e^{sA} (direct) or the dichotomy form.

    A is first balanced by a diagonal similarity, A = D B D^-1 (LAPACK gebal, no
    permutation): q and mu differ by ~1e6 in scale, and an unbalanced norm costs the
    exponential's scaling-and-squaring many extra squarings. Z(s) = D Z_B(s), which only
    rescales the free constants c.
    """

    def __init__(self, A: np.ndarray, length: float, method: str):
        _, (scale, _) = sla.matrix_balance(A, permute=False, separate=True)
        self.scale = scale
        A = A / scale[:, None] * scale[None, :]
        self.A, self.length = A, length
        self.k = A.shape[0]
        self.V1 = self.S1 = self.V2 = self.S2 = None
        if method == "direct":
            return
        eig = np.linalg.eigvals(A)
        sigma = _split_threshold(eig.real, length)
        n_slow = int(np.sum(eig.real <= sigma))
        if n_slow == A.shape[0]:
            return
        # Ordered real Schur form (Re <= sigma first) via the built-in 'lhp' ordering of the
        # shifted matrix: no Python callback per eigenvalue.
        eye = np.eye(A.shape[0])
        S, Q, sdim = sla.schur(A - sigma * eye, output="real", sort="lhp")
        S = S + sigma * eye
        S11, S12, S22 = S[:sdim, :sdim], S[:sdim, sdim:], S[sdim:, sdim:]
        # S11 Y - Y S22 = -S12 with both blocks already quasi-triangular: LAPACK trsyl.
        Y, scale, info = sla.lapack.dtrsyl(S11, S22, -S12, isgn=-1)
        if info < 0:
            Y = sla.solve_sylvester(S11, -S22, -S12)
        else:
            Y = Y / scale
        self.V1 = Q[:, :sdim]
        self.V2 = Q[:, :sdim] @ Y + Q[:, sdim:]
        self.S1, self.S2 = S11, S22
        self.k = sdim

    def matrix(self, s: float) -> np.ndarray:
        """Z(s), shape (nz, nz)."""
        return self.scale[:, None] * self._balanced(s)

    def _balanced(self, s: float) -> np.ndarray:
        if self.V1 is None:
            return np.eye(self.A.shape[0]) if s == 0 else sla.expm(s * self.A)
        if s == 0:
            return np.hstack([self.V1, self.V2 @ sla.expm(-self.length * self.S2)])
        if s == self.length:
            return np.hstack([self.V1 @ sla.expm(s * self.S1), self.V2])
        return np.hstack(
            [self.V1 @ sla.expm(s * self.S1), self.V2 @ sla.expm((s - self.length) * self.S2)]
        )


def _split_threshold(real_parts: np.ndarray, length: float) -> float:
    """A growth rate in a gap of the spectrum, near DICHOTOMY_GROWTH / L."""
    target = DICHOTOMY_GROWTH / length
    window = np.sort(real_parts[(real_parts > 0.3 * target) & (real_parts < 3 * target)])
    if window.size == 0:
        return target
    edges = np.concatenate([[0.3 * target], window, [3 * target]])
    i = int(np.argmax(np.diff(edges)))
    return 0.5 * (edges[i] + edges[i + 1])
