"""The multi-segment section by each segment's dichotomy: fast modes do not break it.

The compiled solve (:mod:`.multisegment`) writes each segment's solution from its start
state, ``w_k(sigma) = e^{sigma B_k} w_k(0)`` with ``B_k = [[A_k, P_k], [0, D]]`` (Van
Loan's augmented matrix). Its fastest mode grows like e^{h rho} over a segment of length h,
so h rho must stay below ~20
(:data:`~predictive_control.control.multisegment_settings.MAX_SEGMENT_GROWTH`):
a stiff, damped passive chain (rho ~ 6000 1/s) needs 125 segments of 3 ms.

Here each segment's solutions are parametrised by the segment's dichotomy instead, as the
paper's homogeneous solution does for its one interval (Eq. (41) with the ordered real
Schur form; :class:`~predictive_control.solvers.homogeneous_solution.HomogeneousSolution`):

    w_k(sigma) = Z_k(sigma) c_k,   Z_k(sigma) = [V_1 e^{sigma S_1}, V_2 e^{(sigma - h) S_2}],

the slow and decaying modes (S_1, and D's) anchored at the segment's start, the growing ones
(S_2) at its end. Every entry of Z_k stays bounded on [0, h], whatever h rho, so the
junction conditions (the same rows: y, y', p1, p0 continuous, g = g' = 0 at every segment
end, the start and end conditions, Eqs. (14)-(17), (45)-(46)) in the unknowns c_k form a
well-conditioned banded system. The basis part of w is fixed by n more rows per segment,
[0 I] w_k(0) = phi(0). It solves the same variational section problem as the compiled
solve: where both run their plans agree to rounding (``tests/test_dichotomy.py``).

This module is the numpy path (scipy's Schur form, exponentials and banded LU): the
reference of the compiled dichotomy (:mod:`.compiled_dichotomy`, the same construction in
one compiled call per section), which the ``"dichotomy"`` solver runs where it covers the
section; ``"dichotomy-numpy"`` runs this one.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import scipy.linalg as sla

from ..model.dynamics import PartitionedDynamics
from ..problem.linearisation import LinearisedProblem
from .homogeneous_solution import _split_threshold
from .junction_system import solve_equilibrated_banded
from .multisegment_plan import MultiSegmentPlan
from .reference import first_order_system

QUARTERS = 4
"""Z(sigma) is cached at sigma = j h / QUARTERS, j = 0 .. QUARTERS: the segment's start,
middle and end, and the joint limits' quarter-point samples."""


class _Dichotomy:
    """The ordered real Schur split of one segment's balanced augmented matrix: the same
    construction as :class:`~predictive_control.solvers.homogeneous_solution.HomogeneousSolution`
    (modes with Re(lambda) above about DICHOTOMY_GROWTH / h anchored at the segment's end),
    with one Schur form reordered (LAPACK trsen) instead of an eigenvalue pass and a
    sorted Schur form."""

    def __init__(self, B: np.ndarray, h: float):
        _, (scale, _) = sla.matrix_balance(B, permute=False, separate=True)
        self.scale = scale
        self.A = A = B / scale[:, None] * scale[None, :]
        self.length = h
        self.V1 = self.S1 = self.V2 = self.S2 = None
        T, Q = sla.schur(A, output="real")
        real = np.diag(T)  # (LAPACK's standard 2x2 blocks have equal diagonal entries)
        sigma = _split_threshold(real, h)
        select = real <= sigma
        if select.all():
            return
        T, Q, _, _, sdim, _, _, info = sla.lapack.dtrsen(select.astype(np.int32), T, Q, job="N")
        if info != 0:  # reordering failed (close eigenvalues): the sorted Schur form
            T, Q, sdim = sla.schur(A - sigma * np.eye(A.shape[0]), output="real", sort="lhp")
            T = T + sigma * np.eye(A.shape[0])
        S11, S12, S22 = T[:sdim, :sdim], T[:sdim, sdim:], T[sdim:, sdim:]
        Y, factor, info = sla.lapack.dtrsyl(S11, S22, -S12, isgn=-1)
        Y = sla.solve_sylvester(S11, -S22, -S12) if info < 0 else Y / factor
        self.V1, self.V2 = Q[:, :sdim], Q[:, :sdim] @ Y + Q[:, sdim:]
        self.S1, self.S2 = S11, S22

    def matrix(self, s: float) -> np.ndarray:
        """Z(s) = D [V1 e^{s S1}, V2 e^{(s - h) S2}] (or D e^{s A} without growing modes)."""
        if self.V1 is None:
            return self.scale[:, None] * sla.expm(s * self.A)
        blocks = [self.V1 @ sla.expm(s * self.S1), self.V2 @ sla.expm((s - self.length) * self.S2)]
        return self.scale[:, None] * np.hstack(blocks)


