"""The multi-segment variational predictive controller (``docs/multi-segment-design.md``).

The paper's method holds one linearisation over the whole horizon. Here the horizon
[0, H] is split into K segments of length h = H / K; segment k has its own linearisation
of E and g (the paper's Eqs. (20)-(27)) at a point x_k taken from the previous section's
predicted motion (the middle of segment k, shifted by Delta t_a), and its own first-order
Euler-Lagrange system z' = A_k z + P_k phi(sigma) (Eqs. (36)-(40)).

Per segment, w = [z; phi] obeys w' = [[A_k, P_k], [0, D]] w, so one matrix exponential
(Van Loan) gives z_k(sigma) = Phi_k(sigma) z_k(0) + Gamma_k(sigma) phi(0) exactly: no
Sylvester equation. The segments are joined by the Weierstrass-Erdmann corner conditions
(q, q', p1 = dL/dq'', p0 = dL/dq' - (dL/dq'')' continuous; g = g' = 0 at every segment end)
in a banded system solved in O(K) by block elimination. The section solve runs in the
compiled kernels of :mod:`predictive_control.solvers.compiled`; the numpy modules
(:mod:`~predictive_control.euler_lagrange`, :mod:`~predictive_control.block_system`) are
its reference (:func:`~predictive_control.solvers.multisegment.solve_multisegment`).

K = 1 with ``linearisation="measured"`` is exactly the paper's method.
"""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import pinocchio as pin

from ..model.dynamics import PartitionedDynamics
from ..problem.plan_offsets import PlanSamples, SampleGrid
from ..solvers.hard_torque import HardTorqueSolver, is_hard, torque_multipliers
from ..solvers.multisegment import SectionSolver
from ..solvers.multisegment_plan import MultiSegmentPlan
from ..task.tracking_task import TrackingTask
from .consistency import consistent_plan
from .joint_limits import JointActiveSet, plan_samples, row_weights
from .multisegment_settings import MAX_SEGMENT_GROWTH, MultiSegmentSettings
from .receding_horizon import RecedingHorizonController
from .torque_limits import ActiveSet, settle

UNUSABLE_PLAN_GAP_RAD = 5.0
"""A plan whose configurations stray this far [rad] from its own linearisation points
cannot give the next section's points; the measured state is used instead."""


