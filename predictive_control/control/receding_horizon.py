"""What the predictive controllers share: settings, the section cost, re-planning, torques.

Every Delta t_a a controller plans a section from the measured state (the receding horizon
of the paper's Sec. 2.6); until the next section the torque is Eq. (5) evaluated on the
section's optimal motion at every RK4 stage of the plant (paper Sec. 3), clipped to the
actuators' limits.

The section cost (:mod:`~predictive_control.problem.costs`) is resolved here from the
settings and the robot: the paper's two terms always; posture and joint-velocity
regularisation where the task leaves joints undetermined (more motors than task outputs:
a redundant arm), the static-equilibrium effort reference where gravity or springs load
the motors.
"""

from __future__ import annotations

import math
import time
from collections.abc import Mapping
from dataclasses import dataclass, field

import numpy as np
import pinocchio as pin

from ..errors import SettingsError
from ..model.dynamics import PartitionedDynamics
from ..problem.basis import TimeBasis
from ..problem.costs import SectionCost, Weights
from ..task.tracking_task import TrackingTask
from .torque_limits import TorqueLimits

TORQUE_EVALUATIONS = ("planned", "linear")

DEFAULT_W_POSTURE = 1.0
"""Posture weight w_q [1/rad] of a redundant arm when the settings leave it open."""
DEFAULT_W_VELOCITY = 0.3
"""Joint-velocity weight w_v [s/rad] of a redundant arm when the settings leave it open."""


@dataclass(frozen=True)
class RecedingHorizonSettings:
    """Settings both predictive controllers share.

    Attributes:
        w_r: Weight of the tracking error [1/m].
        w_tau: Weight of the actuator torques [1/(N m)].
        dt_apply_s: Application (re-planning) interval Delta t_a [s].
        horizon_s: Horizon Delta t_e (H) [s].
        basis: Function system phi.
        torque_evaluation: "planned": Eq. (5) on the planned (q_i, q_i', q_i'');
            "linear": the linearised torque rows of E (Eq. (26)) divided by w_tau.
        w_posture: Posture weight w_q [1/rad] on every joint, towards
            ``posture_reference``; None: :data:`DEFAULT_W_POSTURE` on a redundant arm
            (more motors than task outputs), else 0.
        w_velocity: Joint-velocity weight w_v [s/rad] on every joint; None:
            :data:`DEFAULT_W_VELOCITY` on a redundant arm, else 0.
        posture_reference: q_ref [rad] of the posture term (nq values); None: the
            configuration the run starts from.
        static_effort: Penalise the torque above static equilibrium, tau - tau_s(q),
            instead of tau; None: on when gravity or springs load the motors.
        torque_limits: |tau_j| limits [N m] by joint name, overriding the robot file's
            ``<limit effort>`` (0 or absent there: unlimited).
    """

    w_r: float = 2000.0
    w_tau: float = 1.0
    dt_apply_s: float = 0.005
    horizon_s: float = 0.4
    basis: TimeBasis = field(default_factory=TimeBasis)
    torque_evaluation: str = "planned"
    w_posture: float | None = None
    w_velocity: float | None = None
    posture_reference: tuple[float, ...] | None = None
    static_effort: bool | None = None
    torque_limits: Mapping[str, float] | None = None

    def __post_init__(self) -> None:
        for name in ("w_r", "w_tau", "dt_apply_s", "horizon_s"):
            value = getattr(self, name)
            if not (_is_number(value) and math.isfinite(value) and value > 0):
                raise SettingsError(name, value, "must be a positive finite number")
        if self.horizon_s < self.dt_apply_s:
            raise SettingsError(
                "horizon_s",
                self.horizon_s,
                f"the horizon must not be shorter than the application interval "
                f"dt_apply_s={self.dt_apply_s}",
            )
        if self.torque_evaluation not in TORQUE_EVALUATIONS:
            raise SettingsError(
                "torque_evaluation", self.torque_evaluation, f"use one of {TORQUE_EVALUATIONS}"
            )
        for name in ("w_posture", "w_velocity"):
            value = getattr(self, name)
            valid = value is None or (_is_number(value) and math.isfinite(value) and value >= 0)
            if not valid:
                raise SettingsError(name, value, "must be a finite number >= 0 (or None: auto)")
        if self.static_effort not in (None, True, False):
            raise SettingsError("static_effort", self.static_effort, "True, False or None")
        if self.posture_reference is not None:
            ref = np.asarray(self.posture_reference, dtype=float)
            if ref.ndim != 1 or not np.all(np.isfinite(ref)):
                raise SettingsError(
                    "posture_reference", self.posture_reference, "finite joint values [rad]"
                )
            object.__setattr__(self, "posture_reference", tuple(float(x) for x in ref))
        if self.torque_limits is not None:
            limits = dict(self.torque_limits)
            for joint, value in limits.items():
                if not (_is_number(value) and value > 0 and not math.isnan(value)):
                    raise SettingsError(
                        f"torque_limits[{joint!r}]", value, "a positive limit in N m (inf: none)"
                    )
            object.__setattr__(self, "torque_limits", limits)

    @property
    def weights(self) -> Weights:
        """The paper's W of Eq. (9) (the regularising terms are resolved per robot)."""
        return Weights(self.w_r, self.w_tau)


