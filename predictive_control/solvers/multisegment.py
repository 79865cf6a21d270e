"""The multi-segment section solve: K linearised segments joined at their corners.

:class:`SectionSolver` plans the sections of one controller. Each section: the problem
stage linearises every segment at its point and fills the coefficients of every cost term
(:class:`~predictive_control.problem.linearisation.SectionLinearisation`, one stacked
Pinocchio pass and one compiled call); then a solver turns them into a
:class:`~predictive_control.solvers.multisegment_plan.MultiSegmentPlan`:

* ``"compiled"`` (default): the Euler-Lagrange systems, the segment flows and the junction
  solve in one compiled call (:func:`~predictive_control.solvers.compiled.plan_section`,
  ~0.2 ms a section at K = 16 on the 3DoF arm; with a torque-rate penalty
  :func:`~predictive_control.solvers.compiled.plan_torque_rate_section`);
* ``"banded"`` / ``"dense"``: the numpy reference (:class:`ReferenceSolve`:
  :mod:`~predictive_control.problem.euler_lagrange` or
  :mod:`~predictive_control.problem.torque_rate`, scipy's expm,
  :mod:`~predictive_control.solvers.junction_system` with banded or dense LU); also the
  path of states larger than :data:`COMPILED_MAX_SIZE`.

Both consume the same coefficients, so a cost term is written once (problem stage).
"""

from __future__ import annotations

from dataclasses import replace
from typing import Protocol

import numpy as np
import scipy.linalg as sla

from ..errors import SettingsError, SingularSystemError
from ..model.dynamics import PartitionedDynamics
from ..problem.costs import SectionCost, Weights
from ..problem.euler_lagrange import StateLayout
from ..problem.linearisation import SectionLinearisation, as_problem
from ..problem.torque_rate import RateLayout, state_rows
from ..task.tracking_task import TrackingTask
from . import compiled as kernels
from .compiled_dichotomy import plan_compiled_dichotomy
from .dichotomy import DichotomyPlan, solve_dichotomy
from .multisegment_plan import MultiSegmentPlan, TorqueModel
from .reference import ReferenceSolve, first_order_system


class SegmentSolveSettings(Protocol):
    """What the section solve reads of a controller's settings (the multi-segment
    controller's :class:`~predictive_control.control.multisegment.MultiSegmentSettings`)."""

    w_r: float
    w_tau: float
    segments: int
    segment_s: float
    dt_apply_s: float
    terminal_weight_s: float
    w_torque_rate: float
    basis: object


SOLVERS = ("compiled", "banded", "dense", "dichotomy", "dichotomy-numpy")
"""The section solvers: "dichotomy" is compiled where its kernel covers the section
(:mod:`.compiled_dichotomy`), "dichotomy-numpy" its numpy reference (:mod:`.dichotomy`)."""

COMPILED_MAX_SIZE = 48
"""Largest augmented state size nz + n solved by the compiled kernels; above it the numpy
path (BLAS-backed exponentials and banded LU) is as fast or faster (planar chains with
alternating passive joints: f = 9, size 47: 15.0 vs 15.0 ms; f = 12, size 63: 21.7 vs
16.6 ms per section)."""


def default_cost(dynamics: PartitionedDynamics, settings) -> SectionCost:
    """The paper's two terms and the settings' terminal weight (no regularisation)."""
    weights = Weights(
        settings.w_r, settings.w_tau, terminal_weight_s=getattr(settings, "terminal_weight_s", 0)
    )
    return SectionCost.uniform(weights, dynamics.nv)


