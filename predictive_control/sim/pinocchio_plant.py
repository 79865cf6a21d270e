"""The paper's plant: classical RK4 over Pinocchio's forward dynamics, in sub-steps on a
stiff arm.

:class:`PinocchioPlant` integrates Eq. (1) (ABA with the passive torque) by the classical
fourth-order Runge-Kutta method with a fixed step (paper Sec. 3), the controller's torque
recomputed at each of the four stages; it is the default plant and the reference of the
benchmark figures. Where the arm has a mode too fast for the step (stiff springs, dampers
on light links), each step is n RK4 sub-steps, the torque recomputed at each sub-step's
stages (:mod:`~predictive_control.sim.substeps`). The arithmetic of a step is compiled in
:mod:`~predictive_control.sim.step_kernels`.
"""

from __future__ import annotations

import math
from collections.abc import Callable

import numpy as np
import pinocchio as pin

from ..checks import integer
from ..model.dynamics import PartitionedDynamics
from . import step_kernels
from .plant_contract import PlantBase, StageTorque
from .substeps import ModeWatch, SubSteps, substeps_for

_stage_state, _rk4_update = step_kernels.stage_state, step_kernels.rk4_update
_stage_force, _aba = step_kernels.stage_force, pin.aba
_rk4_update_finite = step_kernels.rk4_update_finite
_open_loop_start, _open_loop_stage = step_kernels.open_loop_start, step_kernels.open_loop_stage
_open_loop_update = step_kernels.open_loop_update


