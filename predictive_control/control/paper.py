"""The paper's variational predictive controller with a receding horizon (Secs. 2.6-2.9).

At each section start t_s (every Delta t_a) the measured state x_s = (q, q', q'') is the
linearisation point of E and g (Eqs. (20)-(27)); the section's linear optimisation problem
over [t_s, t_s + Delta t_e] is solved, and until the next section the torque is Eq. (5)
evaluated on the section's optimal motion at every RK4 stage of the plant (paper Sec. 3).
Torque limits are applied by clipping (the paper's method has no active set).

The section problem is solved either in the paper's closed form
(:mod:`predictive_control.solvers.closed_form`: Sylvester particular solution, matrix
exponential homogeneous solution, boundary conditions) or, the same problem, by the
compiled multi-segment kernels: the one linearisation on a few sub-intervals of the
horizon, joined by the corner conditions
(:class:`~predictive_control.solvers.one_linearisation.OneLinearisationSolver`; the Van
Loan exponential of the augmented system replaces the Sylvester equation, and the
sub-intervals keep the boundary conditions well conditioned where e^{H A} grows by
e^{20}). Both give one solution; the compiled one costs a fraction of the closed form's
numpy and scipy calls.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..checks import integer, one_of
from ..errors import SettingsError
from ..model.dynamics import PartitionedDynamics
from ..problem.linearisation import SectionLinearisation
from ..solvers.closed_form import SectionSolution, SectionStart, solve_section
from ..solvers.multisegment import COMPILED_MAX_SIZE
from ..solvers.multisegment_plan import MultiSegmentPlan
from ..solvers.one_linearisation import DEFAULT_SUBINTERVALS, OneLinearisationSolver
from ..task.tracking_task import TrackingTask
from .receding_horizon import RecedingHorizonController
from .settings import RecedingHorizonSettings

SECTION_SOLVERS = ("auto", "compiled", "closed-form")


@dataclass(frozen=True)
class PredictiveSettings(RecedingHorizonSettings):
    """Settings of the paper's controller (defaults: paper Table 3 and Eq. (49)); the
    shared ones are those of :class:`RecedingHorizonSettings`.

    Attributes:
        particular: "sylvester" (Eq. (43)) or "integration" (numerical, Sec. 2.9).
        homogeneous: "dichotomy" (stable/unstable mode split) or "direct" (Eq. (41)).
        section_solver: "closed-form" (the paper's Sec. 2.9), "compiled" (the compiled
            solve of the same problem on ``subintervals`` sub-intervals of the horizon)
            or "auto": compiled, unless the options need the closed form
            (``particular="integration"``, ``homogeneous="direct"``,
            ``torque_evaluation="linear"``) or the state is larger than the compiled
            kernels take.
        subintervals: Sub-intervals of the horizon in the compiled solve.
    """

    particular: str = "sylvester"
    homogeneous: str = "dichotomy"
    section_solver: str = "auto"
    subintervals: int = DEFAULT_SUBINTERVALS

    def __post_init__(self) -> None:
        super().__post_init__()
        one_of("particular", self.particular, ("sylvester", "integration"))
        one_of("homogeneous", self.homogeneous, ("dichotomy", "direct"))
        one_of("section_solver", self.section_solver, SECTION_SOLVERS)
        if not 1 <= integer("subintervals", self.subintervals, minimum=1) <= 64:
            raise SettingsError("subintervals", self.subintervals, "an integer in [1, 64]")
        if self.section_solver == "compiled" and self.needs_closed_form:
            raise SettingsError(
                "section_solver",
                "compiled",
                "particular='integration', homogeneous='direct' and "
                "torque_evaluation='linear' need the closed form: use "
                "section_solver='closed-form' (or 'auto')",
            )

    @property
    def needs_closed_form(self) -> bool:
        """Whether an option exists in the closed form only."""
        return (
            self.particular != "sylvester"
            or self.homogeneous != "dichotomy"
            or self.torque_evaluation == "linear"
        )


class VariationalPredictiveController(RecedingHorizonController):
    """The paper's controller (one linearisation per section at the measured state).

    Args:
        dynamics: Partitioned dynamics of the robot.
        task: The tracking task (output frame and reference).
        settings: Weights, horizon, application interval, basis, solution options.
        plant_step_s: RK4 step of the plant [s]; the torque at the RK4 stages (multiples
            of half a step) is then evaluated by cached propagation.
    """

    name = "vpc-paper"
    settings_type = PredictiveSettings

    def __init__(
        self,
        dynamics: PartitionedDynamics,
        task: TrackingTask,
        settings: PredictiveSettings = PredictiveSettings(),
        plant_step_s: float = 1e-3,
    ):
        super().__init__(dynamics, task, settings, plant_step_s)
        self.compiled: OneLinearisationSolver | None = None
        """The compiled solve (None: the closed form)."""
        size = 4 * dynamics.nv + 2 * dynamics.n_constraints + settings.basis.size
        fits = size <= COMPILED_MAX_SIZE
        if settings.section_solver == "compiled" or (
            settings.section_solver == "auto" and not settings.needs_closed_form and fits
        ):
            self.compiled = OneLinearisationSolver(
                self.dynamics, task, self.cost, settings.basis.on(settings.horizon_s),
                settings.subintervals,
            )  # fmt: skip
        else:
            self._linearisation = SectionLinearisation(
                self.dynamics, task, self.cost, settings.basis.on(settings.horizon_s), 1
            )

    def _plan(self, t: float, q: np.ndarray, v: np.ndarray, a: np.ndarray) -> None:
        terms = self.section_terms(q)
        if self.compiled is not None:
            self.plan = self.compiled.solve(t, q, v, a, **terms)
            return
        st = self.settings
        points = (q[None, :], v[None, :], a[None, :])
        problem = self._linearisation.problem(t, q, points, **terms).segment(0)
        self.plan = solve_section(
            problem,
            SectionStart(np.zeros(self.dynamics.nv), v),
            st.horizon_s,
            particular=st.particular,
            homogeneous=st.homogeneous,
            time_s=t,
        )

    @property
    def section(self) -> SectionSolution | MultiSegmentPlan | None:
        """The current section's solution."""
        return self.plan
