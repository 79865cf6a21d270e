"""The acados peer on a benchmark arm or any tracking problem: a problem in, a result out.

:func:`run_acados` is the peer's counterpart of :func:`~predictive_control.track` (the same
problem, plant and metrics); :func:`run_acados_case` runs it on a benchmark arm with the
cost of a benchmark configuration's multi-segment settings (the ``benchmark --peer
acados`` rows). Both record acados' own solve times in the result's meta
(``peer_figures``: ``time_tot`` mean / median / max, QP failures, compile time).

Unlike the Crocoddyl peer, the acados peer needs no regularisation of its own on the
spatial arms: it takes the cost terms our controllers resolve for the arm (posture and
velocity terms on a redundant arm, the torque above static equilibrium where gravity
loads the motors), so both minimise the same cost there too.
"""

from __future__ import annotations

import math
from collections.abc import Callable

import numpy as np
import pinocchio as pin

from ...control.multisegment import MultiSegmentSettings
from ...errors import PathError, SettingsError
from ...model.robot import Robot
from ...sim.result import SimulationResult
from ...sim.simulator import SimulationSettings
from .. import suites
from ..benchmark import BenchmarkConfig, plant_options
from ..benchmark_arms import load_benchmark
from ..scenario import TrackingProblem
from ..suites import LIMITED_HORIZONS, arm_suite
from .acados_mpc import AcadosMPC
from .acados_settings import AcadosMPCSettings, same_cost_as

ARM_SETTINGS = AcadosMPCSettings(terminal_weight_s=0.01)
"""The peer's settings on the real arms: the benchmark's weights, H = 0.4 s in 40 RK4
nodes of 10 ms, one node of terminal weight, one SQP-RTI iteration per 5 ms re-plan, the
robot file's torque limits as hard bounds (the Crocoddyl peer's arm settings, less its
regularisation)."""

RK4_NODE_RATE_MAX = 2.0
"""RK4 nodes where ``node_dt * rho <= 2``, IRK beyond (:func:`node_integrator`); rho is
the largest |eigenvalue| of the arm's free dynamics (u held) at the start. RK4 is stable
up to 2.79 on the negative real axis, and accurate well inside it. Measured on the planar
chains of the scaling study (10 ms nodes, a 2 cm half circle in 2 s): RK4 tracks f = 3
and 4 (rho dt = 1.9, 2.7: 0.007 and 0.020 mm RMS, as IRK), loses f = 5 (2.6: 2.35 mm
against IRK's 0.0095 mm) and diverges from f = 7 (2.6-3.3), where IRK still runs. The
benchmark arms (0.06 and 0.5) and the suite's arms (0.03-0.4) stay with RK4."""
LIMITED_CASES = (((33.0, 26.0), tuple(h for h, _ in LIMITED_HORIZONS)), ((30.0, 24.0), (0.4, 0.8)))
"""The torque-limited 3DoF cases of the peer: (|tau_1|, |tau_2|) limits [N m] and horizons
[s] (the limited suite's 33 / 26 N m at its horizons, and the harder 30 / 24 N m)."""

FLEXIBLE_NODES = (0.2, 0.01)
"""(H [s], node duration [s]) of the peer on the flexible suite: 20 IRK nodes of 10 ms.
Picked by ``benchmarks/acados_flexible_settings.py`` (``docs/acados_flexible_settings.json``,
3 interleaved repeats): of H in {0.2, 0.4} s x nodes of {5, 10} ms, the grid point whose
runs are ok within the suite's RMS floor (0.5 mm) on both cases with the smallest mean
re-plan call on the slower case. Every point tracks (0.0005 mm with 5 ms nodes, 0.002 mm
with 10 ms, the same at both horizons); 20 x 10 ms re-plans in 0.82 ms (time_tot 0.77),
40 x 5 and 40 x 10 ms in 1.6 ms, 80 x 5 ms in 3.1 ms."""


def flexible_settings(
    problem: TrackingProblem, horizon_s: float, node_dt_s: float
) -> AcadosMPCSettings:
    """The peer's settings on a flexible-arm case: our multi-segment defaults' cost (the
    weights, terminal weight 0.01 s, re-plan 5 ms, the file's torque limits, none on the
    bundled arm) over ``horizon_s`` in nodes of ``node_dt_s``, RK4 or IRK nodes as
    :func:`node_integrator` decides at the start (IRK on both cases)."""
    integrator = node_integrator(problem.robot, problem.q0, node_dt_s)
    return same_cost_as(
        MultiSegmentSettings(), horizon_s=horizon_s, node_dt_s=node_dt_s, integrator=integrator
    )