class SegmentBasis:
    """Z(sigma) of one segment (module docstring), its values at the segment's quarter
    points (:data:`QUARTERS`) computed from two exponentials, and chains of them at the
    plant's stage times from one more.

    Args:
        augmented: B = [[A, P], [0, D]], shape (N, N).
        h: Segment length [s].
    """

    def __init__(self, augmented: np.ndarray, h: float):
        self.solution = sol = _Dichotomy(augmented, h)
        self.h = h
        self._cache: dict[float, np.ndarray] = {}
        if sol.V1 is None:  # no growing mode: Z(sigma) = e^{sigma B}
            quarter = sla.expm(0.25 * h * sol.A)
            self._blocks = None
            power = np.eye(quarter.shape[0])
            for j in range(QUARTERS + 1):
                self._cache[h if j == QUARTERS else j * 0.25 * h] = sol.scale[:, None] * power
                power = power @ quarter
            return
        # e^{sigma S1} and e^{(sigma - h) S2} at the quarter points sigma = j h / 4 (the
        # start, middle and end, and the joint limits' samples): two exponentials, their
        # powers (each one contracts: S1's modes are the slow ones, -S2's decay).
        F1 = sla.expm(0.25 * h * sol.S1)
        G2 = sla.expm(-0.25 * h * sol.S2)
        self._blocks = (sol.V1, sol.S1, sol.V2, sol.S2)
        e1 = [np.eye(F1.shape[0])]
        e2 = [np.eye(G2.shape[0])]
        for _ in range(QUARTERS):
            e1.append(e1[-1] @ F1)
            e2.append(e2[-1] @ G2)
        for j in range(QUARTERS + 1):
            sigma = h if j == QUARTERS else j * 0.25 * h
            blocks = [sol.V1 @ e1[j], sol.V2 @ e2[QUARTERS - j]]
            self._cache[sigma] = sol.scale[:, None] * np.hstack(blocks)

    def matrix(self, sigma: float) -> np.ndarray:
        """Z(sigma), shape (N, N) (sigma clipped into [0, h])."""
        sigma = min(max(sigma, 0.0), self.h)
        Z = self._cache.get(sigma)
        if Z is None:
            Z = self._cache[sigma] = self.solution.matrix(sigma)
        return Z

    def chain(self, step: float, count: int) -> np.ndarray:
        """Z(j step) for j = 0 .. count - 1 (j step <= h), shape (count, N, N), by products
        that only ever contract: e^{j step S1} forward from the start (S1's modes are the
        slow and decaying ones) and e^{(j step - h) S2} backward from the last one needed
        (S2's grow: e^{-step S2} contracts). A forward product of e^{step S2} from
        e^{-h S2} would amplify the rounding of that tiny start by e^{step rho} per step."""
        sol = self.solution
        out = np.empty((count, *self._cache[0.0].shape))
        if self._blocks is None:
            E = sla.expm(step * sol.A)
            Zb = np.eye(sol.A.shape[0])
            for j in range(count):
                out[j] = sol.scale[:, None] * Zb
                Zb = Zb @ E
            return out
        V1, S1, V2, S2 = self._blocks
        F1, G2 = sla.expm(step * S1), sla.expm(-step * S2)
        e2 = [np.empty(0)] * count
        e2[count - 1] = sla.expm(((count - 1) * step - self.h) * S2)
        for j in range(count - 2, -1, -1):
            e2[j] = e2[j + 1] @ G2
        e1 = np.eye(S1.shape[0])
        for j in range(count):
            out[j] = sol.scale[:, None] * np.hstack([V1 @ e1, V2 @ e2[j]])
            e1 = e1 @ F1
        return out

    @property
    def growth(self) -> float:
        """The largest entry of Z over the segment relative to its columns' scale: how much
        the parametrisation amplifies rounding (bounded by the slow modes' e^{3} and the
        Schur vectors' non-normality, whatever the fast modes)."""
        scale = self.solution.scale[:, None]
        return float(max(np.abs(self.matrix(s) / scale).max() for s in (0.0, self.h)))


@dataclass
class DichotomySystem:
    """A section's systems and boundary rows, and the junction system in the c_k.

    Attributes:
        system: The segments' first-order systems (Euler-Lagrange or torque-rate).
        terminal: (R_t, c_t) of the terminal cost's gradient, or None.
        junction: The assembled system (A, b) in the unknowns c (dense storage, banded).
    """

    system: object
    terminal: tuple[np.ndarray, np.ndarray] | None
    junction: tuple[np.ndarray, np.ndarray]


