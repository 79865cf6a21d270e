"""The paper's variational predictive controller with a receding horizon (Secs. 2.6-2.9).

At each section start t_s (every Delta t_a) the measured state x_s = (q, q', q'') is the
linearisation point of E and g (Eqs. (20)-(27)); the section's linear optimisation problem
over [t_s, t_s + Delta t_e] is solved in closed form (:mod:`predictive_control.section`),
and until the next section the torque is Eq. (5) evaluated on the section's optimal motion
at every RK4 stage of the plant (paper Sec. 3).
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field

import numpy as np
import pinocchio as pin

from ..errors import SettingsError
from ..model.dynamics import PartitionedDynamics
from ..problem.basis import TimeBasis
from ..problem.costs import Weights
from ..problem.linearisation import linearise
from ..solvers.closed_form import SectionSolution, SectionStart, solve_section
from ..task.tracking_task import TrackingTask

TORQUE_EVALUATIONS = ("planned", "linear")


def check_receding_horizon(settings) -> None:
    """Validate what both predictive controllers' settings share.

    Raises:
        SettingsError: Non-positive weights or times, a horizon shorter than the
            application interval, or an unknown torque evaluation.
    """
    for name in ("w_r", "w_tau", "dt_apply_s", "horizon_s"):
        value = getattr(settings, name)
        if not (isinstance(value, (int, float)) and math.isfinite(value) and value > 0):
            raise SettingsError(name, value, "must be a positive finite number")
    if settings.horizon_s < settings.dt_apply_s:
        raise SettingsError(
            "horizon_s",
            settings.horizon_s,
            f"the horizon must not be shorter than the application interval "
            f"dt_apply_s={settings.dt_apply_s}",
        )
    if settings.torque_evaluation not in TORQUE_EVALUATIONS:
        raise SettingsError(
            "torque_evaluation", settings.torque_evaluation, f"use one of {TORQUE_EVALUATIONS}"
        )


@dataclass(frozen=True)
class PredictiveSettings:
    """Settings of the paper's controller (defaults: paper Table 3 and Eq. (49)).

    Attributes:
        w_r: Weight of the tracking error [1/m].
        w_tau: Weight of the actuator torques [1/(N m)].
        dt_apply_s: Application interval Delta t_a [s].
        horizon_s: Optimisation horizon Delta t_e [s].
        basis: Function system phi.
        particular: "sylvester" (Eq. (43)) or "integration" (numerical, Sec. 2.9).
        homogeneous: "dichotomy" (stable/unstable mode split) or "direct" (Eq. (41)).
        torque_evaluation: "planned": Eq. (5) on the planned (q_i, q_i', q_i'');
            "linear": the linearised torque rows of E (Eq. (26)) divided by w_tau.
    """

    w_r: float = 2000.0
    w_tau: float = 1.0
    dt_apply_s: float = 0.005
    horizon_s: float = 0.4
    basis: TimeBasis = field(default_factory=TimeBasis)
    particular: str = "sylvester"
    homogeneous: str = "dichotomy"
    torque_evaluation: str = "planned"

    def __post_init__(self) -> None:
        check_receding_horizon(self)
        if self.particular not in ("sylvester", "integration"):
            raise SettingsError("particular", self.particular, "use sylvester or integration")
        if self.homogeneous not in ("dichotomy", "direct"):
            raise SettingsError("homogeneous", self.homogeneous, "use dichotomy or direct")

    @property
    def weights(self) -> Weights:
        """W of Eq. (9)."""
        return Weights(self.w_r, self.w_tau)


class RecedingHorizonController:
    """What the predictive controllers share: sections, re-planning, torque evaluation.

    Subclasses implement ``_plan(t, q, v, a)``, which sets :attr:`plan` to an object
    with ``motion(s, step)``, ``state_near_start(s, step)``, ``error_vector(s, z)`` and
    ``torque_rows`` (a :class:`~predictive_control.section.SectionSolution` or a
    :class:`~predictive_control.multisegment.MultiSegmentPlan`), and have ``settings``
    with ``w_tau`` and ``torque_evaluation``.

    Args:
        dynamics: Partitioned dynamics of the robot.
        task: The tracking task.
        dt_apply_s: Application interval Delta t_a [s].
        plant_step_s: RK4 step of the plant [s]; the torque at the RK4 stages (multiples
            of half a step) is evaluated by cached propagation.
    """

    name = "receding-horizon"

    def __init__(
        self,
        dynamics: PartitionedDynamics,
        task: TrackingTask,
        dt_apply_s: float,
        plant_step_s: float = 1e-3,
    ):
        self.dynamics = dynamics
        self.task = task
        self.dt_apply_s = dt_apply_s
        self.plant_step_s = plant_step_s
        self.plan = None
        self._section_t: list[float] = []
        self._solve_t: list[float] = []
        self._t_start = -math.inf
        self._q_start: np.ndarray | None = None

    @property
    def section_times(self) -> list[float]:
        """Start times of the sections so far [s]."""
        return self._section_t

    @property
    def solve_times(self) -> list[float]:
        """Solve time t_opt of each section [s]."""
        return self._solve_t

    def reset(self, t0: float, q: np.ndarray, v: np.ndarray) -> None:
        """Forget the sections of a previous run."""
        self._section_t, self._solve_t = [], []
        self._t_start = -math.inf
        self.plan = None

    def update(self, t: float, q: np.ndarray, v: np.ndarray, acceleration) -> None:
        """Re-plan when the application interval of the current section has elapsed."""
        if t < self._t_start + self.dt_apply_s - 1e-9:
            return
        a = acceleration()
        wall = time.perf_counter()
        self._plan(t, np.array(q), np.array(v), np.array(a))
        self._solve_t.append(time.perf_counter() - wall)
        self._section_t.append(t)
        self._t_start = t
        self._q_start = np.array(q)

    def _plan(self, t: float, q: np.ndarray, v: np.ndarray, a: np.ndarray) -> None:
        raise NotImplementedError

    def planned_motion(self, t: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(q_i, q_i', q_i'') of the current section's optimal motion at time t [s]."""
        y, dy, ddy = self.plan.motion(t - self._t_start, step=0.5 * self.plant_step_s)
        return pin.integrate(self.dynamics.model, self._q_start, y), dy, ddy

    def torque(self, t: float, q: np.ndarray, v: np.ndarray) -> np.ndarray:
        """Eq. (5) on the current section's optimal motion at time t [N m].

        With ``torque_evaluation="linear"``: the linearised torque rows of E (Eq. (26)).
        """
        if self.settings.torque_evaluation == "linear":
            s = t - self._t_start
            z = self.plan.state_near_start(s, 0.5 * self.plant_step_s)
            return self.plan.error_vector(s, z)[self.plan.torque_rows] / self.settings.w_tau
        q_i, dq_i, ddq_i = self.planned_motion(t)
        return self.dynamics.torque(q_i, dq_i, ddq_i)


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

    def __init__(
        self,
        dynamics: PartitionedDynamics,
        task: TrackingTask,
        settings: PredictiveSettings = PredictiveSettings(),
        plant_step_s: float = 1e-3,
    ):
        super().__init__(dynamics, task, settings.dt_apply_s, plant_step_s)
        self.settings = settings
        self._basis = settings.basis.on(settings.horizon_s)

    def _plan(self, t: float, q: np.ndarray, v: np.ndarray, a: np.ndarray) -> None:
        st = self.settings
        problem = linearise(self.dynamics, self.task, st.weights, q, (q, v, a), t, self._basis)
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
