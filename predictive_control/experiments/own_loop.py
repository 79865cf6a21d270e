"""The controller in your own loop: a robot's driver at 1 kHz, another simulator.

>>> from predictive_control import OwnLoopController, HalfCircle          # doctest: +SKIP
>>> ctrl = OwnLoopController("planar_3dof", HalfCircle())                  # doctest: +SKIP
>>> ctrl.reset(0.0, q, v)                                                 # doctest: +SKIP
>>> while running:                                                        # doctest: +SKIP
...     tau = ctrl.step(t, q, v)          # every loop tick: re-plans when due
...     q, v = robot.apply(tau)           # hold tau until the next tick

:class:`OwnLoopController` is built from a robot (file, name, :class:`RobotSource` or a
loaded :class:`Robot`), a reference (any path, or a
:class:`~predictive_control.task.moving_target.MovingTarget` updated while it runs) and
the method's settings; it runs the checks of ``track`` before the first tick (start inside
the joint limits, the holding torque, the task against the motors) and loads the compiled
kernels up front (a note when they must be compiled, ~2-3 min once per machine).

* :meth:`~OwnLoopController.step` ``(t, q, v) -> tau``: with the measured state, re-plans
  every ``dt_apply_s`` and otherwise evaluates the current plan (the plan is open loop
  between re-plans); :meth:`~OwnLoopController.torque` evaluates without re-planning (the
  inner stages of an integrator: with ``torque`` at an RK4 plant's stages this reproduces
  ``track`` to roundoff);
* :attr:`~OwnLoopController.timing`: last, mean and max wall time of ``step`` and of the
  plans;
* ``background=True`` (hardware): the plans run in a thread (the compiled kernels release
  the GIL) while ``step`` answers from the latest plan. A plan not finished when the next
  is due is a missed deadline: the previous plan goes on (it covers the whole horizon),
  the count rises, a warning says so once, and the late plan is applied when it arrives.
  The planner owns its controller and workspace, ``step`` another
  (``PartitionedDynamics.create_data()``): no data is shared between the threads but the
  finished plan, handed over in one assignment.
"""

from __future__ import annotations

import math
import sys
import threading
import time
import warnings
from dataclasses import dataclass, field

import numpy as np

from ..control.receding_horizon import RecedingHorizonController
from ..errors import DeadlineWarning, SettingsError
from ..model.robot import Robot
from ..task.trajectory import Trajectory
from . import registry
from .options import RobotSource, Start
from .run_checks import check_holding_torque, check_start_limits, check_task_outputs
from .scenario import TrackingProblem
from .warmup import load_kernels

SWITCH_INTERVAL_S = 1e-4
"""Python's thread switch interval while planning runs in the background [s]: the
planner's Python parts then hold the GIL for at most this long at a time, so a ``step``
waits at most about this long (the default, 5 ms, would make a 1 kHz loop miss ticks)."""


@dataclass
class Timing:
    """Wall times [s] of one kind of call: last, mean, max, count."""

    last: float = 0.0
    total: float = 0.0
    max: float = 0.0
    count: int = 0

    def add(self, seconds: float) -> None:
        self.last = seconds
        self.total += seconds
        self.count += 1
        self.max = max(self.max, seconds)

    @property
    def mean(self) -> float:
        return self.total / self.count if self.count else math.nan


@dataclass
class LoopTiming:
    """Timing figures of an :class:`OwnLoopController` (see :meth:`~OwnLoopController.step`).

    Attributes:
        step: Wall time of each ``step`` call (with a synchronous re-plan in it).
        evaluate: Wall time of the ``step`` calls that did not plan (between re-plans; in
            the background mode every call but a run's first).
        plan: Wall time of each plan (in the background thread in that mode).
        missed_deadlines: Plans not finished when the next was due (background mode).
    """

    step: Timing = field(default_factory=Timing)
    evaluate: Timing = field(default_factory=Timing)
    plan: Timing = field(default_factory=Timing)
    missed_deadlines: int = 0

    def describe(self) -> str:
        """One line of the figures in microseconds and milliseconds."""
        s, e, p = self.step, self.evaluate, self.plan
        return (
            f"step last {1e6 * s.last:.1f} us / mean {1e6 * s.mean:.1f} us / max "
            f"{1e6 * s.max:.1f} us over {s.count} (between re-plans: mean "
            f"{1e6 * e.mean:.1f} us / max {1e6 * e.max:.1f} us); plan last "
            f"{1e3 * p.last:.2f} ms / mean {1e3 * p.mean:.2f} ms / max {1e3 * p.max:.2f} ms "
            f"over {p.count}; "
            f"{self.missed_deadlines} missed deadline(s)"
        )


