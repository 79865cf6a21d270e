"""Settings of the Crocoddyl MPC peer (no Crocoddyl import: they validate everywhere)."""

from __future__ import annotations

import math
from dataclasses import dataclass

from ...errors import SettingsError

INTEGRATORS = ("rk4", "euler")
"""Node integrators: Crocoddyl's ``IntegratedActionModelRK`` of order 4, and
``IntegratedActionModelEuler`` (semi-implicit: v+ = v + dt a, q+ = q + dt v+)."""
EFFORT_RESIDUALS = ("control", "control-grav")
"""Torque term of the cost: ``|u|^2`` (``ResidualModelControl``, our cost) or
``|tau(x, u) - g(q)|^2`` (``ResidualModelControlGrav``: the joint torque against the
gravity torque, Crocoddyl's usual regularisation on arms with gravity)."""
ACTUATIONS = ("python", "native")
"""Spring-damper actuation model: the Python subclass, or its compiled C++ twin."""


@dataclass(frozen=True)
class CrocoddylMPCSettings:
    """Settings of the Crocoddyl MPC peer (defaults: the paper's Table 3).

    The discrete cost of a plan is our section cost, the integral
    ``int_t^{t+H} (w_r^2 |E_r|^2 + w_tau^2 |u|^2 + w_x^2 |x - x_s|^2
    + w_g^2 |tau(x, u) - g(q)|^2) dt`` (the last two terms are off by default), by the
    node integrator's quadrature: RK4 nodes integrate it with the RK4 quadrature and
    mid-node references ``r_d(t_k + dt/2)``; Euler nodes with the left rectangle rule
    ``dt * l(x_k, u_k)`` and node-start references ``r_d(t_k)`` (the integrand's own
    sample point).

    Attributes:
        w_r: Tracking weight w_r [1/m].
        w_tau: Torque weight w_tau [1/(N m)].
        horizon_s: Prediction horizon H [s] (the paper's Delta t_e).
        node_dt_s: Duration of one shooting node [s]; H must be a whole number of nodes.
        replan_interval_s: Time between re-plans [s] (the paper's Delta t_a).
        iterations: FDDP iterations per re-plan.
        initial_iterations: FDDP iterations of the cold-started first plan.
        use_feedback_gains: Apply ``u_k - K_k (x - x_plan(t))`` instead of ``u_k``.
        terminal_weight_s: Terminal tracking weight expressed as a duration [s]: the
            terminal cost is ``w_r^2 |E_r(t + H)|^2 * terminal_weight_s`` (Crocoddyl does
            not integrate the terminal node, so the duration is multiplied in by hand).
            Default 0: the running nodes integrate the cost over the whole horizon, so
            without a terminal term the discrete cost *is* our section cost (free end).
            The benchmark passes the multi-segment controller's 0.01 s (one node).
        integrator: "rk4" (default) or "euler" (see :data:`INTEGRATORS`).
        actuation: "python" (default) or "native": the same spring-damper map compiled
            (:mod:`~predictive_control.experiments.peers.native_actuation`; needs a C++
            compiler and Eigen headers, and a Euclidean configuration space).
        torque_limits: Bounds |u_i| <= limit_i [N m], one per actuator, or None. With
            limits the solver is Box-FDDP (``SolverBoxFDDP``, the controls projected on
            the box in its line search) and the applied torque is clipped to the box.
        state_weight: w_x of the state regularisation ``|x - x_s|^2`` towards the start
            posture with zero velocity, x_s = (q(t0), 0) (``ResidualModelState``)
            [1/rad, 1/(rad/s)]; 0 = none.
        effort_residual: "control" (default, our cost ``w_tau^2 |u|^2``) or
            "control-grav" (``w_tau^2 |tau(x, u) - g(q)|^2``, see :data:`EFFORT_RESIDUALS`).
        delay_s: Computation delay [s]: each plan applies from the measurement time plus
            this, solved from the state the peer's own model predicts over it under the
            controls applied meanwhile (as our controllers' ``delay_s``).
        threads: Threads of Crocoddyl's node evaluations (``ShootingProblem.nthreads``:
            OpenMP over the nodes' calc / calcDiff); None (default) keeps Crocoddyl's own
            default, the machine's cores. Our controllers run on one thread (the
            simulator limits the thread pools to one).
    """

    w_r: float = 2000.0
    w_tau: float = 1.0
    horizon_s: float = 0.4
    node_dt_s: float = 0.01
    replan_interval_s: float = 0.005
    iterations: int = 1
    initial_iterations: int = 100
    use_feedback_gains: bool = False
    terminal_weight_s: float = 0.0
    integrator: str = "rk4"
    actuation: str = "python"
    torque_limits: tuple[float, ...] | None = None
    state_weight: float = 0.0
    effort_residual: str = "control"
    delay_s: float = 0.0
    threads: int | None = None

    def __post_init__(self) -> None:
        if not (isinstance(self.delay_s, (int, float)) and 0 <= self.delay_s < math.inf):
            raise SettingsError("delay_s", self.delay_s, "a delay >= 0 in s")
        for name in ("w_r", "w_tau", "horizon_s", "node_dt_s", "replan_interval_s"):
            value = getattr(self, name)
            if not (isinstance(value, (int, float)) and math.isfinite(value) and value > 0):
                raise SettingsError(name, value, "must be a positive finite number")
        nodes = self.horizon_s / self.node_dt_s
        if abs(nodes - round(nodes)) > 1e-6 or round(nodes) < 1:
            raise SettingsError(
                "horizon_s",
                self.horizon_s,
                f"must be a whole number of nodes of {self.node_dt_s} s",
            )
        if self.replan_interval_s > self.horizon_s:
            raise SettingsError(
                "replan_interval_s", self.replan_interval_s, "must not exceed the horizon"
            )
        if self.threads is not None and not (isinstance(self.threads, int) and self.threads >= 1):
            raise SettingsError("threads", self.threads, "an integer >= 1, or None")
        for name in ("iterations", "initial_iterations"):
            value = getattr(self, name)
            if not (isinstance(value, int) and value >= 1):
                raise SettingsError(name, value, "must be an integer >= 1")
        for name in ("terminal_weight_s", "state_weight"):
            w = getattr(self, name)
            if not (isinstance(w, (int, float)) and math.isfinite(w) and w >= 0):
                raise SettingsError(name, w, "must be a finite number >= 0")
        if self.integrator not in INTEGRATORS:
            raise SettingsError("integrator", self.integrator, f"use one of {INTEGRATORS}")
        if self.effort_residual not in EFFORT_RESIDUALS:
            raise SettingsError(
                "effort_residual", self.effort_residual, f"use one of {EFFORT_RESIDUALS}"
            )
        if self.actuation not in ACTUATIONS:
            raise SettingsError("actuation", self.actuation, f"use one of {ACTUATIONS}")
        if self.torque_limits is not None:
            limits = self.torque_limits
            if not (
                isinstance(limits, tuple)
                and limits
                and all(isinstance(x, (int, float)) and math.isfinite(x) and x > 0 for x in limits)
            ):
                raise SettingsError(
                    "torque_limits", limits, "must be a tuple of positive finite torques [N m]"
                )

    @property
    def n_nodes(self) -> int:
        """Number of running nodes N = H / dt."""
        return round(self.horizon_s / self.node_dt_s)

    def describe(self) -> str:
        """Short label, e.g. "rk4 40 x 10 ms, 1 it"."""
        text = (
            f"{self.integrator} {self.n_nodes} x {self.node_dt_s * 1e3:g} ms, {self.iterations} it"
        )
        if self.torque_limits is not None:
            text += ", |u| <= " + "/".join(f"{x:g}" for x in self.torque_limits) + " N m"
        return text


def same_cost_as(settings, **overrides) -> CrocoddylMPCSettings:
    """The peer's settings with the cost, horizon, re-planning interval, terminal weight
    and delay of one of our controllers' settings (the benchmark's side-by-side rows)."""
    values = dict(
        w_r=settings.w_r,
        w_tau=settings.w_tau,
        horizon_s=settings.horizon_s,
        replan_interval_s=settings.dt_apply_s,
        terminal_weight_s=getattr(settings, "terminal_weight_s", 0.0),
        delay_s=getattr(settings, "delay_s", 0.0),
    )
    values.update(overrides)
    return CrocoddylMPCSettings(**values)