def solve_dichotomy(
    problem: LinearisedProblem,
    dynamics: PartitionedDynamics,
    settings,
    v: np.ndarray,
    tau_start: np.ndarray | None,
) -> tuple[list[SegmentBasis], np.ndarray, DichotomySystem]:
    """The coefficients c_k of every segment (module docstring).

    Args:
        problem: The section's coefficients (leading axis K).
        dynamics: Partitioned dynamics.
        settings: Controller settings (segments, segment length, torque-rate weight).
        v: Measured velocity at the section start, shape (f,).
        tau_start: With a torque-rate penalty: the torque the plan starts from.

    Returns:
        (the segments' :class:`SegmentBasis`, c of shape (K, N), the systems).

    Raises:
        SingularSystemError: The junction system is singular or its solution not finite.
    """
    system = first_order_system(problem, dynamics, settings)
    h = settings.segment_s
    rows = system.boundary_rows()
    nz = system.layout.size
    B = system.augmented()
    K, N = B.shape[0], B.shape[1]
    n = N - nz
    bases = [SegmentBasis(B[k], h) for k in range(K)]
    Z0 = np.array([basis.matrix(0.0) for basis in bases])
    Zh = np.array([basis.matrix(h) for basis in bases])
    phi0, phih = problem.basis.values(0.0), problem.basis.values(h)

    def stack(keys):
        return np.concatenate(
            [np.concatenate([rows.R[key], rows.C[key]], axis=2) for key in keys], axis=1
        )  # (K, r, N): the rows' values are [R, C] w

    W_c, W_g, W_f = (stack(keys) for keys in (system.continuity_keys, system.end_keys,
                                               system.final_keys))  # fmt: skip
    start_values = {"y": np.zeros(system.layout.f), "dy": np.asarray(v, dtype=float)}
    if "tau" in system.start_keys:
        m = dynamics.n_inputs
        start_values["tau"] = np.zeros(m) if tau_start is None else np.asarray(tau_start)
    W_0 = stack(system.start_keys)[0]
    b_0 = np.concatenate([start_values[key] for key in system.start_keys])
    terminal = None
    c_T, P_T = problem.terminal_c, problem.terminal_P
    if c_T is not None and np.any(c_T != 0):  # gradient of |c y(H) + P phi(h)|^2
        terminal = (2.0 * c_T.T @ c_T @ rows.R["y"][K - 1], 2.0 * c_T.T @ P_T @ phih)
    select_phi = np.zeros((n, N))
    select_phi[:, nz:] = np.eye(n)
    total = K * N
    A = np.zeros((total, total))
    b = np.zeros(total)
    row = 0

    def put(value: np.ndarray, k: int, rhs: np.ndarray | float = 0.0) -> slice:
        nonlocal row
        r = value.shape[0]
        A[row : row + r, k * N : (k + 1) * N] = value
        b[row : row + r] = rhs
        row += r
        return slice(row - r, row)

    for k in range(K):
        put(select_phi @ Z0[k], k, phi0)
        if k == 0:
            put(W_0 @ Z0[0], 0, b_0)
        if k + 1 < K:
            rs = put(W_c[k] @ Zh[k], k)
            A[rs, (k + 1) * N : (k + 2) * N] = -W_c[k + 1] @ Z0[k + 1]
            put(W_g[k] @ Zh[k], k)
        else:
            final = W_f[k] @ Zh[k]
            rhs = np.zeros(W_f.shape[1])
            if terminal is not None:  # p0 + R_t z(H) + c_t = 0
                R_t, c_t = terminal
                before = system.final_keys[: system.final_keys.index("p0")]
                offset = sum(rows.R[key].shape[1] for key in before)
                p0 = slice(offset, offset + R_t.shape[0])
                final[p0] += R_t @ Zh[k][:nz]
                rhs[p0] -= c_t
            put(final, k, rhs)
    if row != total:
        raise AssertionError(f"assembled {row} rows for {total} unknowns")  # a bug
    # segment k's rows (after the start rows of segment 0) touch c_k and c_{k+1} only
    n_start = W_0.shape[0]
    kl, ku = min(N + n_start - 1, total - 1), min(2 * N - 1, total - 1)
    c = solve_equilibrated_banded(A, b, kl, ku, problem.t_start, "the dichotomy junction system")
    return bases, c.reshape(K, N), DichotomySystem(system, terminal, (A, b))


