"""The benchmark's optimal-control problem written in acados' vocabulary.

Model -> cost -> constraints -> solver options, one ``AcadosOcp``:

* model: x = (q, q'), u the motor torques, ``x' = (q', q''(q, q', u))`` with q'' from
  Eq. (1) by the articulated-body algorithm on casadi symbols
  (:class:`~.acados_dynamics.CasadiChain`); for the IRK integrator also the implicit form
  ``x'_sym - x' = 0``;
* cost: ``NONLINEAR_LS`` with the outputs ``y = [r(q) on the task axes (l), u - tau_s(q)
  or u (m), q (f, with a posture term), q' (f, with a velocity term)]``, one row per row
  of our section cost's E (:mod:`~predictive_control.problem.costs`), and the weights
  ``W = 2 diag(w_r^2, w_tau^2, w_q^2, w_v^2)``. acados' stage cost is
  ``1/2 |y - y_ref|_W^2`` times the node's duration (its cost ``scaling``), so the stages
  sum to the rectangle rule of ``int (w_r^2 |E_r|^2 + w_tau^2 |tau|^2 + ...) dt``. The
  terminal stage has the tracking rows only, ``W_e = 2 w_r^2 terminal_weight_s`` (acados
  does not scale it);
* constraints: the initial state (set per re-plan) and the finite torque limits as hard
  bounds ``-tau_max <= u <= tau_max`` on every node;
* options: ``SQP_RTI`` (one Gauss-Newton iteration per call), ``PARTIAL_CONDENSING_HPIPM``,
  ``ERK`` with 4 stages (RK4) or ``IRK``, one integrator step per node.

:func:`ocp_key` names the problem by a hash of everything the generated C code depends on
(the casadi functions, dimensions, weights, bounds and options, and the acados install),
so one compiled solver serves every run of the same robot and settings.

This module imports casadi at import time; import it only after
:func:`~.acados_availability.require_acados` has succeeded.
"""

from __future__ import annotations

import hashlib
import json
import platform
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import casadi as ca
import numpy as np

from ...model.dynamics import PartitionedDynamics
from ...problem.costs import SectionCost
from .acados_availability import acados_root, c_compiler, installed_version
from .acados_dynamics import CasadiChain
from .acados_settings import AcadosMPCSettings

FORMAT_VERSION = 1
"""Bumped when the generated problem changes in a way the hash would not see."""


@dataclass(frozen=True)
class OutputLayout:
    """Where each cost term's rows sit in the output y (slices), and y's size."""

    tracking: slice
    effort: slice
    posture: slice | None
    velocity: slice | None
    size: int


@dataclass
class OcpDescription:
    """An ``AcadosOcp`` with what the solver needs to fill it per re-plan.

    Attributes:
        ocp: The acados problem (not yet generated).
        layout: The rows of y.
        key: Hash of the problem (the cache directory's name).
        nx, nu: State and control sizes.
        limits: The hard torque bounds per motor [N m], inf where unlimited, shape (m,).
    """

    ocp: object
    layout: OutputLayout
    key: str
    nx: int
    nu: int
    limits: np.ndarray


