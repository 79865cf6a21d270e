"""What the predictive controllers share: re-planning and the torque they apply.

Every Delta t_a a controller plans a section from the measured state (the receding horizon
of the paper's Sec. 2.6); until the next section the torque is Eq. (5) evaluated on the
section's optimal motion at every RK4 stage of the plant (paper Sec. 3), clipped to the
actuators' limits. The plan is open loop until the next one, so its torque at the stage
times (multiples of half a plant step; of half a sub-step where the plant sub-steps,
:meth:`RecedingHorizonController.set_stage_step`) is tabulated once per application
interval and looked up at the stages; other times are evaluated directly.

The settings are :mod:`~predictive_control.control.settings`'; the section cost they
resolve to on a robot, :mod:`~predictive_control.control.section_cost`'s.

This module is longer than most because re-planning, the applied plan and its torque at
the plant's stages (the table, the direct evaluation, the delay's pending plans) are one
state machine that both predictive controllers share.
"""

from __future__ import annotations

import math
import time
from collections import deque
from dataclasses import dataclass, field

import numpy as np
import pinocchio as pin

from ..checks import positive
from ..compiled import load_kernels
from ..model.dynamics import PartitionedDynamics
from ..model.integration import rk4_predict
from ..solvers.plan import Plan
from ..task.tracking_task import TrackingTask
from .contract import ControllerBase
from .observer import DisturbanceObserver
from .section_cost import resolve_cost
from .settings import RecedingHorizonSettings
from .torque_limits import TorqueLimits

STAGE_TOL = 1e-6
"""A time counts as the plant's stage time j h / 2 when it is this close to it, in
half-steps (the tolerance of the plans' cached propagation); in half sub-steps where the
plant sub-steps."""


