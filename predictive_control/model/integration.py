"""The classical fourth-order Runge-Kutta method on a robot's configuration manifold.

One place for the RK4 steps that predict a robot's motion from a model (the controllers'
prediction over a computation delay, the Crocoddyl peer's); the plant's own integrator is
:class:`~predictive_control.sim.pinocchio_plant.PinocchioPlant`, which calls the controller at each
stage.
"""

from __future__ import annotations

import math
from collections.abc import Callable

import numpy as np
import pinocchio as pin

Acceleration = Callable[[float, np.ndarray, np.ndarray], np.ndarray]
"""``accel(t, q, v) -> q''`` [rad/s^2]."""


def rk4_step(
    model: pin.Model, t: float, q: np.ndarray, v: np.ndarray, h: float, accel: Acceleration
) -> tuple[np.ndarray, np.ndarray]:
    """One RK4 step of q'' = accel(t, q, q') over h [s] (configurations by
    ``pin.integrate``, so continuous joints stay on their circle)."""
    k1 = accel(t, q, v)
    q2, v2 = pin.integrate(model, q, 0.5 * h * v), v + 0.5 * h * k1
    k2 = accel(t + 0.5 * h, q2, v2)
    q3, v3 = pin.integrate(model, q, 0.5 * h * v2), v + 0.5 * h * k2
    k3 = accel(t + 0.5 * h, q3, v3)
    q4, v4 = pin.integrate(model, q, h * v3), v + h * k3
    k4 = accel(t + h, q4, v4)
    q_next = pin.integrate(model, q, h / 6.0 * (v + 2 * v2 + 2 * v3 + v4))
    return q_next, v + h / 6.0 * (k1 + 2 * k2 + 2 * k3 + k4)


def rk4_predict(
    model: pin.Model,
    t: float,
    q: np.ndarray,
    v: np.ndarray,
    duration_s: float,
    accel: Acceleration,
    max_step_s: float = 1e-3,
) -> tuple[np.ndarray, np.ndarray]:
    """(q, q') after ``duration_s`` [s] by equal RK4 steps of at most ``max_step_s``."""
    steps = max(1, math.ceil(duration_s / max_step_s - 1e-9))
    h = duration_s / steps
    for i in range(steps):
        q, v = rk4_step(model, t + i * h, q, v, h, accel)
    return q, v
