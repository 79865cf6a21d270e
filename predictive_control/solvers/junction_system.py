"""The junction system of the multi-segment controller and its banded solve.

Segments k = 0..K-1 of one section have unknown start states z_k(0) (each of size nz).
Their rows (``docs/multi-segment-design.md``, corner conditions):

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
from functools import lru_cache

import numpy as np
import scipy.linalg as sla

from ..errors import SingularSystemError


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
        return solve_equilibrated_banded(self.A, self.b, self.lower, self.upper, time_s,
                                         "the multi-segment junction system")  # fmt: skip

    def solve_dense(self) -> np.ndarray:
        """Reference: the same system by dense LU (for tests)."""
        return np.linalg.solve(self.A, self.b)


def solve_equilibrated_banded(
    A: np.ndarray, b: np.ndarray, kl: int, ku: int, time_s: float | None, what: str
) -> np.ndarray:
    """A x = b for A of lower bandwidth kl and upper ku (dense storage), by LAPACK's banded
    LU after equilibrating rows, then columns, to unit max-norm.

    Raises:
        SingularSystemError: Singular, or a solution that is not finite (``what`` names
            the system in the message).
    """
    n = A.shape[0]
    rows, cols, valid = _band_indices(n, kl, ku)
    ab = np.where(valid, A[rows, cols], 0.0)
    r = 1.0 / np.maximum(np.abs(A).max(axis=1), 1e-300)
    ab *= r[rows]
    c = 1.0 / np.maximum(np.abs(ab).max(axis=0), 1e-300)
    ab *= c[None, :]
    try:
        x = sla.solve_banded((kl, ku), ab, b * r, check_finite=False)
    except np.linalg.LinAlgError:
        raise SingularSystemError(
            f"{what} is singular",
            time_s=time_s,
            hint="use fewer segments or a longer application interval",
        ) from None
    if not np.all(np.isfinite(x)):
        raise SingularSystemError(f"{what} gave a non-finite solution", time_s=time_s)
    return c * x


@lru_cache(maxsize=32)
def _band_indices(n: int, kl: int, ku: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Gather indices of LAPACK band storage: ab[ku + i - j, j] = A[i, j]."""
    d = np.arange(kl + ku + 1)[:, None]
    j = np.arange(n)[None, :]
    i = j + d - ku
    valid = (i >= 0) & (i < n)
    return np.clip(i, 0, n - 1), np.broadcast_to(j, i.shape), valid


def assemble(
    start_rows: tuple[np.ndarray, np.ndarray],
    system,
    transition: np.ndarray,
    phi0: np.ndarray,
    phih: np.ndarray,
    terminal: tuple[np.ndarray, np.ndarray] | None = None,
) -> JunctionSystem:
    """Assemble the junction system of K segments.

    Args:
        start_rows: (R, b) of the start conditions on z_0(0).
        system: The segments' stacked system; its ``boundary_rows()`` (``R[key]`` of shape
            (K, r, nz), ``C[key]`` of shape (K, r, n)) and its key lists say which
            quantities are continuous at junctions (``continuity_keys``), vanish at every
            segment end (``end_keys``) and at the horizon end (``final_keys``).
        transition: e^{h [[A_k, P_k], [0, D]]}, shape (K, nz + n, nz + n); so
            z_k(h) = Phi_k z_k(0) + gamma_k with Phi_k its upper-left block.
        phi0: phi(0), shape (n,).
        phih: phi(h), shape (n,).
        terminal: Optional (R_t, c_t) added to the final condition p0 = 0, i.e.
            p0 + R_t z(H) + c_t = 0 (the gradient of a terminal cost).

    Returns:
        The system with its bandwidths.
    """
    rows = system.boundary_rows()
    nz = system.layout.size
    K = transition.shape[0]
    N = K * nz
    Phi = transition[:, :nz, :nz]
    gamma = transition[:, :nz, nz:] @ phi0  # (K, nz)

    def stack(keys):
        return (
            np.concatenate([rows.R[k] for k in keys], axis=1),
            np.concatenate([rows.C[k] for k in keys], axis=1),
        )

    R_c, C_c = stack(system.continuity_keys)
    R_g, C_g = stack(system.end_keys)
    R_f, C_f = stack(system.final_keys)
    left_c = R_c @ Phi  # rows at the end of segment k, on z_k(0)
    left_g = R_g @ Phi
    rhs_c_left = -np.einsum("kij,kj->ki", R_c, gamma) - C_c @ phih
    rhs_g = -np.einsum("kij,kj->ki", R_g, gamma) - C_g @ phih
    c0_c = C_c @ phi0

    A = np.zeros((N, N))
    b = np.zeros(N)
    R0, b0 = start_rows
    n_start = R0.shape[0]
    A[:n_start, :nz] = R0
    b[:n_start] = b0
    row = n_start
    n_c, n_g = R_c.shape[1], R_g.shape[1]
    for k in range(K - 1):
        cols, nxt = slice(k * nz, (k + 1) * nz), slice((k + 1) * nz, (k + 2) * nz)
        A[row : row + n_c, cols] = left_c[k]
        A[row : row + n_c, nxt] = -R_c[k + 1]
        b[row : row + n_c] = c0_c[k + 1] + rhs_c_left[k]
        row += n_c
        A[row : row + n_g, cols] = left_g[k]
        b[row : row + n_g] = rhs_g[k]
        row += n_g
    cols = slice((K - 1) * nz, K * nz)
    n_f = R_f.shape[1]
    A[row : row + n_f, cols] = R_f[K - 1] @ Phi[K - 1]
    b[row : row + n_f] = -(R_f[K - 1] @ gamma[K - 1] + C_f[K - 1] @ phih)
    if terminal is not None:
        R_t, c_t = terminal
        offset = sum(rows.R[k].shape[1] for k in system.final_keys[: system.final_keys.index("p0")])
        p0 = slice(row + offset, row + offset + R_t.shape[0])
        A[p0, cols] += R_t @ Phi[K - 1]
        b[p0] -= R_t @ gamma[K - 1] + c_t
    row += n_f
    if row != N:
        raise AssertionError(f"assembled {row} rows for {N} unknowns")  # a bug
    lower = nz + n_start - 1
    upper = 2 * nz - n_start - 1
    return JunctionSystem(A, b, nz, lower, max(upper, 0))
