"""The controller contract: what the closed loop, the reports and the command line use.

Every controller the simulator runs (:mod:`predictive_control.sim.simulator`) is a
:class:`Controller`: the toolkit's predictive controllers, the servo-constraint baselines,
the peers (Crocoddyl, acados) and a user's own. :class:`ControllerBase` gives the optional
parts their defaults, so that a new controller writes ``reset``, ``update`` and ``torque``
and nothing is looked up by name at run time:

* ``name`` (the method's name in reports), ``settings`` (recorded in a result's meta, or
  None) and ``limits`` (its torque limits, or None: unlimited);
* ``section_times`` and ``solve_times`` (the sections planned and their solve times;
  empty for a controller that does not plan);
* ``step_torques(t, dt_s)``: the fast path of an open-loop controller, the torques of a
  plant step's three RK4 stage times when they do not depend on the state (else None,
  the default: the plant then asks ``torque`` at every stage);
* ``set_stage_step(step_s)``: the spacing of the times the plant asks the torque at
  (half its step, or half a sub-step), for a controller that tabulates its torque there
  (the default ignores it).

The contract test (``tests/test_contracts.py``) runs every registered method, the peers
that import and :class:`~predictive_control.sim.simulator.ZeroTorque` through the same
checks.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any, Protocol, runtime_checkable

import numpy as np

Acceleration = Callable[[], np.ndarray]
"""``acceleration()``: q'' [rad/s^2] at the measured state under the torque applied just
before, by the controller's model (evaluated only when called)."""


@runtime_checkable
class Controller(Protocol):
    """What the simulator and the command line need of a controller (see the module)."""

    name: str
    settings: Any
    limits: Any

    def reset(self, t0: float, q: np.ndarray, v: np.ndarray) -> None:
        """Start a new run at time t0 [s] from state (q (nq,), v (f,))."""

    def update(self, t: float, q: np.ndarray, v: np.ndarray, acceleration: Acceleration) -> None:
        """Called at every plant step's start with the measured state; may re-plan."""

    def torque(self, t: float, q: np.ndarray, v: np.ndarray) -> np.ndarray:
        """Actuator torque [N m] at an integrator stage, shape (m,)."""

    def step_torques(self, t: float, dt_s: float) -> tuple[np.ndarray, ...] | None:
        """The torques at t, t + dt_s / 2 and t + dt_s when they do not depend on the
        state (an open-loop plan between re-plans), else None."""

    def set_stage_step(self, step_s: float) -> None:
        """The plant asks the torque at multiples of ``step_s`` [s] from now on (given at
        a run's start and whenever the plant's sub-steps change)."""

    @property
    def section_times(self) -> list[float]:
        """Start times of the sections planned so far [s]."""

    @property
    def solve_times(self) -> list[float]:
        """Wall time of each section's solve [s]."""


class ControllerBase:
    """Defaults of a controller's optional parts (the module docstring): no settings to
    record, no torque limits, no open-loop fast path, no sections."""

    name = "controller"
    settings: Any = None
    limits: Any = None

    def step_torques(self, t: float, dt_s: float) -> tuple[np.ndarray, ...] | None:
        """No fast path: the plant asks :meth:`torque` at every stage."""
        return None

    def set_stage_step(self, step_s: float) -> None:
        """Nothing tabulated: the stage times do not matter."""

    @property
    def section_times(self) -> list[float]:
        """No sections."""
        return []

    @property
    def solve_times(self) -> list[float]:
        """No solves."""
        return []


__all__ = ["Acceleration", "Controller", "ControllerBase"]
