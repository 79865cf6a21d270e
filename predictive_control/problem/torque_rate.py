r"""Segments with a torque-rate penalty: the torque as a variable of the section problem.

A rate term ``w_d tau'`` in E contains y''' (tau' = d/dt H_a^+ (M q'' + h)), which would
make the Lagrangian third order. Keeping the torque tau as an unknown of its own, with the
full (linearised) equation of motion as the constraint, keeps every order low:

    minimise  int |E_r|^2 + w_tau^2 |tau|^2 + w_d^2 |tau'|^2 ds
    subject to  F = M y'' + D_v y' + D_q y - H tau + c = 0        (f rows, multipliers lam)

with E_r = gamma_r y + P_r phi (the tracking rows of Eq. (26)). Euler-Lagrange:

    y:    M^T lam'' - D_v^T lam' + D_q^T lam + 2 gamma_r^T (gamma_r y + P_r phi) = 0
    tau:  2 w_tau^2 tau - H^T lam - 2 w_d^2 tau'' = 0
    F'' = 0:  M y'''' + D_v y''' + D_q y'' - H tau'' + c D^2 phi = 0

which is explicit in (y'''', lam'', tau''): z = [y'''; y''; y'; y; lam'; lam; tau'; tau],
size 6f + 2m, z' = A z + P phi. The "momenta" of the first variation are

    p1 = dL/dy'' = M^T lam,   p0 = dL/dy' - (dL/dy'')' = D_v^T lam - M^T lam',
    p_tau = dL/dtau' = 2 w_d^2 tau'.

Conditions: at s = 0, y = y_s, y' = q'_s and **tau = the torque applied just before**
(torque continuity: no sawtooth); at every junction y, y', p1, p0, tau, p_tau continuous and
F = F' = 0 at the end of the left segment; at s = H: p1 = p0 = p_tau = 0 and F = F' = 0.
That is K (6f + 2m) conditions for the K segment start states, banded as before. With
w_d -> 0 the problem tends to the one without the rate term (tau = Eq. (5) of the motion).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .euler_lagrange import BoundaryRows, _t
from .linearisation import LinearisedProblem


@dataclass(frozen=True)
class RateLayout:
    """Index slices of z = [y'''; y''; y'; y; lam'; lam; tau'; tau] for f DoF, m inputs."""

    f: int
    m: int

    @property
    def size(self) -> int:
        """dim z = 6f + 2m."""
        return 6 * self.f + 2 * self.m

    def _s(self, i: int, n: int = 1) -> slice:
        return slice(i * self.f, (i + n) * self.f)

    @property
    def y3(self) -> slice:
        return self._s(0)

    @property
    def y2(self) -> slice:
        return self._s(1)

    @property
    def y1(self) -> slice:
        return self._s(2)

    @property
    def y0(self) -> slice:
        return self._s(3)

    @property
    def lam1(self) -> slice:
        return self._s(4)

    @property
    def lam(self) -> slice:
        return self._s(5)

    @property
    def tau1(self) -> slice:
        return slice(6 * self.f, 6 * self.f + self.m)

    @property
    def tau(self) -> slice:
        return slice(6 * self.f + self.m, 6 * self.f + 2 * self.m)


class TorqueRateSystem:
    """First-order system and boundary rows of K segments with a torque-rate penalty.

    Args:
        problem: Stacked linearised problems (from ``linearise_segments``), which carry the
            full equation of motion (``mass``, ``d_dv``, ``d_dq``, ``id_const``).
        H: Distribution matrix, shape (f, m).
        w_tau: Torque weight [1/(N m)].
        w_rate: Torque-rate weight w_d [s/(N m)], > 0.
        state_rows: Rows of E that depend on y only (tracking, posture): E_x of the cost
            above (``gamma_r`` and ``P_r`` are these rows).
    """

    start_keys = ("y", "dy", "tau")
    continuity_keys = ("y", "dy", "p1", "p0", "tau", "ptau")
    end_keys = ("F", "dF")
    final_keys = ("p1", "p0", "ptau", "F", "dF")

    def __init__(
        self,
        problem: LinearisedProblem,
        H: np.ndarray,
        w_tau: float,
        w_rate: float,
        state_rows: np.ndarray,
    ):
        self.problem = problem
        M, Dv, Dq = problem.mass, problem.d_dv, problem.d_dq
        K, f = M.shape[0], M.shape[-1]
        m = H.shape[1]
        self.layout = lay = RateLayout(f, m)
        basis = problem.basis
        D, n = basis.D, basis.size
        gam_r, P_r = problem.gamma_E[:, state_rows], problem.P_E[:, state_rows]
        G, Gp = _t(gam_r) @ gam_r, _t(gam_r) @ P_r
        Cc = problem.id_const[:, :, None] * basis.constant_coefficients[None, None, :]
        Minv = np.linalg.inv(M)
        MinvT = _t(Minv)
        a = w_tau**2 / w_rate**2
        b = 1.0 / (2.0 * w_rate**2)
        eye_f, eye_m = np.eye(f), np.eye(m)
        nz = lay.size
        A = np.zeros((K, nz, nz))
        P = np.zeros((K, nz, n))
        # y'''' = M^-1 (-D_v y''' - D_q y'' + H tau'' - c D^2 phi), tau'' = a tau - b H^T lam
        A[:, lay.y3, lay.y3] = -Minv @ Dv
        A[:, lay.y3, lay.y2] = -Minv @ Dq
        A[:, lay.y3, lay.tau] = a * (Minv @ H)
        A[:, lay.y3, lay.lam] = -b * (Minv @ (H @ H.T))
        P[:, lay.y3] = -Minv @ Cc @ D @ D
        A[:, lay.y2, lay.y3] = eye_f
        A[:, lay.y1, lay.y2] = eye_f
        A[:, lay.y0, lay.y1] = eye_f
        # lam'' = M^-T (D_v^T lam' - D_q^T lam - 2 G y - 2 G_p phi)
        A[:, lay.lam1, lay.lam1] = MinvT @ _t(Dv)
        A[:, lay.lam1, lay.lam] = -MinvT @ _t(Dq)
        A[:, lay.lam1, lay.y0] = -2 * MinvT @ G
        P[:, lay.lam1] = -2 * MinvT @ Gp
        A[:, lay.lam, lay.lam1] = eye_f
        A[:, lay.tau1, lay.tau] = a * eye_m
        A[:, lay.tau1, lay.lam] = -b * H.T
        A[:, lay.tau, lay.tau1] = eye_m
        self.A_fof, self.P_fof = A, P
        self.w_rate = w_rate
        self._rows = self._boundary_rows(M, Dv, Dq, H, Cc, D)

    def augmented(self) -> np.ndarray:
        """[[A, P], [0, D]] per segment: w = [z; phi] obeys w' = (this) w."""
        K, nz, n = self.P_fof.shape
        out = np.zeros((K, nz + n, nz + n))
        out[:, :nz, :nz] = self.A_fof
        out[:, :nz, nz:] = self.P_fof
        out[:, nz:, nz:] = self.problem.basis.D
        return out

    def boundary_rows(self) -> BoundaryRows:
        """Row blocks of y, y', p1, p0, tau, p_tau, F, F' as affine maps of (z, phi)."""
        return self._rows

    def _boundary_rows(self, M, Dv, Dq, H, Cc, D) -> BoundaryRows:
        lay = self.layout
        K, f, m, nz, n = M.shape[0], lay.f, lay.m, lay.size, D.shape[0]

        def rows(k: int) -> np.ndarray:
            return np.zeros((K, k, nz))

        R = {key: rows(m if key in ("tau", "ptau") else f) for key in
             ("y", "dy", "p1", "p0", "tau", "ptau", "F", "dF")}  # fmt: skip
        R["y"][:, :, lay.y0] = np.eye(f)
        R["dy"][:, :, lay.y1] = np.eye(f)
        R["p1"][:, :, lay.lam] = _t(M)
        R["p0"][:, :, lay.lam] = _t(Dv)
        R["p0"][:, :, lay.lam1] = -_t(M)
        R["tau"][:, :, lay.tau] = np.eye(m)
        R["ptau"][:, :, lay.tau1] = 2 * self.w_rate**2 * np.eye(m)
        R["F"][:, :, lay.y2], R["F"][:, :, lay.y1], R["F"][:, :, lay.y0] = M, Dv, Dq
        R["F"][:, :, lay.tau] = -H
        R["dF"][:, :, lay.y3], R["dF"][:, :, lay.y2], R["dF"][:, :, lay.y1] = M, Dv, Dq
        R["dF"][:, :, lay.tau1] = -H
        zero_f, zero_m = np.zeros((K, f, n)), np.zeros((K, m, n))
        C = {
            "y": zero_f,
            "dy": zero_f,
            "p1": zero_f,
            "p0": zero_f,
            "tau": zero_m,
            "ptau": zero_m,
            "F": Cc,
            "dF": Cc @ D,
        }
        return BoundaryRows(R, C)
