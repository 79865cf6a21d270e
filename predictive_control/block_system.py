"""The junction system of the multi-segment controller and its banded solve.

Segments k = 0..K-1 of one section have unknown start states z_k(0) (each of size nz).
Their rows (design ``multi-segment-vpc.md``):

=======================  ==========================================  ===============
where                     conditions                                   rows
=======================  ==========================================  ===============
s = 0                     y = y_s, y' = q'_s (Eqs. (14)-(15))          2f
junction k / k+1          y, y', p1, p0 continuous; g_k = g'_k = 0     4f + 2p
s = H                     p1 = p0 = 0, g = g' = 0 (Eqs. 16, 17, 45, 46) 2f + 2p
=======================  ==========================================  ===============

Every junction couples only neighbouring segments, so the K nz x K nz matrix is banded
with lower bandwidth nz + 2f - 1 and upper bandwidth 2 nz - 2f - 1. It is solved by banded
Gaussian elimination with partial pivoting (LAPACK ``gbsv``): O(K nz^3), linear in K,
never a dense LU of the whole system. Rows and columns are equilibrated first (q and mu
live on scales ~1e6 apart).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import scipy.linalg as sla

from .errors import SingularSystemError


@dataclass
class JunctionSystem:
    """The assembled linear system ``A Z = b`` of one section (dense storage for clarity).

    Attributes:
        A: Matrix, shape (K nz, K nz).
        b: Right-hand side, shape (K nz,).
        nz: Size of one segment's state.
        lower: Lower bandwidth.
        upper: Upper bandwidth.
    """

    A: np.ndarray
    b: np.ndarray
    nz: int
    lower: int
    upper: int

    def solve_banded(self, time_s: float | None = None) -> np.ndarray:
        """Z by equilibrated banded LU (gbsv)."""
        A, b = self.A, self.b
        r = 1.0 / np.maximum(np.abs(A).max(axis=1), 1e-300)
        As = A * r[:, None]
        c = 1.0 / np.maximum(np.abs(As).max(axis=0), 1e-300)
        As *= c[None, :]
        n, kl, ku = A.shape[0], self.lower, self.upper
        ab = np.zeros((kl + ku + 1, n))
        i, j = np.nonzero(As)
        ab[ku + i - j, j] = As[i, j]
        if np.any(ku + i - j < 0) or np.any(ku + i - j > kl + ku):
            raise AssertionError("entry outside the band")  # a bug, not bad input
        try:
            x = sla.solve_banded((kl, ku), ab, b * r, check_finite=False)
        except np.linalg.LinAlgError:
            raise SingularSystemError(
                "the multi-segment junction system is singular",
                time_s=time_s,
                hint="use fewer segments or a longer application interval",
            ) from None
        if not np.all(np.isfinite(x)):
            raise SingularSystemError(
                "the multi-segment junction system gave a non-finite solution", time_s=time_s
            )
        return c * x

    def solve_dense(self) -> np.ndarray:
        """Reference: the same system by dense LU (for tests)."""
        return np.linalg.solve(self.A, self.b)


def assemble(
    start_rows: tuple[np.ndarray, np.ndarray],
    segments: list[dict],
    nz: int,
    f: int,
    p: int,
) -> JunctionSystem:
    """Assemble the junction system.

    Args:
        start_rows: (R, b) of the start conditions on z_0(0), shapes (2f, nz), (2f,).
        segments: Per segment: ``Phi`` (z(h) = Phi z(0) + gamma), ``gamma``, and the
            boundary maps ``R`` (dict of row blocks on z) and ``c0``/``c1`` (dict of
            constant offsets at sigma = 0 and sigma = h).
        nz: Segment state size.
        f: Degrees of freedom.
        p: Constraint rows.

    Returns:
        The system with its bandwidths.
    """
    K = len(segments)
    N = K * nz
    A = np.zeros((N, N))
    b = np.zeros(N)
    R0, b0 = start_rows
    A[: 2 * f, :nz] = R0
    b[: 2 * f] = b0
    row = 2 * f
    for k, seg in enumerate(segments):
        Phi, gamma, R, c1 = seg["Phi"], seg["gamma"], seg["R"], seg["c1"]
        cols = slice(k * nz, (k + 1) * nz)
        last = k == K - 1
        keys_cont = () if last else ("y", "dy", "p1", "p0")
        for key in keys_cont:
            nxt = segments[k + 1]
            n_rows = R[key].shape[0]
            rows = slice(row, row + n_rows)
            A[rows, cols] = R[key] @ Phi
            A[rows, (k + 1) * nz : (k + 2) * nz] = -nxt["R"][key]
            b[rows] = nxt["c0"][key] - R[key] @ gamma - c1[key]
            row += n_rows
        end_keys = ("p1", "p0", "g", "dg") if last else ("g", "dg")
        for key in end_keys:
            n_rows = R[key].shape[0]
            rows = slice(row, row + n_rows)
            A[rows, cols] = R[key] @ Phi
            b[rows] = -(R[key] @ gamma + c1[key])
            row += n_rows
    if row != N:
        raise AssertionError(f"assembled {row} rows for {N} unknowns")  # a bug
    lower = nz + 2 * f - 1
    upper = 2 * nz - 2 * f - 1
    return JunctionSystem(A, b, nz, lower, max(upper, 0))
