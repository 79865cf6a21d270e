"""The paper's variational predictive controller with a receding horizon (Secs. 2.6-2.9).

At each section start t_s (every Delta t_a) the measured state x_s = (q, q', q'') is the
linearisation point of E and g (Eqs. (20)-(27)); the section's linear optimisation problem
over [t_s, t_s + Delta t_e] is solved in closed form
(:mod:`predictive_control.solvers.closed_form`), and until the next section the torque is
Eq. (5) evaluated on the section's optimal motion at every RK4 stage of the plant (paper
Sec. 3). Torque limits are applied by clipping (the closed form has no active set).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..errors import SettingsError
from ..model.dynamics import PartitionedDynamics
from ..problem.linearisation import SectionLinearisation
from ..solvers.closed_form import SectionSolution, SectionStart, solve_section
from ..task.tracking_task import TrackingTask
from .receding_horizon import RecedingHorizonController, RecedingHorizonSettings


@dataclass(frozen=True)
class PredictiveSettings(RecedingHorizonSettings):
    """Settings of the paper's controller (defaults: paper Table 3 and Eq. (49)); the
    shared ones are those of :class:`RecedingHorizonSettings`.

    Attributes:
        particular: "sylvester" (Eq. (43)) or "integration" (numerical, Sec. 2.9).
        homogeneous: "dichotomy" (stable/unstable mode split) or "direct" (Eq. (41)).
    """

    particular: str = "sylvester"
    homogeneous: str = "dichotomy"

    def __post_init__(self) -> None:
        super().__post_init__()
        if self.particular not in ("sylvester", "integration"):
            raise SettingsError("particular", self.particular, "use sylvester or integration")
        if self.homogeneous not in ("dichotomy", "direct"):
            raise SettingsError("homogeneous", self.homogeneous, "use dichotomy or direct")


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
        self._linearisation = SectionLinearisation(
            dynamics, task, self.cost, settings.basis.on(settings.horizon_s), 1
        )

    def _plan(self, t: float, q: np.ndarray, v: np.ndarray, a: np.ndarray) -> None:
        st = self.settings
        points = (q[None, :], v[None, :], a[None, :])
        terms = self.section_terms(q)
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
    def section(self) -> SectionSolution | None:
        """The current section's solution."""
        return self.plan
