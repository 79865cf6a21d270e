r"""Segments with a torque-rate penalty: the torque as a variable of the section problem.

A rate term ``w_d tau'`` in E contains y''' (tau' = d/dt H_a^+ (M q'' + h)), which would
make the Lagrangian third order. Keeping the torque tau as an unknown of its own, with the
full (linearised) equation of motion as the constraint, keeps every order low:

    minimise  int |E_x|^2 + w_tau^2 |tau|^2 + w_d^2 |tau'|^2 ds
    subject to  F = M y'' + D_v y' + D_q y - H tau + c = 0        (f rows, multipliers lam)

with E_x = b y' + c y + P phi the rows of Eq. (26) that do not involve the torque
(tracking, posture, velocity; alpha_E vanishes on them, b = beta_E, c = gamma_E, P = P_E).
Euler-Lagrange (dL/dy - (dL/dy')' + (dL/dy'')'' = 0 with E_x' = b y'' + c y' + P D phi):

    y:    M^T lam'' - D_v^T lam' + D_q^T lam
          + 2 (c^T c y + (c^T b - b^T c) y' - b^T b y'' + (c^T P - b^T P D) phi) = 0
    tau:  2 w_tau^2 tau - H^T lam - 2 w_d^2 tau'' = 0
    F'' = 0:  M y'''' + D_v y''' + D_q y'' - H tau'' + c D^2 phi = 0

which is explicit in (y'''', lam'', tau''). The state is z of Eq. (35) with the
multipliers mu replaced by (lam, tau): z = [y'''; lam'; tau'; y''; lam; tau; y'; y], size
6f + 2m, z' = A z + P phi. So the first 2f + m rows of A are dense and the others copy
derivatives (the shift structure of Eq. (39), which the compiled flows rely on). The
"momenta" of the first variation are

    p1 = dL/dy'' = M^T lam,   p0 = dL/dy' - (dL/dy'')' = D_v^T lam - M^T lam' + 2 b^T E_x,
    p_tau = dL/dtau' = 2 w_d^2 tau'.

Conditions: at s = 0, y = y_s, y' = q'_s and **tau = the torque applied just before**
(torque continuity: no sawtooth); at every junction y, y', tau, p1, p0, p_tau continuous and
F = F' = 0 at the end of the left segment; at s = H: p1 = p0 = p_tau = 0 and F = F' = 0.
That is K (6f + 2m) conditions for the K segment start states, banded as before. With
w_d -> 0 the problem tends to the one without the rate term (tau = Eq. (5) of the motion).
The compiled kernel of the same system is
:func:`~predictive_control.solvers.compiled.torque_rate.torque_rate_system`.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .euler_lagrange import BoundaryRows, _t
from .linearisation import LinearisedProblem

STATE_TERMS = ("tracking", "posture", "velocity")
"""Cost terms whose rows the torque-rate variant keeps as they are (they do not involve the
torque); the effort term becomes the torque variable's own weight."""


def state_rows(rows: dict[str, slice]) -> np.ndarray:
    """Indices of the rows of E of :data:`STATE_TERMS` (E_x of the module docstring)."""
    kept = [rows[name] for name in STATE_TERMS if name in rows]
    return np.concatenate([np.arange(r.start, r.stop) for r in kept]).astype(np.int64)


@dataclass(frozen=True)
class RateLayout:
    """Index slices of z = [y'''; lam'; tau'; y''; lam; tau; y'; y] for f DoF, m inputs:
    :class:`~predictive_control.problem.euler_lagrange.StateLayout` (Eq. (35)) with
    p = f + m multipliers mu = (lam, tau)."""

    f: int
    m: int

    @property
    def p(self) -> int:
        """Size of the block (lam, tau) in the places of mu: f + m."""
        return self.f + self.m

    @property
    def size(self) -> int:
        """dim z = 6f + 2m."""
        return 6 * self.f + 2 * self.m

    @property
    def y3(self) -> slice:
        return slice(0, self.f)

    @property
    def lam1(self) -> slice:
        return slice(self.f, 2 * self.f)

    @property
    def tau1(self) -> slice:
        return slice(2 * self.f, 2 * self.f + self.m)

    @property
    def y2(self) -> slice:
        return slice(2 * self.f + self.m, 3 * self.f + self.m)

    @property
    def lam(self) -> slice:
        return slice(3 * self.f + self.m, 4 * self.f + self.m)

    @property
    def tau(self) -> slice:
        return slice(4 * self.f + self.m, 4 * self.f + 2 * self.m)

    @property
    def y1(self) -> slice:
        return slice(4 * self.f + 2 * self.m, 5 * self.f + 2 * self.m)

    @property
    def y0(self) -> slice:
        return slice(5 * self.f + 2 * self.m, 6 * self.f + 2 * self.m)


