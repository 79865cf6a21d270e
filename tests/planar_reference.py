"""An independent, hand-derived model of a planar chain with passive joints (test reference).

Nothing here uses Pinocchio or the toolkit: the equations are written out from Lagrange's
equations in the paper's absolute link angles ``phi_i`` (measured from the x axis, Sec. 3.1)
and only then mapped to the URDF's relative joint angles, so that the toolkit's CRBA/RNEA
model of ``robots/planar_*.urdf`` can be checked against it.

Model (the benchmark of ``/work/shared/spec/benchmark.md``): n uniform beams in a horizontal
plane (no gravity), link i of mass m_i [kg], centroidal inertia J_i [kg m^2], length l_i [m],
centre of mass at mid-link; a point mass m_tip [kg] at the end point A_{n+1}; linear
torsional springs k [N m/rad] (relaxed at relative angle 0) and dampers c [N m s/rad] on
chosen *relative* joints.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field

import numpy as np


@dataclass(frozen=True)
class PlanarChainReference:
    """Hand-derived equations of motion of a planar chain (see :meth:`h_abs` for the maths).

    Attributes:
        masses: Link masses m_i [kg], one per link.
        inertias: Centroidal moments of inertia J_i [kg m^2].
        lengths: Link lengths l_i [m].
        tip_mass: Point mass at the end point [kg].
        springs: 0-based joint index j -> (k_j [N m/rad], c_j [N m s/rad]) acting on the
            relative angle theta_j = phi_j - phi_{j-1} (theta_0 = phi_0).
    """

    masses: Sequence[float]
    inertias: Sequence[float]
    lengths: Sequence[float]
    tip_mass: float
    springs: Mapping[int, tuple[float, float]] = field(default_factory=dict)

    @property
    def n(self) -> int:
        """Number of links (and of degrees of freedom)."""
        return len(self.masses)

    def mu(self) -> np.ndarray:
        """Constant inertia coefficients mu_jk [kg m^2] with M_abs,jk = mu_jk cos(phi_j - phi_k).

        A mass point P on link i at distance d from joint A_i has velocity
        ``sum_{j<i} l_j phi_j' e_perp(phi_j) + d phi_i' e_perp(phi_i)``; with lever arms
        a_j(P) = l_j (j < i), d (j = i), 0 (j > i) and ``e_perp(a) . e_perp(b) = cos(a - b)``
        it contributes ``m_P a_j a_k cos(phi_j - phi_k)``. Mass points: each link's COM
        (d = l_i / 2) and the tip mass (on the last link, d = l_n); plus J_i on the diagonal.
        """
        n = self.n
        mu = np.diag(np.asarray(self.inertias, dtype=float))
        points = [(i, 0.5 * self.lengths[i], self.masses[i]) for i in range(n)]
        points.append((n - 1, self.lengths[n - 1], self.tip_mass))
        for link, d, m in points:
            lever = np.zeros(n)
            lever[:link] = self.lengths[:link]
            lever[link] = d
            mu += m * np.outer(lever, lever)
        return mu

    # -- absolute angles phi (paper) -------------------------------------------------------
    def mass_matrix_abs(self, phi: np.ndarray) -> np.ndarray:
        """M_abs(phi) [kg m^2], shape (n, n): ``T = 1/2 phi'^T M_abs phi'``."""
        return self.mu() * np.cos(phi[:, None] - phi[None, :])

    def relative_angles(self, phi: np.ndarray) -> np.ndarray:
        """theta = L^{-1} phi: theta_0 = phi_0, theta_j = phi_j - phi_{j-1} [rad]."""
        return np.diff(phi, prepend=0.0)

    def h_abs(self, phi: np.ndarray, dphi: np.ndarray) -> np.ndarray:
        """h_abs(phi, phi') [N m], shape (n,): ``M_abs phi'' + h_abs = Q_motors``.

        Lagrange's equations with ``T = 1/2 sum_jk mu_jk cos(phi_j - phi_k) phi_j' phi_k'``:
        ``d/dt dT/dphi_j' = sum_k M_jk phi_k'' - sum_k mu_jk sin(phi_j - phi_k)
        (phi_j' - phi_k') phi_k'`` and ``dT/dphi_j = -sum_k mu_jk sin(phi_j - phi_k) phi_j'
        phi_k'``; their difference leaves the centripetal terms
        ``sum_k mu_jk sin(phi_j - phi_k) phi_k'^2``.

        A spring-damper on relative joint j has potential ``1/2 k theta_j^2`` and Rayleigh
        function ``1/2 c theta_j'^2``; with theta_j = phi_j - phi_{j-1} its generalised force
        ``s = k theta_j + c theta_j'`` enters h_j with +s and h_{j-1} with -s (only h_0 for
        j = 0). No gravity (horizontal plane).
        """
        h = (self.mu() * np.sin(phi[:, None] - phi[None, :])) @ (dphi**2)
        theta, dtheta = self.relative_angles(phi), self.relative_angles(dphi)
        for j, (k, c) in self.springs.items():
            s = k * theta[j] + c * dtheta[j]
            h[j] += s
            if j > 0:
                h[j - 1] -= s
        return h

    # -- relative angles q (URDF) -----------------------------------------------------------
    def L(self) -> np.ndarray:
        """phi = L q with L lower-triangular ones (q_0 = phi_0, q_i = phi_i - phi_{i-1})."""
        return np.tril(np.ones((self.n, self.n)))

    def mass_matrix(self, q: np.ndarray) -> np.ndarray:
        """M_rel(q) = L^T M_abs(L q) L [kg m^2], shape (n, n).

        L is constant, so ``T = 1/2 q'^T (L^T M_abs L) q'`` and Lagrange's equations in q are
        L^T times those in phi; a motor torque on relative joint j (+tau on link j, -tau on
        link j-1) becomes the unit column e_j, i.e. H = selection matrix.
        """
        L = self.L()
        return L.T @ self.mass_matrix_abs(L @ q) @ L

    def nonlinear_terms(self, q: np.ndarray, v: np.ndarray) -> np.ndarray:
        """h_rel(q, q') = L^T h_abs(L q, L q') [N m], shape (n,)."""
        L = self.L()
        return L.T @ self.h_abs(L @ q, L @ v)

    def tip_position(self, q: np.ndarray) -> np.ndarray:
        """End point A_{n+1} = sum_i l_i [cos phi_i, sin phi_i] [m], shape (2,)."""
        phi = self.L() @ q
        lengths = np.asarray(self.lengths, dtype=float)
        return np.array([lengths @ np.cos(phi), lengths @ np.sin(phi)])

    def energy(self, q: np.ndarray, v: np.ndarray) -> float:
        """Kinetic plus spring energy [J] (relative coordinates)."""
        kinetic = 0.5 * v @ self.mass_matrix(q) @ v
        spring = sum(0.5 * k * q[j] ** 2 for j, (k, _) in self.springs.items())
        return float(kinetic + spring)

    def dissipation(self, v: np.ndarray) -> np.ndarray:
        """Damper power sum_j c_j theta_j'^2 [W] for velocities of shape (..., n)."""
        v = np.asarray(v, dtype=float)
        return sum(c * v[..., j] ** 2 for j, (_, c) in self.springs.items())


PLANAR_3DOF_REFERENCE = PlanarChainReference(
    masses=(8.0, 6.0, 6.0),
    inertias=(0.45, 0.2, 0.2),
    lengths=(0.8, 0.6, 0.6),
    tip_mass=10.0,
    springs={2: (10.0, 2.0)},
)
"""Paper Table 1: A3 passive (k = 10 N m/rad, c = 2 N m s/rad), tip mass 10 kg."""

PLANAR_4DOF_REFERENCE = PlanarChainReference(
    masses=(2.0, 2.0, 1.0, 1.0),
    inertias=(0.0417, 0.0417, 0.0208, 0.0208),
    lengths=(0.5, 0.5, 0.5, 0.5),
    tip_mass=2.0,
    springs={1: (16.0, 4.0), 3: (8.0, 2.0)},
)
"""Paper Table 2: A2 (k = 16, c = 4) and A4 (k = 8, c = 2) passive, tip mass 2 kg."""
