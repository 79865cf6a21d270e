"""Closed-loop simulation: fixed-step RK4 plant, controller called at every RK4 stage.

As in the paper (Sec. 3), the nonlinear equation of motion (1) is integrated by the
classical fourth-order Runge-Kutta method with a fixed step (1 ms by default), the
controller's torque is recomputed at each of the four stages, and at each step start the
controller may re-plan (the receding horizon of Sec. 2.6).

Divergence is detected, not crashed into: the run stops when the state or torque is not
finite, a joint speed exceeds ``max_speed``, or the tracking error exceeds
``max_tracking_error_m`` (:class:`DivergenceBounds`); the partial result is returned with
``status = "diverged"``. Ctrl-C (KeyboardInterrupt) returns the partial result with
``status = "interrupted"``.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable
from dataclasses import dataclass
from typing import Protocol

import numpy as np
import pinocchio as pin
from threadpoolctl import threadpool_limits

from ..errors import PredictiveControlError, SettingsError, caused_by_interrupt
from ..model.dynamics import PartitionedDynamics
from ..task.trajectory import Trajectory
from .result import SimulationResult


class Controller(Protocol):
    """What the simulator needs of a controller."""

    name: str

    def reset(self, t0: float, q: np.ndarray, v: np.ndarray) -> None:
        """Start a new run at time t0 from state (q, v)."""

    def update(
        self, t: float, q: np.ndarray, v: np.ndarray, acceleration: Callable[[], np.ndarray]
    ) -> None:
        """Called at every step start with the measured state; may re-plan.

        ``acceleration()`` returns the plant's acceleration q'' at (t, q, v) under the
        torque applied just before t (evaluated only when called).
        """

    def torque(self, t: float, q: np.ndarray, v: np.ndarray) -> np.ndarray:
        """Actuator torque [N m] at an RK4 stage, shape (m,)."""

    @property
    def section_times(self) -> list[float]:
        """Start times of the sections planned so far [s]."""

    @property
    def solve_times(self) -> list[float]:
        """Wall time of each section's solve [s]."""


@dataclass(frozen=True)
class DivergenceBounds:
    """When a closed-loop run counts as diverged.

    Attributes:
        max_speed: Largest admissible joint speed [rad/s or m/s].
        max_tracking_error_m: Largest admissible |E_r| [m].
        max_torque: Largest admissible |tau_j| [N m].
    """

    max_speed: float = 100.0
    max_tracking_error_m: float = 5.0
    max_torque: float = 1e6


@dataclass(frozen=True)
class SimulationSettings:
    """Plant settings.

    Attributes:
        duration_s: Simulated time [s].
        dt_s: RK4 step h [s].
        bounds: Divergence bounds.
    """

    duration_s: float = 10.0
    dt_s: float = 1e-3
    bounds: DivergenceBounds = DivergenceBounds()

    def __post_init__(self) -> None:
        if not (self.dt_s > 0 and math.isfinite(self.dt_s)):
            raise SettingsError("dt_s", self.dt_s, "the time step must be positive")
        if not (self.duration_s > 0 and math.isfinite(self.duration_s)):
            raise SettingsError("duration_s", self.duration_s, "must be positive")


class _Diverged(Exception):
    def __init__(self, reason: str):
        self.reason = reason


