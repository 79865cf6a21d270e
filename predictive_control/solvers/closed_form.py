"""The closed-form solution of one section's linear optimisation problem (paper Sec. 2.9).

z(s) = z_h(s) + z_p(s) (Eq. (44)):

* particular solution z_p = P_p phi from the Sylvester equation
  ``-A_fof P_p + P_p D = P_fof`` (Eq. (43)), or, as the paper suggests as an alternative,
  by numerical integration of Eq. (38) with the exact (unfitted) reference;
* homogeneous solution by the matrix exponential, ``z_h = e^{s A_fof} c`` (Eq. (41));
* c from the boundary conditions ``A_bc c = b_bc`` (Eq. (48)).

Two numerical points the paper does not discuss (``docs/benchmark-spec.md``, pitfalls):

1. Eq. (43) is always singular here: the twice-differentiated constraint (33) contains
   neither y nor mu, so A_fof has zero eigenvalues, and D of a polynomial basis is
   nilpotent. The equation is consistent, so it is solved in the least-squares sense
   (Kronecker form); a residual that does not vanish is true resonance and raises
   :class:`~predictive_control.errors.SylvesterResonanceError`.
2. ``e^{s A_fof}`` over the whole horizon can grow by ~1e9 (4DoF arm). The default
   ``homogeneous="dichotomy"`` splits the modes by an ordered real Schur form into those
   with Re(lambda) <= sigma, anchored at s = 0, and the fast-growing ones, anchored at the
   end s = L: ``z_h(s) = V_1 e^{s S_1} c_1 + V_2 e^{(s - L) S_2} c_2``. This is only a
   reparametrisation of c (same solution space) with every entry bounded.
   ``homogeneous="direct"`` uses Eq. (41) literally.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import scipy.linalg as sla

from ..errors import SettingsError, SingularSystemError
from ..problem.euler_lagrange import EulerLagrangeSystem
from ..problem.linearisation import LinearisedProblem
from .homogeneous_solution import HomogeneousSolution
from .particular_solution import FittedParticular, IntegratedParticular

BC_RCOND_MIN = 1e-15
"""Reciprocal condition number (after equilibration) below which A_bc is singular."""


@dataclass(frozen=True)
class SectionStart:
    """Boundary data at s = 0 (Eqs. (14)-(15)): deviation y_s and velocity q'_s."""

    y: np.ndarray
    v: np.ndarray