class DichotomyPlan(MultiSegmentPlan):
    """A section's plan whose states come from the segments' dichotomies (module
    docstring): the same contract as :class:`MultiSegmentPlan`, every state
    ``w_k(sigma) = Z_k(sigma) c_k``.

    Args:
        bases: The segments' :class:`SegmentBasis`.
        coefficients_c: c_k of every segment, shape (K, N).
        parts: :class:`MultiSegmentPlan`'s arguments (``flow`` unused: pass None).
    """

    def __init__(self, *, bases: list[SegmentBasis], coefficients_c: np.ndarray, **parts):
        self.bases, self.c = bases, coefficients_c
        parts["starts"] = np.array([b.matrix(0.0) @ c for b, c in zip(bases, coefficients_c)])
        super().__init__(**parts)

    def _w(self, k: int, sigma: float) -> np.ndarray:
        return self.bases[k].matrix(sigma) @ self.c[k]

    def ends(self) -> np.ndarray:
        """w_k(h), shape (K, N)."""
        return np.array([self._w(k, self.segment_s) for k in range(self.n_segments)])

    def states_in_segments(self, sigma: float) -> np.ndarray:
        """z_k(sigma) of every segment, shape (K, nz)."""
        return np.array([self._w(k, sigma)[: self.nz] for k in range(self.n_segments)])

    def states(self, s: np.ndarray) -> np.ndarray:
        """z at several section times, shape (M, nz)."""
        s = np.atleast_1d(np.asarray(s, dtype=float))
        return np.array([self._w(*self.locate(x))[: self.nz] for x in s])

    def _stepped(self, step: float, count: int) -> np.ndarray:
        """w(j step) for j = 0 .. count - 1 (segment 0, then beyond), cached per step."""
        count = max(count, 1)
        W = self._step_cache.get(step)
        if W is None or W.shape[0] < count:
            inside = min(count, int(self.segment_s / step + 1e-9) + 1)
            W = np.einsum("jab,b->ja", self.bases[0].chain(step, inside), self.c[0])
            beyond = [self._w(*self.locate(j * step)) for j in range(inside, count)]
            if beyond:
                W = np.vstack([W, beyond])
            self._step_cache[step] = W
        return W

    def stage_points(
        self, first: int, count: int, step: float, q_start: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(q_start + y, y', y'') at s = j step, j = first .. first + count - 1."""
        W = self._stepped(step, first + count)[first : first + count]
        lay = self.layout
        return (np.ascontiguousarray(q_start[None, :] + W[:, lay.y0]),
                np.ascontiguousarray(W[:, lay.y1]), np.ascontiguousarray(W[:, lay.y2]))  # fmt: skip

    def stage_states(self, count: int, step: float) -> np.ndarray:
        """z(j step) for j = 0 .. count - 1."""
        return self._stepped(step, count)[:count, : self.nz]

    def torque_samples(self) -> np.ndarray:
        """The linearised torque at the start, middle and end of every segment [N m],
        shape (K, 3, m) (needs :attr:`torque_model`)."""
        model, lay = self.torque_model, self.layout
        out = []
        for k in range(self.n_segments):
            rows = []
            for sigma in (0.0, 0.5 * self.segment_s, self.segment_s):
                z = self._w(k, sigma)
                generalised = (model.mass[k] @ z[lay.y2] + model.d_dv[k] @ z[lay.y1]
                               + model.d_dq[k] @ z[lay.y0] + model.constant[k])  # fmt: skip
                rows.append(model.torque_map @ generalised)
            out.append(rows)
        return np.array(out)

    @property
    def growth(self) -> float:
        """The largest growth of the segments' parametrisations (~1)."""
        return max(b.growth for b in self.bases)

    def residuals(self) -> dict[str, float]:
        """:meth:`MultiSegmentPlan.residuals`, the junction system's residual taken in the
        unknowns this plan was solved for (the start states' system of the compiled solve
        holds the flows' growth e^{h rho}: no residual scale there)."""
        A, b = self.reference.junction
        c = self.c.ravel()
        scale = np.abs(A).sum(axis=1).max() * np.abs(c).max() + np.abs(b).max()
        system = float(np.abs(A @ c - b).max() / max(scale, 1e-300))
        return {"system": system, **self._equation_residuals()}

    @property
    def solution(self) -> np.ndarray:
        """The segment start states Z, shape (K nz,)."""
        return self.starts[:, : self.nz].ravel()


__all__ = ["DichotomyPlan", "SegmentBasis", "solve_dichotomy"]