class RecedingHorizonController(ControllerBase):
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
            of half a step, or of the stage step the plant gives :meth:`set_stage_step`)
            is evaluated by cached propagation. The observer and the delay's prediction
            step by it.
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
        load_kernels()  # once per process: no solve time holds the loading
        self.dynamics = dynamics.create_data()
        """The controller's model: the given description with a workspace of its own."""
        self.task = task
        self.settings = settings
        self.dt_apply_s = settings.dt_apply_s
        self.plant_step_s = plant_step_s
        self.cost = resolve_cost(settings, dynamics, task, terminal_weight_s)
        """The section cost (resolved for this robot and task)."""
        self.limits = TorqueLimits.of(dynamics.robot, settings.torque_limits)
        """The actuators' torque limits (applied torques are clipped to them)."""
        self.plan: Plan | None = None
        """The latest plan (the next section's linearisation points come from it)."""
        self.disturbance = np.zeros(dynamics.nv)
        """Estimate of the generalised force the model misses [N m] (disturbance
        observer), which the plans include."""
        self._section_t: list[float] = []
        self._solve_t: list[float] = []
        self._t_last = -math.inf
        self._t_start = -math.inf
        self._q_start: np.ndarray | None = None
        self._applied: AppliedPlan | None = None
        self._pending: deque[AppliedPlan] = deque()
        self._q_posture: np.ndarray | None = self.cost.posture_reference
        self._observing = _observer_on(settings)
        self.observer = (
            DisturbanceObserver(
                dynamics, settings.observer_window_s, settings.observer_gain, plant_step_s
            )
            if self._observing
            else None
        )
        """The disturbance observer (None when off)."""
        self._use_stage_step(0.5 * plant_step_s)
        self._limited = self.limits.any
        self._steps_per_s = 1.0 / plant_step_s

    @property
    def section_times(self) -> list[float]:
        """Start times of the sections so far [s] (the measurement times)."""
        return self._section_t

    @property
    def solve_times(self) -> list[float]:
        """Solve time t_opt of each section [s] (with a delay: prediction included)."""
        return self._solve_t

    @property
    def observing(self) -> bool:
        """Whether the disturbance observer runs."""
        return self._observing

    @property
    def stage_step_s(self) -> float:
        """Spacing of the stage times the torque table holds [s] (h / 2 unless the plant
        said otherwise, :meth:`set_stage_step`)."""
        return self._stage_step_s

    def set_stage_step(self, step_s: float) -> None:
        """Tabulate the torque at multiples of ``step_s`` [s] from now on: the spacing of
        the times the plant asks the torque at (h / (2 n) for a plant that takes n RK4
        sub-steps per step h; the simulator passes it on at the start of a run and
        whenever the plant's sub-steps change). The tables of the applied and pending
        plans are dropped when the spacing changes (they are rebuilt on the new grid);
        ``plant_step_s`` stays (the observer and the delay's prediction step by it)."""
        step_s = positive("step_s", step_s, "s")
        if step_s == self._stage_step_s:
            return
        self._use_stage_step(step_s)
        for applied in (self._applied, *self._pending):
            if applied is not None:
                applied.torques.clear()

    def _use_stage_step(self, step_s: float) -> None:
        """The table's grid: stage times s_j = j step_s, and how many fall in one
        application interval, its ends included."""
        self._stage_step_s = step_s
        self._stages_per_s = 1.0 / step_s
        self._stages_per_plan = int(round(self.dt_apply_s / step_s)) + 1

    @property
    def applied(self) -> AppliedPlan | None:
        """The plan :meth:`torque` evaluates now (None before the first)."""
        return self._applied

    def reset(self, t0: float, q: np.ndarray, v: np.ndarray) -> None:
        """Forget the sections of a previous run; the posture term's reference is the
        start configuration unless the settings give one."""
        self._section_t, self._solve_t = [], []
        self._t_last = self._t_start = -math.inf
        self.plan, self._applied = None, None
        self._pending.clear()
        if self.observer is not None:
            self.observer.reset()
        self.disturbance = np.zeros(self.dynamics.nv)
        if self.cost.posture_reference is None:
            self._q_posture = np.array(q, dtype=float)

    def section_terms(self, q: np.ndarray) -> dict[str, np.ndarray]:
        """Per-section data of the cost terms for a section starting at q: the posture
        offset and the disturbance estimate (see ``SectionLinearisation.arrays``)."""
        terms = {}
        offset = self.posture_offset(q)
        if offset is not None:
            terms["posture_offset"] = offset
        if self.disturbance.any():
            terms["disturbance"] = self.disturbance
        return terms

    def posture_offset(self, q: np.ndarray) -> np.ndarray | None:
        """q (-) q_ref of the posture rows at the section start (None without them)."""
        if not self.cost.has_posture or self._q_posture is None:
            return None
        return pin.difference(self.dynamics.model, self._q_posture, q)

    def update(self, t: float, q: np.ndarray, v: np.ndarray, acceleration) -> None:
        """Re-plan when the application interval of the current section has elapsed.

        Without a delay the new plan applies from t. With ``delay_s`` it applies from
        t + delay, and is computed from the state predicted over it (the model under the
        plans applied meanwhile); until then the previous plan goes on. The three parts
        (:meth:`observe`, :meth:`due`, :meth:`replan`) are public for a loop that plans
        in another thread (:mod:`~predictive_control.experiments.own_loop`).
        """
        if self._observing:
            self.observe(t, q, v)
        if not self.due(t):
            return
        self.replan(t, q, v, acceleration())

    def observe(
        self, t: float, q: np.ndarray, v: np.ndarray, tau: np.ndarray | None = None,
        used: np.ndarray | None = None,
    ) -> None:  # fmt: skip
        """Give the disturbance observer the state seen at this plant step and the torque
        applied here (default this controller's, with its applied plan's estimate)."""
        if used is None:  # (the observer keeps neither q nor v: no copies)
            used = self._applied.disturbance if self._applied is not None else self.disturbance
        self.observer.sample(t, q, v, self.torque(t, q, v) if tau is None else tau, used)

    def due(self, t: float) -> bool:
        """Whether a new section is due at time t [s] (every Delta t_a)."""
        return not t < self._t_last + self.dt_apply_s - 1e-9

    def replan(
        self, t: float, q: np.ndarray, v: np.ndarray, a: np.ndarray, estimate: bool = True
    ) -> AppliedPlan:
        """Plan the section measured at time t (state q, v; q'' a under the torque applied
        just before) and apply it (or queue it, with a delay); returns it.

        Args:
            estimate: Update the disturbance estimate from the observer first (False:
                the caller did, e.g. in the thread that feeds the observer).
        """
        wall = time.perf_counter()
        q, v = np.array(q), np.array(v)
        if estimate and self._observing and self._applied is not None:
            self.disturbance = self.observer.update(t, q).copy()
        delay = self.settings.delay_s
        t_plan, q_plan, v_plan, a_plan = (t, q, v, np.array(a)) if delay == 0 else (
            self._predict(t, q, v, delay)
        )  # fmt: skip
        self._plan(t_plan, q_plan, v_plan, a_plan)
        self._solve_t.append(time.perf_counter() - wall)
        self._section_t.append(t)
        self._t_last, self._t_start, self._q_start = t, t_plan, q_plan
        applied = AppliedPlan(self.plan, t_plan, q_plan, self.disturbance.copy(), t)
        if delay == 0:
            self._applied = applied
        else:
            self._pending.append(applied)
        return applied

    def apply(self, applied: AppliedPlan) -> None:
        """Make a plan made elsewhere (another controller of the same robot, task and
        settings: a planning thread's) the one :meth:`torque` evaluates from now on."""
        self._pending.clear()
        self._applied = applied

    def _plan(self, t: float, q: np.ndarray, v: np.ndarray, a: np.ndarray) -> None:
        raise NotImplementedError

    def _plan_at(self, t: float, activate: bool) -> AppliedPlan | None:
        """The plan that applies at time t (``activate``: make it the applied one; times
        only move forward in a run)."""
        applied, pending = self._applied, self._pending
        i = 0
        while i < len(pending) and t >= pending[i].t_start - 1e-9:
            applied = pending[i]
            i += 1
        if activate:
            for _ in range(i):
                pending.popleft()
            self._applied = applied
        return applied

    def planned_motion(self, t: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(q_i, q_i', q_i'') of the applied section's optimal motion at time t [s]."""
        return self._motion(self._plan_at(t, activate=False), t)

    def _motion(self, applied: AppliedPlan, t: float):
        y, dy, ddy = applied.plan.motion(t - applied.t_start, step=self._stage_step_s)
        return pin.integrate(self.dynamics.model, applied.q_start, y), dy, ddy

    def torque(self, t: float, q: np.ndarray, v: np.ndarray) -> np.ndarray:
        """Eq. (5) on the applied section's optimal motion at time t, clipped to the
        actuators' limits [N m]; before the first plan applies, the static torque that
        holds the measured configuration.

        With ``torque_evaluation="linear"``: the linearised torque rows of E (Eq. (26)).

        At the plant's stage times (section times s = j h / 2, or multiples of the stage
        step :meth:`set_stage_step` gave) the torque is looked up in the applied plan's
        table (:meth:`stage_torques`); elsewhere it is evaluated here.
        """
        applied = self._plan_at(t, activate=True) if self._pending else self._applied
        if applied is not None:
            j = (t - applied.t_start) * self._stages_per_s
            jr = round(j)
            if jr >= 0 and abs(j - jr) <= STAGE_TOL:
                table = applied.torques
                return table[jr] if jr < len(table) else self.stage_torques(applied, jr + 1)[jr]
        return self.limits.clip(self._torque(applied, t, q))

    def step_torques(self, t: float, dt_s: float) -> tuple[np.ndarray, ...] | None:
        """The torques :meth:`torque` gives at a plant step's stages t, t + dt_s / 2 and
        t + dt_s, when they do not depend on the state: the applied plan's table at its
        stage times, no other plan due within the step (else None; the plan is open
        loop between re-plans, so the plant may take them before the stages' states);
        None too where the table's stage step is not dt_s / 2 (a sub-stepping plant's)."""
        applied = self._applied
        if applied is None or self._pending or dt_s != 2.0 * self._stage_step_s:
            return None
        j = (t - applied.t_start) * self._stages_per_s
        jr = round(j)
        if jr < 0 or abs(j - jr) > STAGE_TOL:
            return None
        table = applied.torques
        if jr + 2 >= len(table):
            table = self.stage_torques(applied, jr + 3)
        return table[jr], table[jr + 1], table[jr + 2]

    def _torque(self, applied: AppliedPlan | None, t: float, q: np.ndarray) -> np.ndarray:
        """The torque at any time t before clipping, evaluated directly [N m]."""
        if applied is None:
            if not self.dynamics.static_force_varies:
                return np.zeros(self.dynamics.n_inputs)
            return self.dynamics.static_torque(q)
        if self.settings.torque_evaluation == "linear":
            s = t - applied.t_start
            plan = applied.plan
            z = plan.state_near_start(s, self._stage_step_s)
            return plan.error_vector(s, z)[plan.torque_rows] / self.settings.w_tau
        q_i, dq_i, ddq_i = self._motion(applied, t)
        if not applied.disturbance.any():
            return self.dynamics.torque(q_i, dq_i, ddq_i)
        generalised = self.dynamics.inverse_dynamics(q_i, dq_i, ddq_i) - applied.disturbance
        return self.dynamics.torque_map @ generalised

    def stage_torques(self, applied: AppliedPlan, count: int) -> list[np.ndarray]:
        """The applied plan's clipped torque at the plant's stage times s_j = j h / 2
        (j times the stage step, :meth:`set_stage_step`), j = 0 .. count - 1 (and on to
        the end of an application interval), tabulated on the plan [N m], read-only (m,)
        arrays.

        A plan's torque is a function of time only (open loop between re-plans), so it is
        evaluated once per stage time, an application interval at a time, from the plan's
        states at those times (:meth:`_stage_torques`), and looked up at the RK4 stages.
        """
        table = applied.torques
        if count > len(table):
            first = len(table)
            tau = self._stage_torques(applied, first, max(count - first, self._stages_per_plan))
            if self._limited:
                tau = self.limits.clip(tau)
            tau.setflags(write=False)
            table.extend(tau)
        return table

    def _stage_torques(self, applied: AppliedPlan, first: int, count: int) -> np.ndarray:
        """:meth:`_torque` at the stage times s_j = j h / 2, j = first .. first + count - 1,
        from the plan's states there (one pass) [N m], shape (count, m) (h / 2: the stage
        step, :meth:`set_stage_step`)."""
        plan, step = applied.plan, self._stage_step_s
        if self.settings.torque_evaluation == "linear":
            Z = plan.stage_states(first + count, step)[first:]
            s, rows = np.arange(first, first + count) * step, plan.torque_rows
            E = np.array([plan.error_vector(x, z)[rows] for x, z in zip(s, Z)])
            return E / self.settings.w_tau
        lay, model = plan.layout, self.dynamics.model
        # (Subtracting a zero estimate changes no bit: the same numbers as without it.)
        if model.nq == model.nv:
            Q, V, A = plan.stage_points(first, count, step, applied.q_start)
            return self.dynamics.torque_many(Q, V, A, applied.disturbance)
        Z = plan.stage_states(first + count, step)[first:]
        Q = np.array([pin.integrate(model, applied.q_start, y) for y in Z[:, lay.y0]])
        return self.dynamics.torque_many(Q, Z[:, lay.y1], Z[:, lay.y2], applied.disturbance)

    # -- computation delay, disturbance observer ------------------------------------------
    def _predict(self, t: float, q: np.ndarray, v: np.ndarray, delay: float):
        """The state at t + delay by RK4 on the controller's model under the torques of
        the plans that apply meanwhile (steps of at most the plant step)."""
        dyn = self.dynamics

        def accel(s: float, q_: np.ndarray, v_: np.ndarray) -> np.ndarray:
            tau = self.limits.clip(self._torque(self._plan_at(s, activate=False), s, q_))
            return dyn.forward_dynamics(q_, v_, tau, self.disturbance)

        q, v = rk4_predict(dyn.model, t, q, v, delay, accel, self.plant_step_s)
        return t + delay, q, v, accel(t + delay, q, v)


@dataclass(frozen=True, eq=False, slots=True)
class AppliedPlan:
    """A section's plan with what applying it needs.

    Attributes:
        plan: The section's solution.
        t_start: Time from which it applies [s] (its s = 0).
        q_start: Configuration its deviations y are measured from.
        disturbance: The disturbance estimate the plan was made with [N m].
        t_measured: Time of the measurement it was planned from [s] (t_start minus the
            delay).
        torques: The clipped torque at the plant's stage times s_j = j h / 2 so far
            (filled by :meth:`RecedingHorizonController.stage_torques`) [N m].
    """

    plan: object
    t_start: float
    q_start: np.ndarray
    disturbance: np.ndarray
    t_measured: float
    torques: list[np.ndarray] = field(default_factory=list, repr=False)


def _observer_on(settings: RecedingHorizonSettings) -> bool:
    return bool(settings.disturbance_observer)