class TorqueRateSystem:
    """First-order system and boundary rows of K segments with a torque-rate penalty.

    Args:
        problem: Stacked linearised problems (from ``linearise_segments``), which carry the
            full equation of motion (``mass``, ``d_dv``, ``d_dq``, ``id_const``).
        H: Distribution matrix, shape (f, m).
        w_tau: Torque weight [1/(N m)].
        w_rate: Torque-rate weight w_d [s/(N m)], > 0.
        state_rows: Rows of E that do not involve the torque (tracking, posture,
            velocity; :func:`state_rows`): E_x of the cost above.
    """

    start_keys = ("y", "dy", "tau")
    continuity_keys = ("y", "dy", "tau", "p1", "p0", "ptau")
    end_keys = ("F", "dF")
    final_keys = ("p1", "p0", "ptau", "F", "dF")
    boundary_keys = ("y", "dy", "tau", "p1", "p0", "ptau", "F", "dF")
    """Every quantity of :meth:`boundary_rows`, in the compiled kernel's row order."""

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
        if np.any(problem.alpha_E[:, state_rows] != 0):
            raise ValueError("the torque-rate variant's state rows must not contain y''")
        b_x, c_x = problem.beta_E[:, state_rows], problem.gamma_E[:, state_rows]
        P_x = problem.P_E[:, state_rows]
        cc, cb, bb = _t(c_x) @ c_x, _t(c_x) @ b_x, _t(b_x) @ b_x
        bP = _t(b_x) @ P_x
        forcing = _t(c_x) @ P_x - bP @ D  # c^T P - b^T P D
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
        # lam'' = M^-T (D_v^T lam' - D_q^T lam - 2 c^T c y - 2 (c^T b - b^T c) y'
        #               + 2 b^T b y'' - 2 (c^T P - b^T P D) phi)
        A[:, lay.lam1, lay.lam1] = MinvT @ _t(Dv)
        A[:, lay.lam1, lay.lam] = -MinvT @ _t(Dq)
        A[:, lay.lam1, lay.y0] = -2 * MinvT @ cc
        A[:, lay.lam1, lay.y1] = -2 * MinvT @ (cb - _t(cb))
        A[:, lay.lam1, lay.y2] = 2 * MinvT @ bb
        P[:, lay.lam1] = -2 * MinvT @ forcing
        A[:, lay.lam, lay.lam1] = eye_f
        A[:, lay.tau1, lay.tau] = a * eye_m
        A[:, lay.tau1, lay.lam] = -b * H.T
        A[:, lay.tau, lay.tau1] = eye_m
        self.A_fof, self.P_fof = A, P
        self.w_rate = w_rate
        self._rows = self._boundary_rows(M, Dv, Dq, H, Cc, D, (bb, _t(cb), bP))

    def augmented(self) -> np.ndarray:
        """[[A, P], [0, D]] per segment: w = [z; phi] obeys w' = (this) w."""
        K, nz, n = self.P_fof.shape
        out = np.zeros((K, nz + n, nz + n))
        out[:, :nz, :nz] = self.A_fof
        out[:, :nz, nz:] = self.P_fof
        out[:, nz:, nz:] = self.problem.basis.D
        return out

    def boundary_rows(self) -> BoundaryRows:
        """Row blocks of y, y', tau, p1, p0, p_tau, F, F' as affine maps of (z, phi)."""
        return self._rows

    def _boundary_rows(self, M, Dv, Dq, H, Cc, D, grams) -> BoundaryRows:
        """The rows; ``grams`` = (b^T b, b^T c, b^T P) of the state rows (the p0 term)."""
        lay = self.layout
        K, f, m, nz, n = M.shape[0], lay.f, lay.m, lay.size, D.shape[0]
        bb, bc, bP = grams

        def rows(k: int) -> np.ndarray:
            return np.zeros((K, k, nz))

        R = {key: rows(m if key in ("tau", "ptau") else f) for key in self.boundary_keys}
        R["y"][:, :, lay.y0] = np.eye(f)
        R["dy"][:, :, lay.y1] = np.eye(f)
        R["p1"][:, :, lay.lam] = _t(M)
        R["p0"][:, :, lay.lam] = _t(Dv)
        R["p0"][:, :, lay.lam1] = -_t(M)
        R["p0"][:, :, lay.y1] = 2 * bb  # + 2 b^T E_x with E_x = b y' + c y + P phi
        R["p0"][:, :, lay.y0] = 2 * bc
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
            "p0": 2 * bP,
            "tau": zero_m,
            "ptau": zero_m,
            "F": Cc,
            "dF": Cc @ D,
        }
        return BoundaryRows(R, C)