class OwnLoopController:
    """A predictive controller driven by the caller's loop (module docstring).

    Args:
        robot: A robot file or name, a :class:`RobotSource` or a loaded :class:`Robot`.
        reference: The path r_d(t), or a :class:`MovingTarget`.
        method: A registered method (default: that of ``settings``, else
            ``vpc-multisegment``).
        settings: The method's settings (its defaults when None).
        loop_step_s: The caller's tick [s]: a plan's torque is tabulated at multiples of
            half of it (the stages of an RK4 step of that length).
        background: Plan in a background thread (module docstring).
        held: The loop holds the torque of :meth:`step` over its tick (a robot's driver,
            ``mj_step``): :meth:`step` returns the plan's mean torque over
            [t, t + loop_step_s] (Simpson's rule on the plan's stage torques), which gives
            the joints the impulse the plan meant. False: the plan's torque at t (a loop
            that asks :meth:`torque` at its integrator's inner stages).
        start: The expected start (q0 and v0 to check before the run; None: checked at
            :meth:`reset`).
    """

    def __init__(
        self,
        robot: str | RobotSource | Robot,
        reference: Trajectory,
        *,
        method: str | None = None,
        settings=None,
        loop_step_s: float = 1e-3,
        background: bool = False,
        held: bool = True,
        start: Start | None = None,
    ):
        load_kernels()  # up front; it logs a note when it must compile (once per machine)
        method = registry.method_for(method, settings)
        loaded = robot if isinstance(robot, Robot) else (
            robot if isinstance(robot, RobotSource) else RobotSource(str(robot))
        ).load(load_visuals=False)  # fmt: skip
        problem = TrackingProblem.from_source(loaded).with_trajectory(
            reference,
            q0=None if start is None or start.q0 is None else np.asarray(start.q0, dtype=float),
        )
        self.problem = problem
        self.robot = problem.robot
        self.reference = reference
        self.loop_step_s = float(loop_step_s)
        self.controller = registry.make_controller(method, problem, settings, loop_step_s)
        """The planning controller (its own workspace: ``create_data()`` in its constructor)."""
        if not isinstance(self.controller, RecedingHorizonController):
            raise SettingsError(
                "method", method, "a predictive method (vpc-multisegment, vpc-paper)"
            )
        self.settings = self.controller.settings
        if background and self.settings.delay_s > 0:
            raise SettingsError(
                "delay_s", self.settings.delay_s,
                "the background mode's delay is its planning time: give delay_s = 0",
            )  # fmt: skip
        self.dynamics = problem.dynamics.create_data()
        """The loop's own workspace (the q'' of a tick's measured state)."""
        self.background = bool(background)
        self.held = bool(held)
        self._evaluator = (
            registry.make_controller(method, problem, settings, loop_step_s) if background
            else self.controller
        )  # fmt: skip
        check_task_outputs(self.dynamics, problem.task, problem.q0)
        check_holding_torque(self.dynamics, problem.q0, self.controller.limits)
        self.timing = LoopTiming()
        self._first = True
        self._hold = np.zeros(self.robot.n_actuators)
        self._thread: threading.Thread | None = None
        self._job: threading.Event = threading.Event()
        self._stop = False
        self._request: tuple | None = None
        self._ready = None
        self._busy = False
        self._warned = False
        self._switch = sys.getswitchinterval()
        self._error: BaseException | None = None
        self._t_due = -math.inf
        self._stages_per_plan = int(round(2.0 * self.settings.dt_apply_s / loop_step_s)) + 1

    # -- the loop's calls -------------------------------------------------------------------
    def reset(self, t: float, q: np.ndarray, v: np.ndarray) -> None:
        """Start a run at time t [s] from the measured state (q (nq,), v (f,)); a state
        outside the joint limits is refused (:class:`~predictive_control.errors.StartError`)."""
        q, v = np.asarray(q, dtype=float), np.asarray(v, dtype=float)
        check_start_limits(self.dynamics, q, v, q0_given=True)
        while self._busy and self._error is None:  # a previous run's plan still running
            time.sleep(0)
        self._ready, self._error = None, None
        self.controller.reset(t, q, v)
        if self.background:
            self._evaluator.reset(t, q, v)
            self._start_thread()
        self._hold = (
            self.dynamics.static_torque(q) if self.dynamics.static_force_varies
            else np.zeros(self.robot.n_actuators)
        )  # fmt: skip
        self._first = True
        self.timing = LoopTiming()
        self._t_due = -math.inf

    def step(self, t: float, q: np.ndarray, v: np.ndarray) -> np.ndarray:
        """The torque [N m] (m,) for the measured state at time t [s]; re-plans when due
        (in the background mode: asks the thread for a plan and applies the newest one
        finished). Hold it until the next tick, or ask :meth:`torque` at inner stages."""
        wall = time.perf_counter()
        planned = self.timing.plan.count if not self.background else None
        first = self._first
        tau = self._step_background(t, q, v) if self.background else self._step(t, q, v)
        if self.held:  # the mean over the tick: (tau(t) + 4 tau(t + h/2) + tau(t + h)) / 6
            h, torque = self.loop_step_s, self._evaluator.torque
            tau = (tau + 4.0 * torque(t + 0.5 * h, q, v) + torque(t + h, q, v)) / 6.0
        took = time.perf_counter() - wall
        self.timing.step.add(took)
        if (planned is not None and self.timing.plan.count == planned) or (
            planned is None and not first
        ):
            self.timing.evaluate.add(took)
        return tau

    def torque(self, t: float, q: np.ndarray, v: np.ndarray) -> np.ndarray:
        """The current plan's torque at time t [s] (no re-plan): an integrator's inner
        stages between two ticks [N m], (m,)."""
        return self._evaluator.torque(t, q, v)

    def close(self) -> None:
        """Stop the planning thread (background mode); also on leaving a ``with`` block."""
        if self._thread is not None:
            self._stop = True
            self._job.set()
            self._thread.join()
            self._thread = None
            sys.setswitchinterval(self._switch)

    def __enter__(self) -> OwnLoopController:
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    @property
    def section_times(self) -> list[float]:
        """Measurement times of the plans so far [s]."""
        return self.controller.section_times

    # -- synchronous ------------------------------------------------------------------------
    def _acceleration(self, t, q, v) -> np.ndarray:
        """q'' at the measured state under the torque applied just before (at the start:
        the torque that held the arm), by the model (what ``simulate`` gives)."""
        tau = self._hold if self._first else self._evaluator.torque(t, q, v)
        return self.dynamics.forward_dynamics(q, v, tau)

    def _step(self, t, q, v) -> np.ndarray:
        c = self.controller
        before = len(c.solve_times)
        c.update(t, q, v, lambda: self._acceleration(t, q, v))
        self._first = False
        if len(c.solve_times) > before:
            self.timing.plan.add(c.solve_times[-1])
        return c.torque(t, q, v)

    # -- background -------------------------------------------------------------------------
    def _step_background(self, t, q, v) -> np.ndarray:
        if self._error is not None:
            raise self._error
        if self._thread is None:
            raise SettingsError(
                "background", True, "call reset(t, q, v) before step() (after close(), again)"
            )
        planner, evaluator = self.controller, self._evaluator
        ready = self._ready
        if ready is not None:  # the newest plan finished: apply it
            self._ready = None
            evaluator.apply(ready)
        if planner.observing:
            applied = evaluator.applied
            used = applied.disturbance if applied is not None else planner.disturbance
            planner.observe(t, q, v, evaluator.torque(t, q, v), used)
        if t >= self._t_due - 1e-9:
            if self._busy:
                self.timing.missed_deadlines += 1
                if not self._warned:
                    self._warned = True
                    warnings.warn(
                        f"a plan took longer than dt_apply_s = {1e3 * self.settings.dt_apply_s:g}"
                        " ms: the previous plan goes on (timing.missed_deadlines counts them)",
                        DeadlineWarning,
                        stacklevel=3,
                    )
            else:
                a = self._acceleration(t, q, v)
                if planner.observing and evaluator.applied is not None:
                    planner.disturbance = planner.observer.update(t, q).copy()
                self._request = (t, np.array(q), np.array(v), a)
                self._busy = True
                self._t_due = t + self.settings.dt_apply_s
                self._job.set()
        self._first = False
        if self._first_plan_pending():
            self._wait_first()
        return evaluator.torque(t, q, v)

    def _first_plan_pending(self) -> bool:
        return self._evaluator.applied is None and self._busy

    def _wait_first(self) -> None:
        """The first plan of a run: wait for it (nothing to answer from before)."""
        while self._busy and self._error is None:
            time.sleep(0)
        if self._error is not None:
            raise self._error
        if self._ready is not None:
            self._evaluator.apply(self._ready)
            self._ready = None

    def _start_thread(self) -> None:
        if self._thread is None or not self._thread.is_alive():  # (a failed plan ends it)
            self._stop = False
            if self._thread is None:
                sys.setswitchinterval(SWITCH_INTERVAL_S)
            self._thread = threading.Thread(target=self._planner, name="pc-planner", daemon=True)
            self._thread.start()

    def _planner(self) -> None:
        planner = self.controller
        while True:
            self._job.wait()
            self._job.clear()
            if self._stop:
                return
            t, q, v, a = self._request
            try:
                applied = planner.replan(t, q, v, a, estimate=False)
                # The plan's torque table over two intervals, here rather than in the
                # loop's first step on it (the table belongs to the new plan, not yet shared).
                planner.stage_torques(applied, 2 * self._stages_per_plan)
            except BaseException as exc:  # handed to the loop's next step
                self._error = exc
                self._busy = False
                return
            self.timing.plan.add(planner.solve_times[-1])
            self._ready = applied
            self._busy = False


__all__ = ["LoopTiming", "OwnLoopController", "Timing"]
