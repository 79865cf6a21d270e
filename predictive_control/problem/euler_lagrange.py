r"""The linear Euler-Lagrange system of one interval (paper Eqs. (32)-(40), (14)-(17), (45)-(47)).

Derivation (the paper omits Eqs. (40) and (47); written out here so it can be checked).
With E and g linear in (y, y', y'') (Eqs. (26)-(27), notation of
:class:`~predictive_control.linearisation.LinearisedProblem`; a = alpha, b = beta,
c = gamma) the Lagrangian of Eq. (11) is L = E^T E + mu^T g, and

    dL/dy   = 2 c_E^T E + c_g^T mu,   dL/dy' = 2 b_E^T E + b_g^T mu,
    dL/dy'' = 2 a_E^T E + a_g^T mu.

Eq. (12), dL/dy - (dL/dy')' + (dL/dy'')'' = 0, with E' = a_E y''' + b_E y'' + c_E y' +
P_E D phi and E'' = a_E y'''' + b_E y''' + c_E y'' + P_E D^2 phi (Eqs. (28)-(29)), is

    2 a_E^T a_E y'''' + a_g^T mu''
    + 2 (a_E^T b_E - b_E^T a_E) y''' - b_g^T mu'
    + 2 (a_E^T c_E - b_E^T b_E + c_E^T a_E) y'' + c_g^T mu
    + 2 (c_E^T b_E - b_E^T c_E) y' + 2 c_E^T c_E y
    = -2 (c_E^T P_E - b_E^T P_E D + a_E^T P_E D^2) phi                     (Eq. (32))

and the twice differentiated constraint g'' = 0 (Eq. (33)) is

    a_g y'''' + b_g y''' + c_g y'' = -P_g D^2 phi.

With z_ho = [y''''; mu''] and z = [y'''; mu'; y''; mu; y'; y] (Eqs. (34)-(35)) this is
A_ho z_ho + A_z z = P phi (Eq. (36)) with

    A_ho = [[2 a_E^T a_E, a_g^T], [a_g, 0]],
    A_z  = [[2(a_E^T b_E - b_E^T a_E), -b_g^T, 2(a_E^T c_E - b_E^T b_E + c_E^T a_E), c_g^T,
             2(c_E^T b_E - b_E^T c_E), 2 c_E^T c_E],
            [b_g, 0, c_g, 0, 0, 0]],
    P    = [[-2(c_E^T P_E - b_E^T P_E D + a_E^T P_E D^2)], [-P_g D^2]].

A_ho is a KKT matrix: nonsingular when a_g (= M_u) has full row rank and a_E is injective
on the null space of a_g, which holds for any M > 0 and W > 0. The first-order form
z' = A_fof z + P_fof phi (Eq. (38)) has A_fof of Eq. (39) and

    P_fof = [A_ho^{-1} P; 0]                                                (Eq. (40))

(the lower 4f - 2m + ... rows, i.e. the derivatives of y''', mu', y'', y', are pure
copies of entries of z and carry no phi term).

Boundary conditions (Eq. (47)). At s = 0: y = y_s (Eq. (15)), y' = q'_s (Eq. (14)).
At s = L, with the "momenta" of the first variation

    p1 = dL/dy''                 = 2 a_E^T E + a_g^T mu,
    p0 = dL/dy' - (dL/dy'')'    = 2 b_E^T E + b_g^T mu - 2 a_E^T E' - a_g^T mu',

the transversality conditions are p1 = 0 (Eq. (16)) and p0 = 0 (Eq. (17)), and because
g = 0 was differentiated twice, g = 0 (Eq. (45)) and g' = 0 (Eq. (46)) at t* = t_e.
Each of these quantities is affine in the state: ``value = R z + C phi`` with the row
blocks returned by :meth:`EulerLagrangeSystem.boundary_rows`.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..errors import SingularSystemError
from .linearisation import LinearisedProblem

KKT_GROWTH_MAX = 1e13
"""A lower bound of cond(A_ho) above this means A_ho (Eq. (36)) is numerically singular."""


@dataclass(frozen=True)
class StateLayout:
    """Index slices of z = [y'''; mu'; y''; mu; y'; y] (Eq. (35)) for f DoF, p constraints."""

    f: int
    p: int

    @property
    def size(self) -> int:
        """dim z = 4f + 2p = 6f - 2m."""
        return 4 * self.f + 2 * self.p

    @property
    def y3(self) -> slice:
        return slice(0, self.f)

    @property
    def mu1(self) -> slice:
        return slice(self.f, self.f + self.p)

    @property
    def y2(self) -> slice:
        return slice(self.f + self.p, 2 * self.f + self.p)

    @property
    def mu(self) -> slice:
        return slice(2 * self.f + self.p, 2 * self.f + 2 * self.p)

    @property
    def y1(self) -> slice:
        return slice(2 * self.f + 2 * self.p, 3 * self.f + 2 * self.p)

    @property
    def y0(self) -> slice:
        return slice(3 * self.f + 2 * self.p, 4 * self.f + 2 * self.p)


@dataclass(frozen=True)
class BoundaryRows:
    """Affine maps ``value = R z + C phi`` of the boundary quantities (Eq. (47))."""

    R: dict[str, np.ndarray]
    C: dict[str, np.ndarray]


class EulerLagrangeSystem:
    """Eqs. (32)-(40) for one linearised interval, and its boundary rows.

    Works on stacked problems too (every array with a leading axis K, from
    :func:`~predictive_control.linearisation.linearise_segments`): all matrices then get
    the same leading axis.

    Args:
        problem: The linearised E and g of the interval(s).
        time_s: Section time for error messages [s].
    """

    start_keys = ("y", "dy")
    continuity_keys = ("y", "dy", "p1", "p0")
    end_keys = ("g", "dg")
    final_keys = ("p1", "p0", "g", "dg")

    def __init__(self, problem: LinearisedProblem, time_s: float | None = None):
        self.problem = problem
        pb = problem
        f, p = pb.f, pb.p
        self.layout = lay = StateLayout(f, p)
        aE, bE, cE, PE = pb.alpha_E, pb.beta_E, pb.gamma_E, pb.P_E
        ag, bg, cg, Pg = pb.alpha_g, pb.beta_g, pb.gamma_g, pb.P_g
        aEt, bEt, cEt = _t(aE), _t(bE), _t(cE)
        D = pb.basis.D
        nz = lay.size
        batch = aE.shape[:-2]

        # Gram products shared by Eq. (36) and the boundary rows.
        aa, ab, ac = aEt @ aE, aEt @ bE, aEt @ cE
        ba, bb, bc = bEt @ aE, bEt @ bE, bEt @ cE
        cc = cEt @ cE
        self._grams = (aa, ab, ac, ba, bb, bc)
        A_ho = np.zeros((*batch, f + p, f + p))
        A_ho[..., :f, :f] = 2 * aa
        A_ho[..., :f, f:] = _t(ag)
        A_ho[..., f:, :f] = ag
        # A constraint slot whose rows are all zero holds no constraint there: its mu obeys
        # mu'' = 0 and vanishes at the interval's end (mu = mu' = 0 in place of g = g' =
        # 0), so mu = 0 (the hard torque bounds' inactive slots, solvers/hard_torque.py).
        self.null_slots = null = null_slots(ag, bg, cg, Pg)
        slots = np.arange(p)
        A_ho[..., f + slots, f + slots] = null.astype(float)
        A_z = np.zeros((*batch, f + p, nz))
        A_z[..., :f, lay.y3] = 2 * (ab - ba)
        A_z[..., :f, lay.mu1] = -_t(bg)
        A_z[..., :f, lay.y2] = 2 * (ac - bb + _t(ac))
        A_z[..., :f, lay.mu] = _t(cg)
        A_z[..., :f, lay.y1] = 2 * (_t(bc) - bc)
        A_z[..., :f, lay.y0] = 2 * cc
        A_z[..., f:, lay.y3] = bg
        A_z[..., f:, lay.y2] = cg
        P = np.zeros((*batch, f + p, D.shape[0]))
        DD = D @ D
        aPE, bPE = aEt @ PE, bEt @ PE
        self._aPE, self._bPE = aPE, bPE
        P[..., :f, :] = -2 * (cEt @ PE - bPE @ D + aPE @ DD)
        P[..., f:, :] = -Pg @ DD
        self.A_ho, self.A_z, self.P = A_ho, A_z, P

        singular = SingularSystemError(
            "A_z,ho (Eq. (36)) is singular",
            time_s=time_s,
            hint="check that M_u has full row rank and that w_tau > 0",
        )
        if not np.all(np.isfinite(A_ho)):
            raise SingularSystemError("A_z,ho is not finite", time_s=time_s)
        rhs = np.concatenate([-A_z, P], axis=-1)
        try:
            top = np.linalg.solve(A_ho, rhs)
        except np.linalg.LinAlgError:
            raise singular from None
        # |A_ho| |x| / |b| bounds cond(A_ho) from below: a cheap test for near-singularity.
        growth = np.max(np.abs(top)) * np.max(np.abs(A_ho)) / max(np.max(np.abs(rhs)), 1e-300)
        if not (np.all(np.isfinite(top)) and growth < KKT_GROWTH_MAX):
            raise singular
        A = np.zeros((*batch, nz, nz))
        A[..., : f + p, :] = top[..., :nz]
        # Lower rows of Eq. (39): (y''')' <- y''', (mu')' <- mu', (y'')' <- y'', y' <- y'.
        eye_f, eye_p = np.eye(f), np.eye(p)
        A[..., f + p : 2 * f + p, lay.y3] = eye_f
        A[..., 2 * f + p : 2 * f + 2 * p, lay.mu1] = eye_p
        A[..., 2 * f + 2 * p : 3 * f + 2 * p, lay.y2] = eye_f
        A[..., 3 * f + 2 * p :, lay.y1] = eye_f
        P_fof = np.zeros((*batch, nz, D.shape[0]))
        P_fof[..., : f + p, :] = top[..., nz:]
        self.A_fof, self.P_fof = A, P_fof
        self._rows: BoundaryRows | None = None

    def augmented(self) -> np.ndarray:
        """[[A_fof, P_fof], [0, D]]: w = [z; phi] obeys w' = (this) w (Van Loan)."""
        nz, n = self.P_fof.shape[-2:]
        out = np.zeros((*self.P_fof.shape[:-2], nz + n, nz + n))
        out[..., :nz, :nz] = self.A_fof
        out[..., :nz, nz:] = self.P_fof
        out[..., nz:, nz:] = self.problem.basis.D
        return out

    def boundary_rows(self) -> BoundaryRows:
        """Row blocks of y, y', p1, p0, g, g' as affine functions of (z, phi) (cached)."""
        if self._rows is None:
            self._rows = self._boundary_rows()
        return self._rows

    def _boundary_rows(self) -> BoundaryRows:
        pb, lay = self.problem, self.layout
        ag, bg, cg, Pg = pb.alpha_g, pb.beta_g, pb.gamma_g, pb.P_g
        aa, ab, ac, ba, bb, bc = self._grams
        D = pb.basis.D
        f, p, nz = lay.f, lay.p, lay.size
        batch = ag.shape[:-2]

        def rows(k: int) -> np.ndarray:
            return np.zeros((*batch, k, nz))

        g_z, dg_z = rows(p), rows(p)
        g_z[..., lay.y2], g_z[..., lay.y1], g_z[..., lay.y0] = ag, bg, cg
        dg_z[..., lay.y3], dg_z[..., lay.y2], dg_z[..., lay.y1] = ag, bg, cg
        select = self.null_slots[..., :, None] * np.eye(p)  # null slots: mu, mu' instead
        g_z[..., lay.mu] += select
        dg_z[..., lay.mu1] += select
        y_z, dy_z = rows(f), rows(f)
        y_z[..., lay.y0] = np.eye(f)
        dy_z[..., lay.y1] = np.eye(f)
        # p1 = 2 a_E^T E + a_g^T mu with E = a_E y'' + b_E y' + c_E y + P_E phi
        p1_z = rows(f)
        p1_z[..., lay.y2], p1_z[..., lay.y1], p1_z[..., lay.y0] = 2 * aa, 2 * ab, 2 * ac
        p1_z[..., lay.mu] = _t(ag)
        # p0 = 2 b_E^T E + b_g^T mu - 2 a_E^T E' - a_g^T mu'
        p0_z = rows(f)
        p0_z[..., lay.y3] = -2 * aa
        p0_z[..., lay.y2] = 2 * (ba - ab)
        p0_z[..., lay.y1] = 2 * (bb - ac)
        p0_z[..., lay.y0] = 2 * bc
        p0_z[..., lay.mu] = _t(bg)
        p0_z[..., lay.mu1] = -_t(ag)
        R = {"y": y_z, "dy": dy_z, "p1": p1_z, "p0": p0_z, "g": g_z, "dg": dg_z}
        zero = np.zeros((*batch, f, D.shape[0]))
        C = {
            "y": zero,
            "dy": zero,
            "p1": 2 * self._aPE,
            "p0": 2 * self._bPE - 2 * self._aPE @ D,
            "g": Pg,
            "dg": Pg @ D,
        }
        return BoundaryRows(R, C)

    def error_vector(self, z: np.ndarray, phi: np.ndarray) -> np.ndarray:
        """E of Eq. (26) at a state z (one interval), shape (nE,) or (N, nE) for stacks."""
        pb = self.problem
        return self._affine(z, phi, pb.alpha_E, pb.beta_E, pb.gamma_E, pb.P_E)

    def constraint(self, z: np.ndarray, phi: np.ndarray) -> np.ndarray:
        """g of Eq. (27) at a state z (one interval)."""
        pb = self.problem
        return self._affine(z, phi, pb.alpha_g, pb.beta_g, pb.gamma_g, pb.P_g)

    def _affine(self, z, phi, alpha, beta, gamma, P) -> np.ndarray:
        """alpha y'' + beta y' + gamma y + P phi, the shared form of Eqs. (26)-(27)."""
        lay = self.layout
        z2 = np.atleast_2d(z)
        out = (
            z2[:, lay.y2] @ alpha.T
            + z2[:, lay.y1] @ beta.T
            + z2[:, lay.y0] @ gamma.T
            + np.atleast_2d(phi) @ P.T
        )
        return out[0] if np.ndim(z) == 1 else out


def null_slots(ag, bg, cg, Pg) -> np.ndarray:
    """Which constraint slots have all-zero rows (no constraint on that interval),
    shape (..., p) bool."""
    return ~(np.any(ag != 0, axis=-1) | np.any(bg != 0, axis=-1) | np.any(cg != 0, axis=-1)
             | np.any(Pg != 0, axis=-1))  # fmt: skip


def _t(X: np.ndarray) -> np.ndarray:
    """Transpose of the last two axes."""
    return np.swapaxes(X, -1, -2)