class SectionSolution:
    """The optimal motion of one section: evaluate it at any s in [0, L] [s].

    Built by :func:`solve_section`. ``state(s)`` returns z = [y'''; mu'; y''; mu; y'; y].

    Attributes:
        system: The Euler-Lagrange system of the section.
        length: Horizon L = Delta t_e [s].
    """

    def __init__(
        self,
        system: EulerLagrangeSystem,
        homogeneous: HomogeneousSolution,
        c: np.ndarray,
        particular,
        start: SectionStart,
        A_bc: np.ndarray,
        b_bc: np.ndarray,
        sylvester_residual: float,
        z0: np.ndarray,
    ):
        self.system = system
        self.length = homogeneous.length
        self._hom = homogeneous
        self.c = c
        self._particular = particular
        self.start = start
        self.A_bc, self.b_bc = A_bc, b_bc
        self.sylvester_residual = sylvester_residual
        self._z0 = z0
        self._aug = system.augmented()
        self._powers: dict[float, list[np.ndarray]] = {}
        self._step_matrices: dict[float, np.ndarray] = {}

    @property
    def layout(self):
        """Index slices of z."""
        return self.system.layout

    def state(self, s: float) -> np.ndarray:
        """z(s) from the representation of Eq. (44), accurate on the whole section."""
        return self._hom.matrix(s) @ self.c + self._particular.value(s)

    def state_near_start(self, s: float, step: float) -> np.ndarray:
        """z(s) for s = j * step by propagating [z; phi] from s = 0 (fast path).

        ``e^{step * [[A, P], [0, D]]}`` is computed once per step size and its powers
        cached, so evaluating a section at the plant's RK4 stages costs matrix-vector
        products only. Exact up to rounding (Van Loan's augmented exponential).
        """
        j = s / step
        jr = int(round(j))
        if not self._particular.fitted or abs(j - jr) > 1e-6 or jr < 0 or jr > 400:
            return self.state(s)
        powers = self._powers.get(step)
        if powers is None:
            phi0 = self.system.problem.basis.values(0.0)
            powers = [np.concatenate([self._z0, phi0])]
            self._powers[step] = powers
            self._step_matrices[step] = sla.expm(step * self._aug)
        step_matrix = self._step_matrices[step]
        while len(powers) <= jr:
            powers.append(step_matrix @ powers[-1])
        return powers[jr][: self._z0.size]

    def stage_states(self, count: int, step: float) -> np.ndarray:
        """z(j step) for j = 0 .. count - 1, shape (count, nz): :meth:`state_near_start`
        at each."""
        inside = min(count, 401) if self._particular.fitted else 0
        Z = np.empty((count, self._z0.size))
        if inside:
            self.state_near_start((inside - 1) * step, step)  # fills the cache
            Z[:inside] = np.array(self._powers[step][:inside])[:, : self._z0.size]
        for j in range(inside, count):
            Z[j] = self.state(j * step)
        return Z

    def stage_points(
        self, first: int, count: int, step: float, q_start: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """The planned motion (q_start + y, y', y'') at s = j step, j = first .. first +
        count - 1, on a Euclidean configuration (nq = f, ``q_start`` (f,)), shapes
        (count, f): :meth:`stage_states`' rows."""
        Z = self.stage_states(first + count, step)[first:]
        lay = self.layout
        return q_start + Z[:, lay.y0], Z[:, lay.y1], Z[:, lay.y2]

    @property
    def torque_rows(self) -> slice:
        """Rows of E holding w_tau * tau."""
        return self.system.problem.torque_rows

    def error_vector(self, s: float, z: np.ndarray) -> np.ndarray:
        """E of Eq. (26) at local time s and state z."""
        return self.system.error_vector(z, self.system.problem.basis.values(s))

    def motion(self, s: float, step: float | None = None) -> tuple[np.ndarray, ...]:
        """(y, y', y'') of the planned motion at s: deviation, velocity, acceleration."""
        z = self.state(s) if step is None else self.state_near_start(s, step)
        lay = self.layout
        return z[lay.y0], z[lay.y1], z[lay.y2]

    def residuals(self, n_samples: int = 21) -> dict[str, float]:
        """How well the section solution satisfies its equations (all relative, ~0).

        Returns:
            ``ode``: max relative residual of z' = A_fof z + P_fof phi (Eq. (38)), z' by
            central differences of :meth:`state`; ``boundary``: relative residual of
            A_bc c = b_bc (Eq. (48)); ``constraint``: max |g(s)| along the section relative
            to the scale of g's terms (Eq. (27)); ``sylvester``: relative residual of
            Eq. (43) (0 for the integrated particular solution).
        """
        sys_ = self.system
        basis = sys_.problem.basis
        L = self.length
        ss = np.linspace(0.02 * L, 0.98 * L, n_samples)
        eps = 1e-5 * L
        ode, g_max, g_scale = 0.0, 0.0, 1e-300
        for s in ss:
            z = self.state(s)
            dz = (self.state(s + eps) - self.state(s - eps)) / (2 * eps)
            rhs = sys_.A_fof @ z + self._particular.forcing_fof(s)
            ode = max(ode, np.linalg.norm(dz - rhs) / max(np.linalg.norm(rhs), 1e-12))
            g = sys_.constraint(z, basis.values(s)) if self._particular.fitted else None
            if g is not None:
                pb, lay = sys_.problem, sys_.layout
                scale = np.linalg.norm(pb.alpha_g @ z[lay.y2]) + np.linalg.norm(pb.P_g)
                g_max, g_scale = max(g_max, np.linalg.norm(g)), max(g_scale, scale)
        bc = np.linalg.norm(self.A_bc @ self.c - self.b_bc) / max(np.linalg.norm(self.b_bc), 1e-300)
        return {
            "ode": float(ode),
            "boundary": float(bc),
            "constraint": float(g_max / g_scale),
            "sylvester": float(self.sylvester_residual),
        }


def solve_section(
    problem: LinearisedProblem,
    start: SectionStart,
    length: float,
    *,
    particular: str = "sylvester",
    homogeneous: str = "dichotomy",
    time_s: float | None = None,
) -> SectionSolution:
    """Solve one section's linear two-point boundary-value problem in closed form.

    Args:
        problem: Linearised E and g (Eqs. (26)-(27)).
        start: y and q' at s = 0 (Eqs. (14)-(15)).
        length: Horizon L = Delta t_e [s].
        particular: "sylvester" (Eq. (43)) or "integration" (numerical, exact forcing).
        homogeneous: "dichotomy" (default, well conditioned) or "direct" (Eq. (41)).
        time_s: Section start time, for error messages [s].

    Raises:
        SylvesterResonanceError: Eq. (43) has no solution for this basis.
        SingularSystemError: A_z,ho or A_bc is singular.
    """
    if particular not in ("sylvester", "integration"):
        raise SettingsError("particular", particular, "use 'sylvester' or 'integration'")
    if homogeneous not in ("dichotomy", "direct"):
        raise SettingsError("homogeneous", homogeneous, "use 'dichotomy' or 'direct'")
    system = EulerLagrangeSystem(problem, time_s)
    if particular == "sylvester":
        part = FittedParticular(system, time_s)
    else:
        part = IntegratedParticular(system, problem.exact_forcing, length)
    hom = HomogeneousSolution(system.A_fof, length, homogeneous)
    rows = system.boundary_rows()
    R = rows.R
    Z0, ZL = hom.matrix(0.0), hom.matrix(length)
    zp0, zpL = part.value(0.0), part.value(length)
    off = part.boundary_forcing(length, rows)
    blocks_A = [R["y"] @ Z0, R["dy"] @ Z0]
    blocks_b = [start.y - R["y"] @ zp0, start.v - R["dy"] @ zp0]
    for key in ("p1", "p0", "g", "dg"):
        blocks_A.append(R[key] @ ZL)
        blocks_b.append(-(R[key] @ zpL + off[key]))
    A_bc, b_bc = np.vstack(blocks_A), np.concatenate(blocks_b)
    c = solve_equilibrated(A_bc, b_bc, "A_bc (Eq. (48))", time_s)
    z0 = Z0 @ c + zp0
    return SectionSolution(system, hom, c, part, start, A_bc, b_bc, part.residual, z0)


def solve_equilibrated(A: np.ndarray, b: np.ndarray, name: str, time_s: float | None) -> np.ndarray:
    """Solve A x = b after scaling rows and columns to unit norm; singular -> error."""
    if not (np.all(np.isfinite(A)) and np.all(np.isfinite(b))):
        raise SingularSystemError(f"{name} has non-finite entries", time_s=time_s)
    r = 1.0 / np.maximum(np.linalg.norm(A, axis=1), 1e-300)
    As = A * r[:, None]
    col = 1.0 / np.maximum(np.linalg.norm(As, axis=0), 1e-300)
    As = As * col[None, :]
    lu = sla.lu_factor(As, check_finite=False)
    gecon = sla.get_lapack_funcs("gecon", (lu[0],))
    rcond, _ = gecon(lu[0], np.linalg.norm(As, 1), norm="1")
    if not rcond > BC_RCOND_MIN:
        raise SingularSystemError(
            f"{name} is singular (rcond {rcond:.1e} after equilibration)",
            time_s=time_s,
            hint="shorten the horizon or change the weights/basis",
        )
    return col * sla.lu_solve(lu, b * r, check_finite=False)
