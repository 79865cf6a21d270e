"""The dichotomy section solve on the compiled kernels: the plan of
:mod:`~predictive_control.solvers.compiled.dichotomy` (one call per section) behind the
numpy path's plan contract (:class:`~predictive_control.solvers.dichotomy.DichotomyPlan`).

:mod:`.dichotomy` stays the reference: the same section problem, each segment split by
the same LAPACK routines on the same balanced matrix, the exponentials of the blocks by
scipy's Pade approximant compiled (its degree 13 only); so the plans agree to rounding
(``tests/test_compiled_dichotomy.py``). Sections the kernel does not cover (the
torque-rate variant, the hard torque bounds' empty slots) or cannot split (a Schur form
LAPACK cannot reorder) go the numpy way.
"""

from __future__ import annotations

from dataclasses import replace

import numpy as np

from ..problem.linearisation import as_problem
from . import compiled as kernels
from .compiled.dichotomy import DichotomySection, dichotomy_section
from .compiled.dichotomy_basis import QUARTERS
from .dichotomy import DichotomyPlan, solve_dichotomy


class CompiledSegmentBasis:
    """Z(sigma) of one segment from the kernel's blocks (the interface of
    :class:`~predictive_control.solvers.dichotomy.SegmentBasis`).

    Args:
        section: The kernel's :class:`DichotomySection`.
        k: The segment.
        h: Segment length [s].
    """

    def __init__(self, section: DichotomySection, k: int, h: float):
        self.scale, self.V, self.S = section.scale[k], section.V[k], section.S[k]
        self.m, self.h = int(section.m[k]), h
        self._quarters = section.quarters[k]
        self._cache: dict[float, np.ndarray] = {}

    @property
    def solution(self) -> CompiledSegmentBasis:
        """This basis (the numpy basis keeps its split there: ``solution.scale``)."""
        return self

    def matrix(self, sigma: float) -> np.ndarray:
        """Z(sigma), shape (N, N) (sigma clipped into [0, h])."""
        sigma = min(max(sigma, 0.0), self.h)
        j = sigma * QUARTERS / self.h
        if abs(j - round(j)) <= 1e-12 * QUARTERS:
            return self._quarters[round(j)]
        Z = self._cache.get(sigma)
        if Z is None:
            Z = self._cache[sigma] = kernels.dichotomy_matrix(self.scale, self.V, self.S,
                                                              self.m, self.h, sigma)  # fmt: skip
        return Z

    def states_chain(self, c: np.ndarray, step: float, count: int) -> np.ndarray:
        """Z(j step) c for j = 0 .. count - 1 (j step <= h), shape (count, N)."""
        return kernels.dichotomy_chain(self.scale, self.V, self.S, self.m, self.h, c, step,
                                       count)  # fmt: skip

    @property
    def growth(self) -> float:
        """The largest entry of Z over the segment relative to its columns' scale (as
        :attr:`~predictive_control.solvers.dichotomy.SegmentBasis.growth`)."""
        scale = self.scale[:, None]
        return float(max(np.abs(self._quarters[j] / scale).max() for j in (0, QUARTERS)))


class CompiledDichotomyPlan(DichotomyPlan):
    """A :class:`DichotomyPlan` of compiled segment bases: the states the kernel gave
    (``states_at``) looked up, the stage states by vector recursions
    (:func:`~predictive_control.solvers.compiled.dichotomy.dichotomy_chain`) instead of a
    chain of matrices."""

    def states_in_segments(self, sigma: float) -> np.ndarray:
        """z_k(sigma) of every segment, shape (K, nz): the kernel's where it gave them (the
        middle, and dt_a past it: the next section's points), else from Z(sigma)."""
        for s, W in self.states_at.items():
            if abs(s - sigma) <= 1e-12 * self.segment_s:
                return W
        return super().states_in_segments(sigma)

    def _stepped(self, step: float, count: int) -> np.ndarray:
        """w(j step) for j = 0 .. count - 1 (segment 0, then beyond), cached per step."""
        count = max(count, 1)
        W = self._step_cache.get(step)
        if W is None or W.shape[0] < count:
            inside = min(count, int(self.segment_s / step + 1e-9) + 1)
            W = self.bases[0].states_chain(self.c[0], step, inside)
            beyond = [self._w(*self.locate(j * step)) for j in range(inside, count)]
            if beyond:
                W = np.vstack([W, beyond])
            self._step_cache[step] = W
        return W


def plan_compiled_dichotomy(solver, arrays, lin, q, v, t) -> CompiledDichotomyPlan | None:
    """The section by the compiled dichotomy (module docstring), or None where a segment's
    Schur form could not be reordered (the caller then takes the numpy path).

    Args:
        solver: The :class:`~predictive_control.solvers.multisegment.SectionSolver`.
        arrays, lin: The section's coefficients and point models.
        q, v: Measured configuration and velocity at the section start.
        t: Section start time [s].

    Raises:
        SingularSystemError: A_ho of a segment, or the junction system, is singular.
    """
    settings = solver.settings
    D, h, phi0, phih = solver._segment
    sigmas = [0.5 * h]
    if settings.dt_apply_s <= 0.5 * h:  # the next section's points: dt_a past the middle
        sigmas.append(0.5 * h + settings.dt_apply_s)
    out = DichotomySection(*dichotomy_section(arrays, D, h, phi0, phih, v, np.array(sigmas)))
    if out.status == kernels.SCHUR_FAILED:
        return None
    kernels.raise_for_status(out.status, out.segment, t, "dichotomy")
    K = out.c.shape[0]
    bases = [CompiledSegmentBasis(out, k, h) for k in range(K)]
    section, dynamics, tau_start = solver.linearisation, solver.dynamics, None

    def reference():
        """The numpy path's systems, with this plan's junction system (its unknowns)."""
        problem = as_problem(arrays, lin, section, t)
        solved = solve_dichotomy(problem, dynamics, settings, v, tau_start)[2]
        return replace(solved, junction=(out.A, out.b))

    plan = solver._plan(
        lin, arrays.id_const, kind=CompiledDichotomyPlan, bases=bases, coefficients_c=out.c,
        augmented=out.aug, flow=None, q_start=q,
        coefficients=(arrays.alpha_E, arrays.beta_E, arrays.gamma_E, arrays.P_E),
        balance=out.scale[0], reference=reference, states_at={}, consistency_gap=float("nan"),
        layout=solver.layout,
    )  # fmt: skip
    for sigma, states in zip(sigmas, out.states):
        plan.states_at[sigma] = states[:, : plan.nz]
    y0 = plan.layout.y0
    plan.consistency_gap = float(np.max(np.abs(out.states[0][:, y0] - lin.Y)))
    return plan


__all__ = ["CompiledDichotomyPlan", "CompiledSegmentBasis", "plan_compiled_dichotomy"]
