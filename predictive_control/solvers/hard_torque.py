"""Hard torque bounds: a saturated motor's torque as a constraint row of its segment.

The penalty rows of :mod:`~predictive_control.control.torque_limits` pull a segment's
torque towards the box's edge; the penalised optimum lies a little beyond it, by the pull
of the tracking term over the row's weight. Here a motor j that is active on segment k
is held on the edge exactly instead: its torque, affine in the segment's state through
the linearised inverse dynamics (Eq. (5)),

    tau_j = e_j^T T_m (M_k y'' + D_v,k y' + D_q,k y + c_k) = +-tau_max,j,

becomes one more row of the segment's constraints g = 0 (Eq. (27)), beside the passive
joints' rows, with its own multiplier mu. Every segment has m such slots after its p
passive rows (z then has 4f + 2(p + m) entries); a slot whose motor is not active on
that segment has all-zero rows, which the Euler-Lagrange systems read as no constraint
(mu'' = 0 and mu = mu' = 0 at the segment's end, so mu = 0:
:class:`~predictive_control.problem.euler_lagrange.EulerLagrangeSystem` finds them; its
compiled twin is told them, :meth:`HardTorqueSolver.null_slots`, so that the plain
compiled build stays the code it was). The rows come from the section's limit rows
(:mod:`~predictive_control.problem.costs`) at unit weight, moved from E to g; no penalty
rows remain.

The multiplier of an active slot says whether the bound still holds the motor back: an
upper bound with mu_j < 0 (a lower one with mu_j > 0) pushes the torque outward, so the
active set drops it (:meth:`~predictive_control.control.torque_limits.ActiveSet.update`).
"""

from __future__ import annotations

import numpy as np

from ..problem.euler_lagrange import StateLayout, null_slots
from .multisegment import COMPILED_MAX_SIZE, SectionSolver


class HardTorqueSolver(SectionSolver):
    """A :class:`~.multisegment.SectionSolver` whose active torque limits are constraint
    rows (module docstring); its cost must have the limit rows (``limit_weight`` > 0),
    and its terms ``limit_w`` (> 0: active) and ``limit_target`` (the edge, +-tau_max)
    choose the active (segment, motor) pairs. Arguments as the base class."""

    def __init__(self, dynamics, task, settings, solver="compiled", cost=None, **options):
        super().__init__(dynamics, task, settings, solver, cost, **options)
        if "limits" not in self.rows:
            raise ValueError("HardTorqueSolver needs a cost with the limit rows")
        self.passive_rows = dynamics.n_constraints
        """p: the passive joints' constraint rows, before the motors' slots."""
        self.layout = StateLayout(dynamics.nv, self.passive_rows + dynamics.n_inputs)
        if self.solver == "compiled" and self.layout.size + self.basis.size > COMPILED_MAX_SIZE:
            self.solver = "banded"

    def section_arrays(self, t, q, points, terms: dict) -> tuple:
        """The base class's arrays with the limit rows of the active pairs moved into the
        constraint slots and every limit row removed from E."""
        terms = dict(terms)
        shape = (self.settings.segments, self.dynamics.n_inputs)
        # (no torque limit active: the solver plans for the joint limits' rows alone)
        active = np.asarray(terms.pop("limit_w", np.zeros(shape)) > 0, dtype=float)
        target = terms.pop("limit_target", np.zeros(shape))
        arrays, lin = self.linearisation.arrays(
            t, q, points, limit_w=np.ones_like(active), limit_target=target, **terms
        )
        rows = self.rows["limits"]
        on = active[:, :, None]

        def slots(g, E, scale):
            """The passive rows g, then E's limit rows times the activity."""
            return np.ascontiguousarray(np.concatenate([g, E[:, rows] * scale], axis=1))

        out = {
            "alpha_g": slots(arrays.alpha_g, arrays.alpha_E, on),
            "beta_g": slots(arrays.beta_g, arrays.beta_E, on),
            "gamma_g": slots(arrays.gamma_g, arrays.gamma_E, on),
            "P_g": slots(arrays.P_g, arrays.P_E, on),
            "g_const": slots(arrays.g_const, arrays.E_const, active),
        }
        for name in ("alpha_E", "beta_E", "gamma_E", "P_E", "E_const"):
            E = getattr(arrays, name).copy()
            E[:, rows] = 0.0
            out[name] = E
        return arrays._replace(**out), lin

    def null_slots(self, arrays) -> np.ndarray:
        """The slots whose rows are all zero: the passive rows never, a motor's slot where
        its bound is not active (:func:`~predictive_control.problem.euler_lagrange.
        null_slots`)."""
        return null_slots(arrays.alpha_g, arrays.beta_g, arrays.gamma_g, arrays.P_g)


def torque_multipliers(plan, passive_rows: int) -> np.ndarray:
    """mu of the motors' slots of a :class:`HardTorqueSolver` plan in the middle of every
    segment, shape (K, m) (0 where a slot is not active)."""
    lay = plan.layout
    mids = plan.states_in_segments(0.5 * plan.segment_s)
    return mids[:, lay.mu.start + passive_rows : lay.mu.stop]


def is_hard(plan, passive_rows: int) -> bool:
    """Whether a plan has the motors' constraint slots (a :class:`HardTorqueSolver`'s)."""
    return plan.layout.p > passive_rows


__all__ = ["HardTorqueSolver", "is_hard", "torque_multipliers"]