def suite_cases(suite: str) -> list[tuple[str, Callable[[], TrackingProblem], AcadosMPCSettings]]:
    """(case, problem factory, settings) of the peer's rows of ``benchmark --suite arms``,
    ``--suite limited`` (10 ms nodes, one node of terminal weight, hard bounds) or
    ``--suite flexible`` (:data:`FLEXIBLE_NODES`, :func:`flexible_settings`)."""
    if suite == "arms":
        return [(name, s.build, ARM_SETTINGS) for name, s in arm_suite().items()]
    if suite == "flexible":
        return [
            (name, s.build, flexible_settings(s.build(), *FLEXIBLE_NODES))
            for name, s in suites.flexible_suite().items()
        ]
    out = []
    for (limit_1, limit_2), horizons in LIMITED_CASES:
        for H in horizons:
            settings = AcadosMPCSettings(
                horizon_s=H, terminal_weight_s=0.01, torque_limits={"A1": limit_1, "A2": limit_2}
            )
            case = f"3dof {limit_1:g}/{limit_2:g} H={H:g}"
            out.append((case, lambda: load_benchmark("3dof"), settings))
    return out


def free_dynamics_rate(robot: Robot, q: np.ndarray) -> float:
    """The largest |eigenvalue| of the arm's free dynamics ``x' = (q', q''(q, q', u))`` at
    (q, 0) with the motor torques held [1/s]: Pinocchio's ABA derivatives with the
    spring-damper Jacobians added, ``d q''/dq = d ABA/dq + M^-1 dK`` (likewise for q')."""
    data = robot.model.createData()
    v = np.zeros(robot.nv)
    pin.computeABADerivatives(robot.model, data, q, v, robot.passive_torque(q, v))
    Minv = np.triu(data.Minv) + np.triu(data.Minv, 1).T
    dK, dC = robot.passive_torque_derivatives()
    f = robot.nv
    A = np.block(
        [[np.zeros((f, f)), np.eye(f)], [data.ddq_dq + Minv @ dK, data.ddq_dv + Minv @ dC]]
    )
    return float(np.max(np.abs(np.linalg.eigvals(A))))


def node_integrator(robot: Robot, q: np.ndarray, node_dt_s: float) -> str:
    """ "erk" (RK4) where the arm's free dynamics at q are slow enough for RK4 nodes of
    ``node_dt_s`` (:data:`RK4_NODE_RATE_MAX`), else "irk"."""
    return "erk" if node_dt_s * free_dynamics_rate(robot, q) <= RK4_NODE_RATE_MAX else "irk"


def run_acados(
    problem: TrackingProblem,
    settings: AcadosMPCSettings = ARM_SETTINGS,
    *,
    duration_s: float | None = None,
    dt_s: float = 1e-3,
    progress: Callable[[float], None] | None = None,
    notify: Callable[[str], None] | None = None,
    meta: dict | None = None,
) -> SimulationResult:
    """Simulate the acados peer on a tracking problem with our RK4 plant.

    Args:
        problem: Robot, path and initial state.
        settings: The peer's settings (default :data:`ARM_SETTINGS`).
        duration_s: Simulated time [s]; default the problem's own.
        dt_s: Plant RK4 step [s].
        progress: Callback with the simulated time.
        notify: Called with a note line when the solver is compiled.
        meta: More entries of the result's meta.

    Raises:
        PathError: The problem has no path.
        SettingsError: A bad duration or settings.
        AcadosUnavailableError: acados is missing or unusable here.
    """
    if problem.trajectory is None:
        raise PathError("no path attached", hint="call with_trajectory(...) first")
    if not isinstance(settings, AcadosMPCSettings):
        raise SettingsError("settings", type(settings).__name__, "must be AcadosMPCSettings")
    duration = problem.default_duration_s() if duration_s is None else duration_s
    if not (isinstance(duration, (int, float)) and math.isfinite(duration) and duration > 0):
        raise SettingsError("duration_s", duration, "must be a positive number of seconds")
    controller = AcadosMPC(problem.robot, problem.trajectory, settings, notify=notify)
    result = problem.simulate(
        controller,
        SimulationSettings(duration_s=duration, dt_s=dt_s),
        progress=progress,
        meta=meta,
    )
    result.meta["peer_figures"] = controller.figures()
    return result


def run_acados_case(
    arm: str,
    config: BenchmarkConfig | None = None,
    progress: Callable[[float], None] | None = None,
    terminal_weight_s: float | None = None,
    notify: Callable[[str], None] | None = None,
    **overrides,
) -> SimulationResult:
    """The acados peer on a benchmark arm with the cost of ``config``'s multi-segment
    settings (weights, horizon, re-planning, terminal weight unless given, regularising
    terms, torque limits), on the configuration's plant; ``overrides`` change the peer's
    settings (e.g. ``node_dt_s``)."""
    config = BenchmarkConfig() if config is None else config
    if terminal_weight_s is not None:
        overrides["terminal_weight_s"] = terminal_weight_s
    settings = same_cost_as(config.multisegment, **overrides)
    bench = load_benchmark(arm, config.variant)
    controller = AcadosMPC(bench.robot, bench.trajectory, settings, notify=notify)
    result = bench.simulate(
        controller, config.simulation, progress=progress, **plant_options(config)
    )
    result.meta["peer_figures"] = controller.figures()
    return result