class MultiSegmentController(RecedingHorizonController):
    """Receding-horizon controller with K linearisations per section.

    Args:
        dynamics: Partitioned dynamics of the robot.
        task: The tracking task.
        settings: Weights, horizon, segments, application interval, basis.
        plant_step_s: RK4 step of the plant [s] (torque evaluation at its stages).
    """

    name = "vpc-multisegment"

    def __init__(
        self,
        dynamics: PartitionedDynamics,
        task: TrackingTask,
        settings: MultiSegmentSettings = MultiSegmentSettings(),
        plant_step_s: float = 1e-3,
    ):
        super().__init__(dynamics, task, settings, plant_step_s, settings.terminal_weight_s)
        self.solver = SectionSolver(
            self.dynamics, task, settings, settings.segment_solver, cost=self.cost
        )
        self.limited_solver: SectionSolver | None = None
        """The solver with the limit rows (used while a limit is active)."""
        self.active: ActiveSet | None = None
        """The active set of the torque limits (None without limits)."""
        self.joint_active: JointActiveSet | None = None
        """The active set of the joint limits (None without limits, or with a torque-rate
        penalty, whose plans only the run's status checks against them)."""
        rate = settings.w_torque_rate > 0
        torque = self.limits.any and not rate
        joint_limits = dynamics.robot.joint_limits
        joints = joint_limits is not None and joint_limits.any and not rate
        if torque or joints:
            limited = replace(
                self.cost,
                limit_weight=float(settings.limit_weight) if torque else 0.0,
                joint_limit_rows=joints,
            )
            if torque:
                self.solver = SectionSolver(
                    self.dynamics, task, settings, settings.segment_solver, cost=self.cost,
                    torque_model=True, limit_samples=joints,
                )  # fmt: skip
                self.active = ActiveSet(self.limits, settings.segments, settings.limit_weight)
            else:
                self.solver = SectionSolver(
                    self.dynamics, task, settings, settings.segment_solver, cost=self.cost,
                    limit_samples=True,
                )  # fmt: skip
            hard = torque and settings.torque_bounds == "hard"
            self.limited_solver = (HardTorqueSolver if hard else SectionSolver)(
                self.dynamics,
                task,
                settings,
                settings.segment_solver,
                cost=limited,
                torque_model=torque,
                limit_samples=joints,
            )
            if joints:
                mass = self.dynamics.mass_matrix(dynamics.robot.neutral())
                inertia = 1.0 / np.diag(np.linalg.inv(mass))
                weights = row_weights(inertia, settings.w_tau, settings.segment_s)
                self.joint_active = JointActiveSet(joint_limits, settings.segments, weights,
                                                   settings.joint_velocity_rows)  # fmt: skip
        self._grid = None
        """The sample grid of ``affine_terms="plan"`` (None: the points' constants)."""
        if settings.affine_terms == "plan":
            self._grid = SampleGrid(self.solver.basis, settings.segments, self.dt_apply_s)
        self.relinearisations = 0
        """How many Gauss-Newton steps were solved (see consistency_tol_rad)."""
        self.trust_steps = 0
        """How many trust-region steps were solved."""
        self.inconsistent_plans = 0
        """How many sections kept a plan whose gap still exceeds consistency_tol_rad."""
        self.limit_replans = 0
        """How many extra plans the torque limits' active set needed."""
        self._last_gap = 0.0
        model = dynamics.model
        self._euclidean = model.nq == model.nv
        """Whether q and its tangent coincide (q = q_start + y), asked once."""

    def reset(self, t0: float, q: np.ndarray, v: np.ndarray) -> None:
        """Forget the sections of a previous run."""
        super().reset(t0, q, v)
        self.relinearisations = self.trust_steps = self.inconsistent_plans = 0
        self.limit_replans = 0
        self._last_gap = 0.0
        if self.active is not None:
            self.active.sign[:] = 0.0
        if self.joint_active is not None:
            self.joint_active.clear()

    def linearisation_points(
        self, q: np.ndarray, v: np.ndarray, a: np.ndarray
    ) -> list[tuple[np.ndarray, np.ndarray, np.ndarray]]:
        """x_k for each segment of the new section (from the previous plan if any)."""
        st, K = self.settings, self.settings.segments
        prev = self.plan
        if prev is None or st.linearisation == "measured" or self._last_gap > UNUSABLE_PLAN_GAP_RAD:
            # (A previous plan that left its linear models that far means nothing.)
            return tuple(np.repeat(x[None, :], K, axis=0) for x in (q, v, a))
        if st.linearisation == "previous_plan":
            return self._points_on(prev, self.dt_apply_s)
        return self._as_points(prev, 0.5 * (prev.starts[:, : prev.nz] + prev.ends()[:, : prev.nz]))

    def fastest_mode(self, q: np.ndarray, v: np.ndarray) -> float:
        """rho [1/s]: the largest eigenvalue modulus of the segments' Euler-Lagrange
        matrices A_k (Eq. (36)) of a section planned at (q, v), linearised there with
        zero acceleration (the first section of a run that starts at q, v; v only sets the
        linearisation point)."""
        v = np.asarray(v, dtype=float)
        q = np.asarray(q, dtype=float)
        K = self.settings.segments
        points = tuple(np.repeat(x[None, :], K, axis=0) for x in (q, v, np.zeros_like(v)))
        A = self.solver.first_order_matrices(0.0, q, points, **self.section_terms(q))
        return float(max(np.max(np.abs(np.linalg.eigvals(A_k))) for A_k in A))

    def segments_needed(self, q: np.ndarray, v: np.ndarray) -> tuple[int, float]:
        """(K, rho): the fewest segments over the horizon whose h rho stays within
        :data:`MAX_SEGMENT_GROWTH` for the first section at (q, v) (never fewer than the
        settings'), and :meth:`fastest_mode` [1/s]."""
        rho = self.fastest_mode(q, v)
        if self.settings.segment_solver == "dichotomy":  # no growth limit
            return self.settings.segments, rho
        needed = math.ceil(self.settings.horizon_s * rho / MAX_SEGMENT_GROWTH - 1e-9)
        return max(self.settings.segments, needed), rho

    def _plan(self, t: float, q: np.ndarray, v: np.ndarray, a: np.ndarray) -> None:
        points = self.linearisation_points(q, v, a)
        st = self.settings
        tau0 = None
        if st.w_torque_rate > 0 and self.plan is not None:  # the torque applied until now
            tau0 = self._planned_torque(t - self._t_start)
        terms = self.section_terms(q)

        def solve(points, trust_weight=0.0):
            active, joints = self.active, self.joint_active
            torque_on = active is not None and not active.empty
            joints_on = joints is not None and not joints.empty
            solver = self.limited_solver if torque_on or joints_on else self.solver
            limits = joints.terms(q) if joints_on else {}
            if torque_on:
                limits["limit_w"], limits["limit_target"] = active.rows()
            if trust_weight > 0:
                solver, limits["trust_weight"] = solver.trusted(), trust_weight
            if isinstance(points, PlanPoints):  # (affine_terms "plan": the plan's motion)
                limits["plan_samples"] = points.samples
            return solver.solve(t, q, v, points, tau0, **limits, **terms)

        # Points from a previous plan that held at its own points are trusted: a new plan
        # that leaves them gets a trust region, not a re-linearisation along it.
        trusted = (self.plan is not None and st.linearisation != "measured"
                   and self._last_gap <= st.consistency_tol_rad)  # fmt: skip
        kept = consistent_plan(
            solve, lambda plan: self._points_on(plan, 0.0), solve(points), points,
            st.consistency_tol_rad, st.max_relinearisations, st.trust_steps, st.trust_weight,
            trusted,
        )  # fmt: skip
        self.relinearisations += kept.gauss_newton_steps
        self.trust_steps += kept.trust_steps
        plan, points = kept.plan, kept.points
        if self.active is not None or self.joint_active is not None:
            # Limits: re-plan while an active set changes (modules torque_limits, joint_limits).
            box = self.active if st.torque_bounds == "hard" else None
            latest = [plan]  # the plan the sets were last updated from

            def changed(candidate: MultiSegmentPlan) -> bool:
                latest[0] = candidate
                return self._limits_changed(candidate)

            def resolve() -> MultiSegmentPlan:
                if st.limit_relinearisation:  # at the states of the plan before it
                    return solve(self._points_on(latest[0], 0.0))
                return solve(points, kept.trust_weight)

            plan, replans = settle(plan, changed, resolve, st.max_limit_iterations, box)
            self.limit_replans += replans
        gap = plan.consistency_gap
        self.inconsistent_plans += bool(gap > st.consistency_tol_rad)
        self.plan = plan
        self._last_gap = gap

    def _limits_changed(self, plan: MultiSegmentPlan) -> bool:
        """Update the active sets from a plan; True when either changed."""
        changed = False
        if self.active is not None:
            p = self.dynamics.n_constraints
            multipliers = torque_multipliers(plan, p) if is_hard(plan, p) else None
            changed = self.active.update(plan.torque_samples(), multipliers)
        joints = self.joint_active
        if joints is not None and (not joints.empty or joints.plan_leaves(plan)):
            changed |= joints.update(*plan_samples(plan, joints.limits))
        return changed

    def _planned_torque(self, s: float, plan: MultiSegmentPlan | None = None) -> np.ndarray:
        """tau of a plan (default the latest) at section time s (torque-rate variant: a
        state of the plan)."""
        plan = self.plan if plan is None else plan
        z = plan.state_near_start(s, self._stage_step_s)
        return z[plan.layout.tau]

    def _torque(self, applied, t: float, q: np.ndarray) -> np.ndarray:
        """Eq. (5) on the applied plan at time t [N m]; with a torque-rate penalty the
        plan's own torque variable (continuous across sections)."""
        if self.settings.w_torque_rate > 0 and applied is not None:
            return self._planned_torque(t - applied.t_start, applied.plan)
        return super()._torque(applied, t, q)

    def _stage_torques(self, applied, first: int, count: int) -> np.ndarray:
        """:meth:`_torque` at the plant's stage times j h / 2 (j times the stage step),
        j = first .. first + count - 1 [N m], shape (count, m)."""
        if self.settings.w_torque_rate > 0:
            plan = applied.plan
            Z = plan.stage_states(first + count, self._stage_step_s)[first:]
            return Z[:, plan.layout.tau].copy()
        return super()._stage_torques(applied, first, count)

    def _points_on(self, plan: MultiSegmentPlan, shift_s: float):
        """Mid-segment states of ``plan`` shifted by ``shift_s`` as linearisation points
        (with ``affine_terms="plan"`` a :class:`PlanPoints` carrying the plan's motion on
        the sample grid)."""
        K, h = plan.n_segments, plan.segment_s
        sigma = shift_s + 0.5 * h
        Z = (
            plan.states_in_segments(sigma)
            if sigma <= h
            else plan.states(np.minimum(shift_s + (np.arange(K) + 0.5) * h, plan.horizon_s))
        )
        points = self._as_points(plan, Z)
        if self._grid is None:
            return points
        grid = self._grid
        first = grid.first_index(shift_s)
        W = plan.stage_states(first + grid.count, grid.step_s)[first:]
        Q, V, A = self._as_points(plan, W)
        beyond = first  # (the samples past the plan's horizon: the last `first`)
        return PlanPoints(points, PlanSamples(Q, V, A, grid, beyond))

    def _as_points(self, plan: MultiSegmentPlan, Z: np.ndarray):
        """States z of ``plan`` as linearisation points (Q, V, A), one row per segment."""
        lay = plan.layout
        if self._euclidean:
            Q = plan.q_start[None, :] + Z[:, lay.y0]
        else:
            model = self.dynamics.model
            Q = np.array([pin.integrate(model, plan.q_start, z[lay.y0]) for z in Z])
        return Q, Z[:, lay.y1], Z[:, lay.y2]


class PlanPoints(tuple):
    """Linearisation points (Q, V, A) and the motion they were taken from
    (``samples``, :class:`~predictive_control.problem.plan_offsets.PlanSamples`), for
    ``affine_terms="plan"``: wherever points go, the motion goes with them."""

    def __new__(cls, points: tuple, samples: PlanSamples):
        obj = super().__new__(cls, points)
        obj.samples = samples
        return obj
