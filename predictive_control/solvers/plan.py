"""The plan contract: what a section's solution gives the receding-horizon controller.

Every section solver returns a :class:`Plan` (the paper's closed form a
:class:`~predictive_control.solvers.closed_form.SectionSolution`, the compiled solvers a
:class:`~predictive_control.solvers.multisegment_plan.MultiSegmentPlan`): the optimal
motion of the section, evaluable at any local time s in [0, H], that checks itself
against the reference equations. A new section solver is a :class:`SectionSolver` whose
plans meet this contract; ``tests/test_contracts.py`` judges every backend by its plans'
residuals.
"""

from __future__ import annotations

from typing import Any, Protocol, runtime_checkable

import numpy as np


@runtime_checkable
class Plan(Protocol):
    """One section's optimal motion.

    Attributes:
        layout: Index slices of the state z (``y0`` = y, ``y1`` = y', ``y2`` = y'', ...,
            the multipliers; ``tau`` for the torque-rate variant).
        torque_rows: Rows of the cost vector E that hold w_tau * tau (Eq. (26)).
    """

    layout: Any
    torque_rows: slice

    def motion(self, s: float, step: float | None = None) -> tuple[np.ndarray, ...]:
        """(y, y', y'') at local time s [s] (y in the tangent space at the section's
        start); ``step``: a plant half-step the plan may have cached states at."""

    def state_near_start(self, s: float, step: float) -> np.ndarray:
        """The state z at s, from the cached states j * step near the section's start."""

    def stage_states(self, count: int, step: float) -> np.ndarray:
        """z at s = j step, j = 0 .. count - 1, shape (count, nz)."""

    def stage_points(
        self, first: int, count: int, step: float, q_start: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(q_start + y, y', y'') at s = j step, j = first .. first + count - 1."""

    def error_vector(self, s: float, z: np.ndarray) -> np.ndarray:
        """The linearised cost vector E (Eq. (26)) at s for the state z."""

    def residuals(self) -> dict[str, float]:
        """Relative residuals of the plan in the reference system's equations."""


class SectionSolver(Protocol):
    """A multi-segment section solver: from the measured state and the segments'
    linearisation points to a :class:`Plan` (the compiled kernels, the numpy reference,
    a new backend)."""

    def solve(
        self,
        t: float,
        q: np.ndarray,
        v: np.ndarray,
        points: tuple[np.ndarray, np.ndarray, np.ndarray],
        tau_start: np.ndarray | None = None,
        **terms: Any,
    ) -> Plan:
        """Plan the section starting at time t [s] from (q, v) with segment k linearised
        at ``points[.][k]``; ``terms``: the section's cost data (posture, limits, ...)."""


__all__ = ["Plan", "SectionSolver"]
