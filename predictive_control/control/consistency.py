"""Consistent plans: the steps that bring a multi-segment plan back to its linear models.

A multi-segment plan is the optimum of a section linearised at one point per segment
(:mod:`~predictive_control.control.multisegment`); it holds only where it stays near
those points. Its consistency gap (max over segments and joints of
|y_plan(middle of segment k) - y_k| [rad]) measures how far it left them. When the gap
exceeds the tolerance, the step depends on where the points came from
(``docs/multi-segment-design.md``):

* **Untrusted points** (the measured state on every segment, or a previous plan that did
  not hold at its own points): **Gauss-Newton** steps, linearised again at the new plan's
  own mid-segment states, each kept if it lowers the gap.
* **Trusted points** (the shifted previous plan, which held at its own points): the new
  plan left models that were valid, so the fault is the step, not the points. A
  re-linearisation along it can swing back and forth: on a redundant arm whose null space
  the cost holds only weakly (the planar chains with six motors), the plan linearised at
  plan A's states is a plan B on the other side of the null space, and B's states give
  back A (gaps of 0.192, 0.185, 0.192 rad on the 12-link chain at 0.15 s: a period-2
  oscillation). Instead, **trust-region** (Levenberg-Marquardt) steps solve at the same
  points with the rows ``w_t (y - y_k)`` added to the cost
  (:func:`~predictive_control.problem.costs.add_trust_rows`), w_t growing by
  :data:`TRUST_WEIGHT_GROWTH` per step until the plan stays within the tolerance: the best
  plan the valid models vouch for.

The plan kept is the one with the smallest gap.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

from ..errors import NumericalError

TRUST_WEIGHT_GROWTH = 10.0
"""Factor of the trust-region weight w_t from one step to the next (Levenberg-Marquardt's
usual schedule): three steps from w_t = 1 1/rad span 1 to 100 1/rad, enough on every
planar chain of f = 2..12 links (their trust steps end within the tolerance)."""


@dataclass(frozen=True)
class ConsistentPlan:
    """The plan kept for a section and how it was reached.

    Attributes:
        plan: The plan (smallest consistency gap found).
        points: The linearisation points it was solved at (Q, V, A).
        trust_weight: The trust-region weight it was solved with [1/rad] (0: none).
        gauss_newton_steps: Gauss-Newton steps solved (kept or not).
        trust_steps: Trust-region steps solved.
    """

    plan: object
    points: tuple
    trust_weight: float
    gauss_newton_steps: int
    trust_steps: int


def consistent_plan(
    solve: Callable[[tuple, float], object],
    points_on: Callable[[object], tuple],
    plan,
    points: tuple,
    tolerance_rad: float,
    max_gauss_newton: int,
    max_trust: int,
    trust_weight: float,
    trusted: bool,
) -> ConsistentPlan:
    """The steps of the module docstring after a first plan.

    Args:
        solve: ``solve(points, trust_weight)``: the section's plan at these linearisation
            points, with trust-region rows of this weight (0: without them); may raise
            :class:`~predictive_control.errors.NumericalError`.
        points_on: A plan's own mid-segment states as linearisation points.
        plan: The first plan, solved at ``points`` without trust rows.
        points: Its linearisation points.
        tolerance_rad: Largest acceptable consistency gap [rad].
        max_gauss_newton: At most this many Gauss-Newton steps.
        max_trust: At most this many trust-region steps.
        trust_weight: Weight of the first trust-region step [1/rad].
        trusted: Whether ``points`` come from a consistent plan (then trust-region steps,
            else Gauss-Newton steps).
    """
    gap = plan.consistency_gap
    gauss_newton = trust = 0
    for _ in range(0 if trusted else max_gauss_newton):
        if gap <= tolerance_rad:
            break
        gauss_newton += 1
        new_points = points_on(plan)
        try:
            candidate = solve(new_points, 0.0)
        except NumericalError:
            break
        if not candidate.consistency_gap < gap:
            break
        plan, gap, points = candidate, candidate.consistency_gap, new_points
    kept, weight = 0.0, trust_weight
    for _ in range(max_trust if trusted else 0):
        if gap <= tolerance_rad:
            break
        trust += 1
        try:
            candidate = solve(points, weight)
        except NumericalError:
            break
        if candidate.consistency_gap < gap:
            plan, gap, kept = candidate, candidate.consistency_gap, weight
        weight *= TRUST_WEIGHT_GROWTH
    return ConsistentPlan(plan, points, kept, gauss_newton, trust)