def simulate(
    dynamics: PartitionedDynamics,
    controller: Controller,
    trajectory: Trajectory,
    q0: np.ndarray,
    v0: np.ndarray | None = None,
    settings: SimulationSettings = SimulationSettings(),
    progress: Callable[[float], None] | None = None,
    meta: dict | None = None,
) -> SimulationResult:
    """Run the closed loop from (q0, v0) over ``settings.duration_s``.

    Args:
        dynamics: Plant model (forward dynamics by ABA with the passive torque).
        controller: Called at every RK4 stage (``torque``) and step start (``update``).
        trajectory: Reference r_d(t), used for the logged error.
        q0: Initial configuration, shape (nq,).
        v0: Initial velocity, shape (f,); default zero.
        settings: Duration, step and divergence bounds.
        progress: Called with the simulated time every 100 steps.
        meta: Settings to store with the result.

    Returns:
        The result; ``status`` is "ok", "diverged" or "interrupted".
    """
    model, robot = dynamics.model, dynamics.robot
    h = settings.dt_s
    n_steps = int(round(settings.duration_s / h))
    axes = list(trajectory.axes)
    bounds = settings.bounds
    q = np.array(q0, dtype=float)
    v = np.zeros(model.nv) if v0 is None else np.array(v0, dtype=float)
    nq, nv, m = model.nq, model.nv, robot.H.shape[1]
    T = np.arange(n_steps + 1) * h
    Q, V = np.full((n_steps + 1, nq), np.nan), np.full((n_steps + 1, nv), np.nan)
    A = np.full((n_steps + 1, nv), np.nan)
    TAU = np.full((n_steps + 1, m), np.nan)
    TCP = np.full((n_steps + 1, 3), np.nan)
    euclidean = nq == nv
    desired_all = np.asarray(trajectory.position(T)).reshape(n_steps + 1, len(axes))

    def advance(q_: np.ndarray, dq: np.ndarray) -> np.ndarray:
        return q_ + dq if euclidean else pin.integrate(model, q_, dq)

    def deriv(t: float, q_: np.ndarray, v_: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        tau = controller.torque(t, q_, v_)
        if not math.isfinite(float(np.sum(tau))):  # one reduction: NaN/inf propagate
            raise _Diverged("the controller returned a non-finite torque")
        return dynamics.forward_dynamics(q_, v_, tau), tau

    status, reason, diverged_at = "ok", "", None
    k_done = -1
    wall0 = time.perf_counter()
    limits = threadpool_limits(limits=1)  # tiny matrices: threads only add latency
    # Overflow on the way to divergence is detected by the bounds below, not warned about.
    errstate = np.errstate(over="ignore", invalid="ignore", divide="ignore")
    errstate.__enter__()
    try:
        controller.reset(0.0, q, v)
        wall0 = time.perf_counter()  # t_sim: the loop, not loading the controller
        for k in range(n_steps + 1):
            t = T[k]
            tau_before = np.zeros(m) if k == 0 else None

            def acceleration(t=t, q=q, v=v, tau_before=tau_before) -> np.ndarray:
                tau_ = controller.torque(t, q, v) if tau_before is None else tau_before
                return dynamics.forward_dynamics(q, v, tau_)

            controller.update(t, q, v, acceleration)
            a, tau = deriv(t, q, v)
            Q[k], V[k], A[k], TAU[k] = q, v, a, tau
            TCP[k] = dynamics.tcp_position(q)
            k_done = k
            _check(bounds, v, tau, TCP[k, axes] - desired_all[k], q)
            if k == n_steps:
                break
            if progress is not None and k % 100 == 0:
                progress(t)
            k1v, k1q = a, v
            q2, v2 = advance(q, 0.5 * h * k1q), v + 0.5 * h * k1v
            k2v, _ = deriv(t + 0.5 * h, q2, v2)
            q3, v3 = advance(q, 0.5 * h * v2), v + 0.5 * h * k2v
            k3v, _ = deriv(t + 0.5 * h, q3, v3)
            q4, v4 = advance(q, h * v3), v + h * k3v
            k4v, _ = deriv(t + h, q4, v4)
            q = advance(q, h / 6.0 * (k1q + 2 * v2 + 2 * v3 + v4))
            v = v + h / 6.0 * (k1v + 2 * k2v + 2 * k3v + k4v)
            if not math.isfinite(float(q.sum() + v.sum())):
                raise _Diverged("the state became non-finite")
    except _Diverged as exc:
        status, reason, diverged_at = "diverged", exc.reason, float(T[max(k_done, 0)])
    except PredictiveControlError as exc:
        reason = getattr(exc, "reason", None) or str(exc)
        status, diverged_at = "diverged", float(T[max(k_done, 0)])
    except (np.linalg.LinAlgError, FloatingPointError, OverflowError) as exc:
        status, reason = "diverged", f"numerical failure in the controller ({exc})"
        diverged_at = float(T[max(k_done, 0)])
    except KeyboardInterrupt:
        status, reason = "interrupted", "interrupted by the user (Ctrl-C)"
    except SystemError as exc:
        # Ctrl-C inside a compiled kernel's call into Python surfaces as a SystemError
        # caused by the KeyboardInterrupt.
        if not caused_by_interrupt(exc):
            raise
        status, reason = "interrupted", "interrupted by the user (Ctrl-C)"
    finally:
        errstate.__exit__(None, None, None)
        limits.restore_original_limits()
    wall = time.perf_counter() - wall0

    n = k_done + 1
    Tn = T[:n]
    result = SimulationResult(
        t=Tn,
        q=Q[:n],
        v=V[:n],
        a=A[:n],
        tau=TAU[:n],
        tcp=TCP[:n],
        desired=desired_all[:n],
        output=TCP[:n][:, axes],
        section_t=np.asarray(controller.section_times, dtype=float),
        t_opt=np.asarray(controller.solve_times, dtype=float),
        t_sim_s=wall,
        status=status,
        diverged_at_s=diverged_at,
        message=reason,
        meta={"dt_s": h, "duration_s": settings.duration_s, "axes": axes, **(meta or {})},
    )
    return result


def _check(
    bounds: DivergenceBounds, v: np.ndarray, tau: np.ndarray, err: np.ndarray, q: np.ndarray
) -> None:
    if not math.isfinite(float(q.sum())):
        raise _Diverged("the state became non-finite")
    speed = float(np.abs(v).max()) if v.size else 0.0
    if not math.isfinite(speed):
        raise _Diverged("the state became non-finite")
    if speed > bounds.max_speed:
        raise _Diverged(f"joint speed {speed:.3g} exceeds the bound {bounds.max_speed:g}")
    e = math.sqrt(float(err @ err))
    if not math.isfinite(e) or e > bounds.max_tracking_error_m:
        raise _Diverged(
            f"tracking error {e:.3g} m exceeds the bound {bounds.max_tracking_error_m:g} m"
        )
    torque = float(np.abs(tau).max()) if tau.size else 0.0
    if torque > bounds.max_torque:
        raise _Diverged(f"torque {torque:.3g} N m exceeds the bound {bounds.max_torque:g}")


class ZeroTorque:
    """A controller that applies no torque (free motion of the arm, for tests)."""

    name = "zero-torque"

    def __init__(self, n_inputs: int):
        self._zero = np.zeros(n_inputs)

    def reset(self, t0: float, q: np.ndarray, v: np.ndarray) -> None:
        pass

    def update(self, t: float, q: np.ndarray, v: np.ndarray, acceleration) -> None:
        pass

    def torque(self, t: float, q: np.ndarray, v: np.ndarray) -> np.ndarray:
        return self._zero

    @property
    def section_times(self) -> list[float]:
        return []

    @property
    def solve_times(self) -> list[float]:
        return []
