"""The particular solution of a section (paper Eqs. (42)-(43), Sec. 2.9).

* :class:`FittedParticular`: z_p = P_p phi from the Sylvester equation
  ``-A_fof P_p + P_p D = P_fof`` (Eq. (43)). A_fof always has zero eigenvalues here (the
  twice-differentiated constraint holds neither y nor mu) and D of a polynomial basis is
  nilpotent, so the equation is singular but consistent: it is solved in the
  least-squares sense in Kronecker form, and a residual that does not vanish is true
  resonance (:class:`~predictive_control.errors.SylvesterResonanceError`).
* :class:`IntegratedParticular`: Eq. (38) integrated numerically from z_p(0) = 0 with the
  exact, unfitted reference, as the paper suggests.
"""

from __future__ import annotations

from functools import lru_cache

import numpy as np
import scipy.linalg as sla
from scipy.integrate import solve_ivp

from ..errors import SylvesterResonanceError
from ..problem.euler_lagrange import EulerLagrangeSystem

RESONANCE_TOL = 1e-6
"""Residual of Eq. (43) relative to P_fof above which the basis resonates with A_fof."""


@lru_cache(maxsize=32)
def _kron_d_identity(basis, nz: int) -> np.ndarray:
    """D^T (x) I_nz for a basis on an interval (the constant half of Eq. (43)'s matrix)."""
    return np.kron(basis.D.T, np.eye(nz))


class FittedParticular:
    """z_p = P_p phi(s) from the Sylvester equation (43)."""

    fitted = True

    def __init__(self, system: EulerLagrangeSystem, time_s: float | None):
        A, D, F = system.A_fof, system.problem.basis.D, system.P_fof
        nz, n = F.shape
        # Kronecker form of Eq. (43): (I_n (x) -A + D^T (x) I_nz) vec(P_p) = vec(P_fof).
        K = _kron_d_identity(system.problem.basis, nz).copy()
        for j in range(n):
            K[j * nz : (j + 1) * nz, j * nz : (j + 1) * nz] -= A
        rhs = F.reshape(-1, order="F")
        sol, *_ = sla.lstsq(K, rhs, lapack_driver="gelsy", check_finite=False)
        self.Pp = sol.reshape(nz, n, order="F")
        res = -A @ self.Pp + self.Pp @ D - F
        # Relative to the forcing: near resonance the solution grows and a residual
        # relative to |A P_p| would hide the missing component.
        self.residual = float(np.linalg.norm(res) / (np.linalg.norm(F) + 1e-300))
        if not self.residual < RESONANCE_TOL:
            basis = system.problem.basis.basis
            other = "trigonometric" if basis.kind == "polynomial" else "polynomial"
            raise SylvesterResonanceError(
                f"the Sylvester equation (43) has no solution for the {basis.describe()} "
                f"basis (resonance, relative residual {self.residual:.1e})",
                time_s=time_s,
                hint=f"try a {other} basis or another order/period, or particular='integration'",
            )
        self.system = system

    def value(self, s: float) -> np.ndarray:
        return self.Pp @ self.system.problem.basis.values(s)

    def forcing_fof(self, s: float) -> np.ndarray:
        return self.system.P_fof @ self.system.problem.basis.values(s)

    def boundary_forcing(self, s: float, rows) -> dict[str, np.ndarray]:
        phi = self.system.problem.basis.values(s)
        return {k: C @ phi for k, C in rows.C.items()}


class IntegratedParticular:
    """z_p from integrating Eq. (38) with the exact forcing, z_p(0) = 0 (paper Sec. 2.9)."""

    fitted = False

    def __init__(self, system: EulerLagrangeSystem, forcing, length: float):
        self.system = system
        self._forcing = forcing  # s -> (E_f, E_f', E_f'', g_f, g_f', g_f'')
        f, p = system.layout.f, system.layout.p
        lu = sla.lu_factor(system.A_ho)
        self._lu, self._f, self._p = lu, f, p
        nz = system.layout.size
        sol = solve_ivp(
            lambda s, z: system.A_fof @ z + self.forcing_fof(s),
            (0.0, length),
            np.zeros(nz),
            method="DOP853",
            rtol=1e-10,
            atol=1e-12,
            dense_output=True,
        )
        self._sol = sol
        self.residual = 0.0

    def forcing_fof(self, s: float) -> np.ndarray:
        pb = self.system.problem
        E, dE, ddE, _, _, ddg = self._forcing(s)
        rhs = np.concatenate(
            [-2 * (pb.gamma_E.T @ E - pb.beta_E.T @ dE + pb.alpha_E.T @ ddE), -ddg]
        )
        out = np.zeros(self.system.layout.size)
        out[: self._f + self._p] = sla.lu_solve(self._lu, rhs)
        return out

    def value(self, s: float) -> np.ndarray:
        return self._sol.sol(s)

    def boundary_forcing(self, s: float, rows=None) -> dict[str, np.ndarray]:
        pb = self.system.problem
        E, dE, _, g, dg, _ = self._forcing(s)
        zf = np.zeros(self._f)
        return {
            "y": zf,
            "dy": zf,
            "p1": 2 * pb.alpha_E.T @ E,
            "p0": 2 * pb.beta_E.T @ E - 2 * pb.alpha_E.T @ dE,
            "g": g,
            "dg": dg,
        }