def _is_number(value) -> bool:
    return isinstance(value, (int, float)) and not isinstance(value, bool)


def is_redundant(dynamics: PartitionedDynamics, task: TrackingTask) -> bool:
    """More independent motors than task outputs: the task leaves joints undetermined."""
    return dynamics.n_inputs > task.dim


def resolve_cost(
    settings: RecedingHorizonSettings,
    dynamics: PartitionedDynamics,
    task: TrackingTask,
    terminal_weight_s: float = 0.0,
) -> SectionCost:
    """The section cost of these settings on this robot and task (module docstring)."""
    redundant = is_redundant(dynamics, task)
    w_q = settings.w_posture
    if w_q is None:
        w_q = DEFAULT_W_POSTURE if redundant else 0.0
    w_v = settings.w_velocity
    if w_v is None:
        w_v = DEFAULT_W_VELOCITY if redundant else 0.0
    static = settings.static_effort
    if static is None:
        static = dynamics.static_force_varies
    if static and settings.torque_evaluation == "linear":
        raise SettingsError(
            "torque_evaluation",
            "linear",
            "the linear torque evaluation reads tau from the effort rows, which hold "
            "tau - tau_s(q) with static_effort; use 'planned' or static_effort=False",
        )
    reference = None
    if settings.posture_reference is not None:
        reference = np.asarray(settings.posture_reference, dtype=float)
        if reference.shape != (dynamics.model.nq,):
            raise SettingsError(
                "posture_reference",
                settings.posture_reference,
                f"needs {dynamics.model.nq} values (one per coordinate)",
            )
    weights = Weights(
        settings.w_r, settings.w_tau, w_q, w_v, bool(static), float(terminal_weight_s)
    )
    return SectionCost.uniform(weights, dynamics.nv, reference)


class RecedingHorizonController:
    """What the predictive controllers share: sections, re-planning, torque evaluation.

    Subclasses implement ``_plan(t, q, v, a)``, which sets :attr:`plan` to an object
    with ``motion(s, step)``, ``state_near_start(s, step)``, ``error_vector(s, z)`` and
    ``torque_rows`` (a :class:`~predictive_control.solvers.closed_form.SectionSolution`
    or a :class:`~predictive_control.solvers.multisegment_plan.MultiSegmentPlan`), and
    have ``settings`` (:class:`RecedingHorizonSettings`).

    Args:
        dynamics: Partitioned dynamics of the robot.
        task: The tracking task.
        settings: The controller's settings.
        plant_step_s: RK4 step of the plant [s]; the torque at the RK4 stages (multiples
            of half a step) is evaluated by cached propagation.
        terminal_weight_s: Terminal cost weight of the section cost [s].
    """

    name = "receding-horizon"

    def __init__(
        self,
        dynamics: PartitionedDynamics,
        task: TrackingTask,
        settings: RecedingHorizonSettings,
        plant_step_s: float = 1e-3,
        terminal_weight_s: float = 0.0,
    ):
        self.dynamics = dynamics
        self.task = task
        self.settings = settings
        self.dt_apply_s = settings.dt_apply_s
        self.plant_step_s = plant_step_s
        self.cost = resolve_cost(settings, dynamics, task, terminal_weight_s)
        """The section cost (resolved for this robot and task)."""
        self.limits = TorqueLimits.of(dynamics.robot, settings.torque_limits)
        """The actuators' torque limits (applied torques are clipped to them)."""
        self.plan = None
        self._section_t: list[float] = []
        self._solve_t: list[float] = []
        self._t_start = -math.inf
        self._q_start: np.ndarray | None = None
        self._q_posture: np.ndarray | None = self.cost.posture_reference

    @property
    def section_times(self) -> list[float]:
        """Start times of the sections so far [s]."""
        return self._section_t

    @property
    def solve_times(self) -> list[float]:
        """Solve time t_opt of each section [s]."""
        return self._solve_t

    def reset(self, t0: float, q: np.ndarray, v: np.ndarray) -> None:
        """Forget the sections of a previous run; the posture term's reference is the
        start configuration unless the settings give one."""
        self._section_t, self._solve_t = [], []
        self._t_start = -math.inf
        self.plan = None
        if self.cost.posture_reference is None:
            self._q_posture = np.array(q, dtype=float)

    def posture_offset(self, q: np.ndarray) -> np.ndarray | None:
        """q (-) q_ref of the posture rows at the section start (None without them)."""
        if not self.cost.has_posture or self._q_posture is None:
            return None
        return pin.difference(self.dynamics.model, self._q_posture, q)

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
        """Eq. (5) on the current section's optimal motion at time t, clipped to the
        actuators' limits [N m].

        With ``torque_evaluation="linear"``: the linearised torque rows of E (Eq. (26)).
        """
        if self.settings.torque_evaluation == "linear":
            s = t - self._t_start
            z = self.plan.state_near_start(s, 0.5 * self.plant_step_s)
            tau = self.plan.error_vector(s, z)[self.plan.torque_rows] / self.settings.w_tau
        else:
            q_i, dq_i, ddq_i = self.planned_motion(t)
            tau = self.dynamics.torque(q_i, dq_i, ddq_i)
        return self.limits.clip(tau)