class PinocchioPlant(PlantBase):
    """Fixed-step classical RK4 over Pinocchio's forward dynamics (paper Sec. 3), in n
    sub-steps per step where the arm's fastest mode needs them.

    The number of sub-steps n is the least with (h / n) |lambda_max| <=
    :data:`~predictive_control.sim.substeps.MAX_SUBSTEP_RATE` for the arm's fastest
    mode, found at the neutral configuration when the plant is built, at the run's first
    step and every :data:`~predictive_control.sim.substeps.RECHECK_INTERVAL_S` after
    (never lowered). With n = 1 a step is the one RK4 step of the paper's plant, bit for
    bit; with n > 1 each sub-step is an RK4 step of h / n whose four stages ask the
    stage torque at their own times and states (the open-loop fast path is then off: a
    step's three known torques do not cover its sub-stages).

    Args:
        dynamics: The plant robot's dynamics (ABA with the passive torque).
        dt_s: RK4 step h [s].
        substeps: A fixed n instead of the rule (1: never sub-step).
    """

    engine = "pinocchio"

    def __init__(self, dynamics: PartitionedDynamics, dt_s: float, substeps: int | None = None):
        self.dynamics = dynamics
        self.dt_s = dt_s
        robot = dynamics.robot
        self._fixed = substeps is not None
        self._watch = ModeWatch(
            robot, robot.neutral(), np.zeros(robot.nv), np.zeros(robot.n_actuators)
        )
        self._count = (
            integer("substeps", substeps, minimum=1)
            if self._fixed
            else substeps_for(self._watch.rate_per_s, dt_s)
        )
        self._model = dynamics.model
        self._euclidean = self._model.nq == self._model.nv
        self._step: tuple | None = None
        self._on_stage_step: Callable[[float], None] | None = None
        self._known: tuple | None = None
        n = self._model.nv
        self._scratch = np.empty((7, n))
        """The later stages' states and force when their torques are known in advance
        (:meth:`start_open_loop`; no controller sees those states)."""
        self._work = np.empty((step_kernels.OPEN_LOOP_ROWS, n))
        """The work array of :meth:`step_open_loop` (``step_kernels.open_loop_stage``)."""
        rows = tuple(self._work)
        self._open_loop = (
            self._model, dynamics.data, dynamics.force_terms, self._work, dt_s, 0.5 * dt_s,
            rows[2], rows[3], rows[4], rows[5], rows[6], rows[7], rows[8],
        )  # fmt: skip
        """What :meth:`step_open_loop` reads, in one tuple (the rows: views of the work
        array, the stages' states and their force)."""

    @property
    def supports_open_loop(self) -> bool:
        """Whether a step's three known stage torques cover it (one sub-step)."""
        return self._count == 1

    def integration(self) -> SubSteps:
        """The integrator, the sub-steps and the fastest mode seen so far."""
        watch = self._watch
        return SubSteps("rk4", self._count, self.dt_s, watch.rate_per_s,
                        watch.position_rate_per_s, fixed=self._fixed)  # fmt: skip

    def watch_stage_step(self, callback: Callable[[float], None]) -> None:
        """Call ``callback(h / (2 n))`` now and whenever the sub-steps n change (the
        spacing of the stage times: the sub-steps' starts, middles and ends)."""
        self._on_stage_step = callback
        callback(0.5 * self.dt_s / self._count)

    def _check_mode(self, t: float, q: np.ndarray, v: np.ndarray, tau: np.ndarray) -> None:
        """The fastest mode at a step start when a check is due; more sub-steps if needed
        (told to the stage-step watcher before the step's later stages)."""
        if self._watch.due(t):
            self._watch.check(t, q, v, tau, self.dt_s / self._count)
            if not self._fixed:
                needed = substeps_for(self._watch.rate_per_s, self.dt_s)
                if needed > self._count:
                    self._count = needed
                    if self._on_stage_step is not None:
                        self._on_stage_step(0.5 * self.dt_s / needed)

    def start(
        self, t: float, q: np.ndarray, v: np.ndarray, torque: StageTorque
    ) -> tuple[np.ndarray, np.ndarray]:
        """First RK4 stage k1 at (t, q, v)."""
        tau = torque(t, q, v)
        a = self.dynamics.forward_dynamics(q, v, tau)
        self._step = (t, q, v, a, torque)
        self._known = None
        self._check_mode(t, q, v, tau)
        return a, tau

    def start_open_loop(
        self, t: float, q: np.ndarray, v: np.ndarray, torque: StageTorque, known: tuple
    ) -> tuple[np.ndarray, np.ndarray]:
        """:meth:`start` for a step whose stage torques do not depend on the state (an
        open-loop plan between re-plans): ``known`` = (tau(t), tau(t + h/2), tau(t + h)).
        The step is the same as with ``torque`` at every stage (its numbers bit for bit);
        ``torque`` is called only where a known torque is not finite (the caller's check),
        the configuration is not Euclidean or the step takes sub-steps (:meth:`start`)."""
        if not self._euclidean:
            return self.start(t, q, v, torque)
        tau = known[0]
        if not math.isfinite(sum(tau.tolist())):
            return self.start(t, q, v, torque)
        self._check_mode(t, q, v, tau)
        if self._count > 1:
            return self.start(t, q, v, torque)
        a = self.dynamics.forward_dynamics(q, v, tau)
        self._step = (t, q, v, a, torque)
        self._known = known
        return a, tau

    def step_open_loop(
        self, t: float, q: np.ndarray, v: np.ndarray, torque: StageTorque, known: tuple
    ) -> tuple | None:
        """:meth:`start_open_loop` and :meth:`advance` in one call, for a step whose
        three stage torques ``known`` are all finite (the same numbers bit for bit).

        Returns:
            (q'' (f,), tau (m,), q+, v+, whether q+ and v+ are finite); (q'', tau, None,
            None, False) when a later stage's known torque is not finite (the step is then
            begun as :meth:`start_open_loop` begins it: :meth:`advance` finishes it, calling
            ``torque`` there, after the caller has looked at the step start); None, with
            nothing begun, where the step needs :meth:`start_open_loop` (the first torque
            not finite, q not Euclidean, or sub-steps).
        """
        tau = known[0]
        if not self._euclidean:
            return None
        if self._watch.due(t):
            self._check_mode(t, q, v, tau)
        if self._count > 1:
            return None
        model, data, terms, W, h, half, q2, v2, q3, v3, q4, v4, force = self._open_loop
        # The first stage's force with (q, v) kept in the work array (False: tau is not
        # finite), ABA; then each later stage's state and force in one call, ABA.
        if not _open_loop_start(q, v, tau, terms, W):
            return None
        a1 = _aba(model, data, q, v, force)
        _, tau_half, tau_end = known
        if (
            _open_loop_stage(W, 1, a1, tau_half, half, terms)
            and (a2 := _aba(model, data, q2, v2, force)) is not None
            and _open_loop_stage(W, 2, a2, tau_half, half, terms)
            and (a3 := _aba(model, data, q3, v3, force)) is not None
            and _open_loop_stage(W, 3, a3, tau_end, h, terms)
        ):
            a4 = _aba(model, data, q4, v4, force)
            n = q.shape[0]
            q_new, v_new = np.empty(n), np.empty(n)
            return a1, tau, q_new, v_new, _open_loop_update(W, a4, h, q_new, v_new)
        self._step = (t, q, v, a1, torque)
        self._known = known
        return a1, tau, None, None, False

    def advance(self) -> tuple[np.ndarray, np.ndarray]:
        """Stages k2-k4 and the RK4 update (of every sub-step)."""
        if not self._euclidean:
            return self._advance_manifold()
        if self._known is not None:
            return self._advance_known()
        if self._count > 1:
            return self._advance_substeps()
        t, q, v, a1, torque = self._step
        h, fd, stage, empty = self.dt_s, self.dynamics.forward_dynamics, _stage_state, np.empty
        n, half = q.shape[0], 0.5 * h
        # Every stage state a new array: a controller may keep the states it is given.
        q2, v2, q3, v3, q4, v4 = empty(n), empty(n), empty(n), empty(n), empty(n), empty(n)
        stage(q, v, v, a1, half, q2, v2)
        a2 = fd(q2, v2, torque(t + half, q2, v2))
        stage(q, v, v2, a2, half, q3, v3)
        a3 = fd(q3, v3, torque(t + half, q3, v3))
        stage(q, v, v3, a3, h, q4, v4)
        a4 = fd(q4, v4, torque(t + h, q4, v4))
        q_new, v_new = empty(n), empty(n)
        _rk4_update(q, v, v2, v3, v4, a1, a2, a3, a4, h, q_new, v_new)
        return q_new, v_new

    def _advance_substeps(self) -> tuple[np.ndarray, np.ndarray]:
        """:meth:`advance` in n RK4 sub-steps of h / n: the first from the step start's
        k1, each later one from its own start, every stage's torque asked at its time."""
        t, q, v, a1, torque = self._step
        count, fd = self._count, self.dynamics.forward_dynamics
        stage, empty = _stage_state, np.empty
        h = self.dt_s / count
        n, half = q.shape[0], 0.5 * h
        for i in range(count):
            t_i = t + i * h
            t_end = t + self.dt_s if i == count - 1 else t + (i + 1) * h
            if i > 0:
                a1 = fd(q, v, torque(t_i, q, v))
            q2, v2, q3, v3, q4, v4 = empty(n), empty(n), empty(n), empty(n), empty(n), empty(n)
            stage(q, v, v, a1, half, q2, v2)
            a2 = fd(q2, v2, torque(t_i + half, q2, v2))
            stage(q, v, v2, a2, half, q3, v3)
            a3 = fd(q3, v3, torque(t_i + half, q3, v3))
            stage(q, v, v3, a3, h, q4, v4)
            a4 = fd(q4, v4, torque(t_end, q4, v4))
            q_new, v_new = empty(n), empty(n)
            _rk4_update(q, v, v2, v3, v4, a1, a2, a3, a4, h, q_new, v_new)
            q, v = q_new, v_new
        return q, v

    def _advance_known(self) -> tuple[np.ndarray, np.ndarray]:
        """:meth:`advance` with the stage torques known (:meth:`start_open_loop`): each
        stage's state and force in one compiled call, then ABA."""
        t, q, v, a1, torque = self._step
        _, tau_half, tau_end = self._known
        h, model, data = self.dt_s, self._model, self.dynamics.data
        half, terms = 0.5 * h, self.dynamics.force_terms
        q2, v2, q3, v3, q4, v4, force = self._scratch
        fd = self.dynamics.forward_dynamics
        # (A torque that is not finite goes through ``torque``: the caller's verdict.)
        if _stage_force(q, v, v, a1, half, terms, tau_half, q2, v2, force):
            a2 = _aba(model, data, q2, v2, force)
        else:
            a2 = fd(q2, v2, torque(t + half, q2.copy(), v2.copy()))
        if _stage_force(q, v, v2, a2, half, terms, tau_half, q3, v3, force):
            a3 = _aba(model, data, q3, v3, force)
        else:
            a3 = fd(q3, v3, torque(t + half, q3.copy(), v3.copy()))
        if _stage_force(q, v, v3, a3, h, terms, tau_end, q4, v4, force):
            a4 = _aba(model, data, q4, v4, force)
        else:
            a4 = fd(q4, v4, torque(t + h, q4.copy(), v4.copy()))
        n = q.shape[0]
        q_new, v_new = np.empty(n), np.empty(n)
        _rk4_update(q, v, v2, v3, v4, a1, a2, a3, a4, h, q_new, v_new)
        return q_new, v_new

    def _advance_manifold(self) -> tuple[np.ndarray, np.ndarray]:
        """:meth:`advance` where q is not Euclidean (``pin.integrate`` for q + dq), in
        the step's sub-steps (one: the paper's step)."""
        t, q, v, a, torque = self._step
        count = self._count
        h = self.dt_s / count
        fd = self.dynamics.forward_dynamics

        def deriv(t_: float, q_: np.ndarray, v_: np.ndarray) -> np.ndarray:
            return fd(q_, v_, torque(t_, q_, v_))

        for i in range(count):
            t_i = t + i * h
            t_end = t + self.dt_s if i == count - 1 else t + (i + 1) * h
            k1v = a if i == 0 else deriv(t_i, q, v)
            k1q = v
            q2, v2 = self._add(q, 0.5 * h * k1q), v + 0.5 * h * k1v
            k2v = deriv(t_i + 0.5 * h, q2, v2)
            q3, v3 = self._add(q, 0.5 * h * v2), v + 0.5 * h * k2v
            k3v = deriv(t_i + 0.5 * h, q3, v3)
            q4, v4 = self._add(q, h * v3), v + h * k3v
            k4v = deriv(t_end, q4, v4)
            q = self._add(q, h / 6.0 * (k1q + 2 * v2 + 2 * v3 + v4))
            v = v + h / 6.0 * (k1v + 2 * k2v + 2 * k3v + k4v)
        return q, v

    def _add(self, q: np.ndarray, dq: np.ndarray) -> np.ndarray:
        return pin.integrate(self._model, q, dq)


__all__ = ["PinocchioPlant"]