def describe_ocp(
    dynamics: PartitionedDynamics,
    axes: Sequence[int],
    cost: SectionCost,
    settings: AcadosMPCSettings,
    limits: np.ndarray,
) -> OcpDescription:
    """The receding-horizon OCP of a robot (module docstring).

    Args:
        dynamics: The robot's partitioned dynamics (its torque map gives tau_s(q)).
        axes: World axes of the TCP that are tracked.
        cost: Our section cost resolved for this robot and task (its terms and weights).
        settings: Nodes, integrator, terminal weight, solver options.
        limits: Torque bound per motor [N m] (inf: none), shape (m,).
    """
    from acados.acados_template import AcadosModel, AcadosOcp

    robot = dynamics.robot
    chain = CasadiChain(robot)
    f, m, l = robot.nv, robot.n_actuators, len(axes)
    x = ca.SX.sym("x", 2 * f)
    u = ca.SX.sym("u", m)
    xdot = ca.SX.sym("xdot", 2 * f)
    q, v = x[:f], x[f:]
    tcp = chain.frame_position(q, robot.tcp_frame_id)
    tracked = ca.vertcat(*[tcp[a] for a in axes])
    weights = cost.weights
    effort = u
    if weights.static_effort:  # tau_s = H_a^+ T_a (g(q) - tau_passive(q, 0))
        zero = ca.SX.zeros(f, 1)
        static = chain.gravity_torque(q) - chain.passive_torque(q, zero)
        effort = u - ca.mtimes(ca.DM(dynamics.torque_map), static)
    outputs = [tracked, effort]
    diagonal = [weights.w_r**2] * l + [weights.w_tau**2] * m
    posture = velocity = None
    start = l + m
    if cost.has_posture:
        outputs.append(q)
        diagonal += list(np.asarray(cost.posture_weights) ** 2)
        posture, start = slice(start, start + f), start + f
    if cost.has_velocity:
        outputs.append(v)
        diagonal += list(np.asarray(cost.velocity_weights) ** 2)
        velocity, start = slice(start, start + f), start + f
    layout = OutputLayout(slice(0, l), slice(l, l + m), posture, velocity, start)
    accel = chain.acceleration(q, v, u)
    f_expl = ca.vertcat(v, accel)
    y = ca.vertcat(*outputs)
    terminal = weights.w_r**2 * settings.terminal_weight_s
    key = ocp_key(ca.Function("pc_ocp", [x, u], [f_expl, y, tracked]), settings, diagonal,
                  terminal, limits)  # fmt: skip

    model = AcadosModel()
    model.name = f"pc_{key[:16]}"
    model.x, model.u, model.xdot = x, u, xdot
    model.f_expl_expr = f_expl
    model.f_impl_expr = xdot - f_expl
    model.cost_y_expr = y
    model.cost_y_expr_e = tracked
    ocp = AcadosOcp()
    ocp.model = model
    N = settings.n_nodes
    ocp.dims.N = N
    ocp.cost.cost_type = "NONLINEAR_LS"
    ocp.cost.cost_type_e = "NONLINEAR_LS"
    ocp.cost.W = 2.0 * np.diag(diagonal)
    ocp.cost.W_e = 2.0 * terminal * np.eye(l)
    ocp.cost.yref = np.zeros(layout.size)
    ocp.cost.yref_e = np.zeros(l)
    ocp.constraints.x0 = np.zeros(2 * f)
    bounded = np.flatnonzero(np.isfinite(limits))
    if bounded.size:
        ocp.constraints.idxbu = bounded
        ocp.constraints.lbu = -limits[bounded]
        ocp.constraints.ubu = limits[bounded]
    opts = ocp.solver_options
    opts.tf = N * settings.node_dt_s
    opts.nlp_solver_type = "SQP_RTI"
    opts.qp_solver = "PARTIAL_CONDENSING_HPIPM"
    if settings.condensing_nodes is not None:
        opts.qp_solver_cond_N = settings.condensing_nodes
    opts.hessian_approx = "GAUSS_NEWTON"
    opts.integrator_type = settings.integrator.upper()
    opts.sim_method_num_stages = 4 if settings.integrator == "erk" else settings.irk_stages
    opts.sim_method_num_steps = 1
    opts.print_level = 0
    opts.ext_fun_compile_flags = settings.compile_flags
    return OcpDescription(ocp, layout, key, 2 * f, m, np.asarray(limits, dtype=float))


def ocp_key(
    functions: ca.Function,
    settings: AcadosMPCSettings,
    diagonal: Sequence[float],
    terminal: float,
    limits: np.ndarray,
) -> str:
    """Hash of everything the generated solver depends on (hex, 64 characters).

    Args:
        functions: The model's casadi functions (x, u) -> (x', y, y_e).
        settings: Nodes, integrator and QP options.
        diagonal: The stage weights w_i^2 of the outputs.
        terminal: The terminal weight w_r^2 terminal_weight_s [s/m^2].
        limits: The torque bounds [N m] (inf: none).
    """
    options = {
        "format": FORMAT_VERSION,
        "N": settings.n_nodes,
        "dt": settings.node_dt_s,
        "integrator": settings.integrator,
        "irk_stages": settings.irk_stages if settings.integrator == "irk" else None,
        "condensing_nodes": settings.condensing_nodes,
        "W": [float(w) for w in diagonal],
        "W_e": float(terminal),
        "limits": [float(x) if np.isfinite(x) else None for x in limits],
        "acados": [installed_version(), str(acados_root())],
        "compiler": c_compiler(),
        "flags": settings.compile_flags,
        "cpu": cpu_name() if "native" in settings.compile_flags else None,
    }
    digest = hashlib.sha256(functions.serialize().encode())
    digest.update(json.dumps(options, sort_keys=True).encode())
    return digest.hexdigest()


def cpu_name() -> str:
    """The CPU's model name (Linux), else the platform's processor string: a solver
    compiled for the native CPU is not reused on another one."""
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or platform.machine()
