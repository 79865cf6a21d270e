"""Settings of the acados MPC peer (no acados import: they validate everywhere)."""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass

from ...errors import SettingsError

COMPILE_FLAGS = "-O3 -march=native"
"""The default flags of the generated solver's C code: measured 16 % less acados time_tot
than acados' default ``-O2`` on the 3DoF arm (0.133 against 0.159 ms per re-plan, 40 x 10
ms nodes; the plans agree bit for bit). numba compiles our kernels for the host CPU too."""
INTEGRATORS = ("erk", "irk")
"""Node integrators: acados' explicit Runge-Kutta (``ERK``, four stages: RK4) and its
implicit one (``IRK``, Gauss-Legendre collocation, A-stable: for stiff arms)."""


@dataclass(frozen=True)
class AcadosMPCSettings:
    """Settings of the acados MPC peer (defaults: the paper's Table 3, 40 nodes of 10 ms).

    The discrete cost of a plan is our section cost
    ``int_t^{t+H} (w_r^2 |E_r|^2 + w_tau^2 |tau - tau_s|^2 + w_q^2 |q - q_ref|^2
    + w_v^2 |q'|^2) dt + terminal_weight_s w_r^2 |E_r(t + H)|^2`` with the terms resolved
    for the robot as our controllers resolve them (``resolve_cost``: on the benchmark arms
    only the paper's two terms), by the rectangle rule on the nodes: node k costs
    ``dt (w_r^2 |r_d(t_k) - r(q_k)|^2 + w_tau^2 |u_k|^2 + ...)``, which for the torque is
    exact (u is constant over the node) and for the tracking term samples the node's start.

    Attributes:
        w_r: Tracking weight w_r [1/m].
        w_tau: Torque weight w_tau [1/(N m)].
        horizon_s: Prediction horizon H [s]; a whole number of nodes.
        node_dt_s: Duration of one shooting node [s].
        replan_interval_s: Time between re-plans Delta t_a [s].
        terminal_weight_s: Terminal tracking weight as a duration [s] (the multi-segment
            controller's 0.01 s in the benchmark; 0: free end).
        integrator: "erk" (RK4, default) or "irk" (see :data:`INTEGRATORS`).
        irk_stages: Collocation stages of the IRK integrator (2: Gauss-Legendre order 4).
        iterations: Gauss-Newton (SQP-RTI) iterations per re-plan (1: real-time iteration).
        initial_iterations: Iterations of the cold-started first plan.
        condensing_nodes: Nodes of HPIPM's partially condensed QP (None: acados' default,
            the horizon's nodes, i.e. no condensing).
        torque_limits: |tau_j| limits [N m] by joint name, overriding the robot file's
            ``<limit effort>`` (as our controllers' ``torque_limits``); the finite ones are
            hard bounds of the OCP, and the applied torque is clipped to them.
        w_posture: Posture weight w_q [1/rad] (None: as our controllers resolve it).
        w_velocity: Joint-velocity weight w_v [s/rad] (None: as ours resolve it).
        static_effort: Penalise ``tau - tau_s(q)`` instead of tau (None: as ours).
        posture_reference: q_ref [rad] of the posture term (None: the start configuration).
        compile_flags: C compiler flags of the generated solver. Default
            :data:`COMPILE_FLAGS`, optimised for this machine's CPU as numba compiles our
            kernels (acados' own default is ``-O2``).
    """

    w_r: float = 2000.0
    w_tau: float = 1.0
    horizon_s: float = 0.4
    node_dt_s: float = 0.01
    replan_interval_s: float = 0.005
    terminal_weight_s: float = 0.0
    integrator: str = "erk"
    irk_stages: int = 2
    iterations: int = 1
    initial_iterations: int = 50
    condensing_nodes: int | None = None
    torque_limits: Mapping[str, float] | None = None
    w_posture: float | None = None
    w_velocity: float | None = None
    static_effort: bool | None = None
    posture_reference: tuple[float, ...] | None = None
    compile_flags: str = COMPILE_FLAGS

    def __post_init__(self) -> None:
        for name in ("w_r", "w_tau", "horizon_s", "node_dt_s", "replan_interval_s"):
            value = getattr(self, name)
            if not (_number(value) and math.isfinite(value) and value > 0):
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
        for name in ("iterations", "initial_iterations", "irk_stages"):
            value = getattr(self, name)
            if not (isinstance(value, int) and not isinstance(value, bool) and value >= 1):
                raise SettingsError(name, value, "must be an integer >= 1")
        if self.condensing_nodes is not None and not (
            isinstance(self.condensing_nodes, int) and 1 <= self.condensing_nodes <= self.n_nodes
        ):
            raise SettingsError(
                "condensing_nodes", self.condensing_nodes, f"an integer in 1..{self.n_nodes}"
            )
        if not isinstance(self.compile_flags, str) or any(c in self.compile_flags for c in ";&|`$"):
            raise SettingsError("compile_flags", self.compile_flags, "compiler flags only")
        if self.integrator not in INTEGRATORS:
            raise SettingsError("integrator", self.integrator, f"use one of {INTEGRATORS}")
        tw = self.terminal_weight_s
        if not (_number(tw) and math.isfinite(tw) and tw >= 0):
            raise SettingsError("terminal_weight_s", tw, "must be a finite number >= 0")
        for name in ("w_posture", "w_velocity"):
            value = getattr(self, name)
            if value is not None and not (_number(value) and math.isfinite(value) and value >= 0):
                raise SettingsError(name, value, "must be a finite number >= 0 (or None: auto)")
        if self.static_effort not in (None, True, False):
            raise SettingsError("static_effort", self.static_effort, "True, False or None")
        if self.torque_limits is not None:
            limits = dict(self.torque_limits)
            for joint, value in limits.items():
                if not (_number(value) and value > 0 and not math.isnan(value)):
                    raise SettingsError(
                        f"torque_limits[{joint!r}]", value, "a positive limit in N m (inf: none)"
                    )
            object.__setattr__(self, "torque_limits", limits)

    @property
    def n_nodes(self) -> int:
        """Number of shooting nodes N = H / dt."""
        return round(self.horizon_s / self.node_dt_s)

    def describe(self) -> str:
        """Short label, e.g. "erk 40 x 10 ms, 1 it"."""
        nodes = f"{self.n_nodes} x {self.node_dt_s * 1e3:g} ms"
        text = f"{self.integrator} {nodes}, {self.iterations} it"
        if self.torque_limits:
            text += ", |u| <= " + "/".join(f"{x:g}" for x in self.torque_limits.values()) + " N m"
        return text


def _number(value) -> bool:
    return isinstance(value, (int, float)) and not isinstance(value, bool)


def same_cost_as(settings, **overrides) -> AcadosMPCSettings:
    """The peer's settings with the cost, horizon, re-planning interval, terminal weight,
    regularising terms and torque limits of one of our controllers' settings."""
    if getattr(settings, "delay_s", 0.0):
        raise SettingsError(
            "delay_s", settings.delay_s, "the acados peer plans without a computation delay"
        )
    values = dict(
        w_r=settings.w_r,
        w_tau=settings.w_tau,
        horizon_s=settings.horizon_s,
        replan_interval_s=settings.dt_apply_s,
        terminal_weight_s=getattr(settings, "terminal_weight_s", 0.0),
        torque_limits=settings.torque_limits,
        w_posture=settings.w_posture,
        w_velocity=settings.w_velocity,
        static_effort=settings.static_effort,
        posture_reference=settings.posture_reference,
    )
    values.update(overrides)
    return AcadosMPCSettings(**values)