class SectionSolver:
    """Plans the sections of one controller: what every section shares (basis, cost
    coefficients, fit times, kernel constants) is prepared once, so that a section costs
    its Pinocchio pass, the reference samples and one compiled call.

    Args:
        dynamics: Partitioned dynamics.
        task: Tracking task.
        settings: Controller settings (``MultiSegmentSettings`` of
            :mod:`predictive_control.control.multisegment`).
        solver: "compiled" (default; "banded" for states larger than
            :data:`COMPILED_MAX_SIZE`), "banded" or "dense" (numpy reference).
        cost: The cost terms; default the paper's two terms and the terminal weight.
        torque_model: Give every plan the linear model of its torque (Eq. (5) linearised
            on each segment), which the torque limits' active set reads.
        mid_states: Give every plan the states in the middle of its segments (and dt_a
            past it), from which the next section's linearisation points and the plan's
            consistency gap come; without them (the paper's method, linearised at the
            measured state) the gap is NaN.
        limit_samples: With ``mid_states``, the states at the segments' quarter points
            too (the joint limits' samples,
            :func:`~predictive_control.control.joint_limits.plan_samples`), from the same
            series as the middle's instead of one more call per plan.
    """

    def __init__(
        self,
        dynamics: PartitionedDynamics,
        task: TrackingTask,
        settings: SegmentSolveSettings,
        solver: str = "compiled",
        cost: SectionCost | None = None,
        torque_model: bool = False,
        mid_states: bool = True,
        limit_samples: bool = False,
    ):
        if solver not in SOLVERS:
            raise SettingsError("solver", solver, f"use one of {SOLVERS}")
        f, m = dynamics.nv, dynamics.n_inputs
        rate = settings.w_torque_rate > 0
        nz = 6 * f + 2 * m if rate else 4 * f + 2 * dynamics.n_constraints
        if solver == "compiled" and nz + settings.basis.size > COMPILED_MAX_SIZE:
            solver = "banded"
        self.dynamics, self.task, self.settings, self.solver = dynamics, task, settings, solver
        self.cost = cost if cost is not None else default_cost(dynamics, settings)
        K, h = settings.segments, settings.segment_s
        self.basis = basis = settings.basis.on(h)
        self.linearisation = SectionLinearisation(dynamics, task, self.cost, basis, K)
        unsupported = [n for n in ("limits",) if n in self.rows]
        if self.linearisation.static_effort:
            unsupported.append("static effort")
        if rate and unsupported:
            raise SettingsError(
                "w_torque_rate",
                settings.w_torque_rate,
                "the torque-rate variant supports the tracking, posture and velocity terms "
                f"only, not {', '.join(unsupported)} (set w_torque_rate = 0 or drop those "
                "terms)",
            )
        # The states dt_a past the middles are the next section's points only where the
        # controller takes them there (linearisation "previous_plan", also the default of
        # settings without the field); elsewhere nobody reads them, so they are not made.
        shifted = getattr(settings, "linearisation", "previous_plan") == "previous_plan"
        sigmas = ()
        if mid_states:
            sigmas = (0.5 * h, 0.5 * h + settings.dt_apply_s) if shifted else (0.5 * h,)
        if mid_states and limit_samples:  # (in the same vector series as the middle's)
            sigmas += (0.25 * h, 0.75 * h)
        self._sigmas = [s for s in sigmas if s <= h]
        self._thetas = np.array(self._sigmas) / h
        self.layout = RateLayout(f, m) if rate else StateLayout(f, dynamics.n_constraints)
        self._segment = (basis.D, h, basis.at_start, basis.at_end)
        self._rate = None  # the torque-rate variant's constants (TorqueRateData but M, tau)
        if rate:  # (writable copies: the argument types of the kernels' warm-up)
            self._rate = (
                np.array(dynamics.robot.H, dtype=float, order="C"),
                state_rows(self.rows),
                float(settings.w_tau),
                float(settings.w_torque_rate),
                np.ascontiguousarray(basis.constant_coefficients, dtype=float),
            )
            self._zero_torque = np.zeros(m)
        self._independent = np.zeros((0, basis.size))  # (segments: their own linearisations)
        self.torque_model = torque_model
        self._torque_map = np.ascontiguousarray(dynamics.torque_map)
        self._options = {"torque_model": torque_model, "mid_states": mid_states,
                         "limit_samples": limit_samples}  # fmt: skip
        self._trusted: SectionSolver | None = None

    def trusted(self) -> SectionSolver:
        """This solver with the trust-region rows in its cost (same options), for the
        sections' trust-region steps (``trust_weight`` in :meth:`solve`'s terms); made on
        first use and kept."""
        if self._trusted is None:
            cost = replace(self.cost, trust_rows=True)
            self._trusted = type(self)(self.dynamics, self.task, self.settings, self.solver,
                                       cost, **self._options)  # fmt: skip
        return self._trusted

    @property
    def rows(self) -> dict[str, slice]:
        """Slices of E of each cost term."""
        return self.linearisation.rows

    def solve(self, t, q, v, points, tau_start=None, **terms) -> MultiSegmentPlan:
        """Plan one section from the measured state with given linearisation points.

        Args:
            t: Section start time [s].
            q: Measured configuration (section start), shape (nq,).
            v: Measured velocity, shape (f,).
            points: Linearisation point (q_k, q'_k, q''_k) of each segment: a list of
                tuples or a tuple of arrays (Q, V, A) of shapes (K, nq), (K, f), (K, f).
            tau_start: With a torque-rate penalty: the torque applied just before the
                section [N m], which the plan starts from (torque continuity); default 0.
            terms: Per-section data of the cost terms (``posture_offset``, ``limit_w``,
                ``limit_target``, ``trust_weight``; see
                :meth:`~predictive_control.problem.linearisation.SectionLinearisation.arrays`).
        """
        section = self.linearisation
        arrays, lin = self.section_arrays(t, q, points, terms)
        v = np.asarray(v, dtype=float)
        if self.solver == "dichotomy" and self._rate is None and self.null_slots(arrays) is None:
            plan = plan_compiled_dichotomy(self, arrays, lin, q, v, t)
            if plan is not None:  # (None: a Schur form LAPACK could not reorder)
                return plan
        if self.solver in ("dichotomy", "dichotomy-numpy"):
            problem = as_problem(arrays, lin, section, t)
            return self._dichotomy_plan(problem, lin, q, v, tau_start)
        if self.solver != "compiled":
            problem = as_problem(arrays, lin, section, t)
            return self._reference_plan(problem, lin, q, v, tau_start)
        D, h, phi0, phih = self._segment
        seg = kernels.SegmentData(D, h, phi0, phih, v, self._thetas, lin.Y, self._independent)
        if self._rate is None:
            out = kernels.plan_section(arrays, seg, self.null_slots(arrays))
        else:
            H, rows, w_tau, w_rate, ones = self._rate
            tau0 = self._zero_torque if tau_start is None else np.asarray(tau_start, dtype=float)
            rate = kernels.TorqueRateData(lin.M, lin.Dv, lin.Dq, H, rows, w_tau, w_rate, tau0, ones)
            out = kernels.plan_torque_rate_section(arrays, rate, seg)
        if out.status == kernels.SINGULAR_KKT and self._rate is not None:
            raise SingularSystemError(
                f"the mass matrix M of segment {out.segment} is singular",
                time_s=t,
                hint="check the robot's inertias",
            )
        kernels.raise_for_status(out.status, out.segment, t, "multi-segment")
        dynamics, settings = self.dynamics, self.settings

        def reference() -> ReferenceSolve:
            problem = as_problem(arrays, lin, section, t)
            return ReferenceSolve(problem, dynamics, settings, v, tau_start)

        return self._plan(
            lin,
            arrays.id_const,
            augmented=out.aug,
            flow=out.flow,
            starts=out.starts,
            q_start=q,
            coefficients=(arrays.alpha_E, arrays.beta_E, arrays.gamma_E, arrays.P_E),
            balance=out.balance,
            reference=reference,
            states_at=dict(zip(self._sigmas, out.states)),
            consistency_gap=out.gap,
            layout=self.layout,
        )

    def section_arrays(self, t, q, points, terms: dict) -> tuple:
        """The section's coefficients and point models (``SectionLinearisation.arrays``;
        a variant may rewrite them: :mod:`.hard_torque`)."""
        return self.linearisation.arrays(t, q, points, **terms)

    def null_slots(self, arrays) -> np.ndarray | None:
        """The constraint slots without a constraint on each segment, (K, p) bool, for the
        compiled build; None: every slot holds its rows (a variant may have empty slots:
        :mod:`.hard_torque`)."""
        return None

    def first_order_matrices(self, t, q, points, **terms) -> np.ndarray:
        """A_k of every segment (Eq. (36), or the torque-rate variant's), shape (K, nz, nz),
        by the numpy modules and without solving: for checks before a run, not per
        section (arguments as :meth:`solve`)."""
        arrays, lin = self.linearisation.arrays(t, q, points, **terms)
        system = first_order_system(as_problem(arrays, lin, self.linearisation, t),
                                    self.dynamics, self.settings)  # fmt: skip
        nz = system.layout.size
        return system.augmented()[:, :nz, :nz]

    def _reference_plan(self, problem, lin, q, v, tau_start) -> MultiSegmentPlan:
        settings = self.settings
        ref = ReferenceSolve(problem, self.dynamics, settings, v, tau_start)
        junction = ref.junction
        Z = (
            junction.solve_dense()
            if self.solver == "dense"
            else junction.solve_banded(problem.t_start)
        )
        K, nz = settings.segments, ref.system.layout.size
        starts = np.hstack([Z.reshape(K, nz), np.repeat(ref.phi0[None, :], K, axis=0)])
        T = ref.transition
        flow = np.concatenate([T[:, :, :nz], T[:, :, nz:] @ ref.phi0[:, None]], axis=2)
        h = settings.segment_s
        mid = np.einsum("kij,kj->ki", ref.half_step, starts)
        states_at = {0.5 * h: mid}
        if settings.dt_apply_s <= 0.5 * h:  # the next section's points: dt_a past the middle
            late = sla.expm(settings.dt_apply_s * ref.augmented)
            states_at[0.5 * h + settings.dt_apply_s] = np.einsum("kij,kj->ki", late, mid)
        gap = float(np.max(np.abs(mid[:, ref.system.layout.y0] - problem.points_y)))
        return self._plan(
            lin, problem.id_const, augmented=ref.augmented, flow=flow, starts=starts, q_start=q,
            coefficients=(problem.alpha_E, problem.beta_E, problem.gamma_E, problem.P_E),
            balance=ref.balance, reference=ref, states_at=states_at, consistency_gap=gap,
            layout=ref.system.layout,
        )  # fmt: skip

    def _dichotomy_plan(self, problem, lin, q, v, tau_start) -> DichotomyPlan:
        """The section by the segments' dichotomies (:mod:`.dichotomy`)."""
        settings = self.settings
        bases, c, solved = solve_dichotomy(problem, self.dynamics, settings, v, tau_start)
        h = settings.segment_s
        plan = self._plan(
            lin, problem.id_const, kind=DichotomyPlan, bases=bases, coefficients_c=c,
            augmented=solved.system.augmented(), flow=None, q_start=q,
            coefficients=(problem.alpha_E, problem.beta_E, problem.gamma_E, problem.P_E),
            balance=bases[0].solution.scale, reference=solved, states_at={},
            consistency_gap=float("nan"), layout=solved.system.layout,
        )  # fmt: skip
        mid = plan.states_in_segments(0.5 * h)
        plan.states_at[0.5 * h] = mid
        if settings.dt_apply_s <= 0.5 * h:  # the next section's points: dt_a past the middle
            plan.states_at[0.5 * h + settings.dt_apply_s] = plan.states_in_segments(
                0.5 * h + settings.dt_apply_s
            )
        plan.consistency_gap = float(np.max(np.abs(mid[:, plan.layout.y0] - problem.points_y)))
        return plan

    def _plan(self, lin, id_const, kind=MultiSegmentPlan, **parts) -> MultiSegmentPlan:
        """The one place a plan is made."""
        model = None
        if self.torque_model:  # (the points' M is symmetric: PointModels)
            model = TorqueModel(self._torque_map, lin.M, lin.Dv, lin.Dq, id_const)
        return kind(
            segment_s=self._segment[1], basis=self.basis,
            torque_rows=self.rows["effort"], torque_model=model, **parts,
        )  # fmt: skip


def solve_multisegment(
    dynamics: PartitionedDynamics,
    task: TrackingTask,
    settings: SegmentSolveSettings,
    t: float,
    q: np.ndarray,
    v: np.ndarray,
    points,
    solver: str = "compiled",
    tau_start: np.ndarray | None = None,
    cost: SectionCost | None = None,
) -> MultiSegmentPlan:
    """Plan one section from the measured state with given linearisation points (one
    :meth:`SectionSolver.solve`; see there for the arguments)."""
    return SectionSolver(dynamics, task, settings, solver, cost).solve(t, q, v, points, tau_start)
