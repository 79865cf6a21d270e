"""The acados peer's configurations of the accuracy/speed front (``benchmark --peer acados
--front``, :mod:`~predictive_control.experiments.front`).

The grid is the issue's: 40 x 10 ms, 80 x 5 ms, 80 x 10 ms and 120 x 10 ms RK4 nodes
(H = 0.4, 0.4, 0.8, 1.2 s), one SQP-RTI iteration per 5 ms re-plan, each with the cost of
the front's multi-segment settings (weights, re-planning, terminal weight). A row's
``t_opt`` is the wall time of the whole re-plan call; acados' own ``time_tot`` is kept
beside it (``acados_time_tot_mean_s`` and the other figures of
:meth:`~.acados_mpc.AcadosMPC.figures`, per repeat and as medians).
"""

from __future__ import annotations

from collections.abc import Callable, Iterator
from typing import Any

from ...sim.result import SimulationResult
from ...sim.simulator import SimulationSettings
from ..benchmark_arms import load_benchmark
from .acados_settings import AcadosMPCSettings, same_cost_as

ACADOS_NODES = ((0.4, 0.01), (0.4, 0.005), (0.8, 0.01), (1.2, 0.01))
"""(horizon H [s], node duration [s]) of the front's acados configurations."""
PEER = "acados-rti"


def acados_front_settings(front) -> list[AcadosMPCSettings]:
    """Every acados configuration of a front (a
    :class:`~predictive_control.experiments.front.FrontConfig`)."""
    return [
        same_cost_as(front.multisegment, horizon_s=h, node_dt_s=dt) for h, dt in front.acados_nodes
    ]


def acados_label(settings: AcadosMPCSettings) -> str:
    """e.g. "acados-rti erk 40 x 10 ms, 1 it"."""
    return f"{PEER} {settings.describe()}"


def run_acados_front_case(
    front,
    settings: AcadosMPCSettings,
    progress: Callable[[float], None] | None,
    notify: Callable[[str], None] | None = None,
) -> SimulationResult:
    """One closed loop of the acados peer on the front's arm (its figures in the meta)."""
    from .acados_mpc import AcadosMPC

    bench = load_benchmark(front.arm)
    controller = AcadosMPC(bench.robot, bench.trajectory, settings, notify=notify)
    result = bench.simulate(
        controller, SimulationSettings(duration_s=front.duration_s), progress=progress
    )
    result.meta["peer_figures"] = controller.figures()
    return result


def acados_cases(
    front, notify: Callable[[str], None] | None = None
) -> Iterator[tuple[str, dict[str, Any], Callable]]:
    """(label, settings row, run(progress) -> result) of every acados configuration."""
    for st in acados_front_settings(front):
        settings = {
            "horizon_s": st.horizon_s,
            "integrator": st.integrator,
            "node_dt_s": st.node_dt_s,
            "n_nodes": st.n_nodes,
            "iterations": st.iterations,
        }
        yield (
            acados_label(st),
            {"controller": PEER, **settings},
            lambda p, st=st: run_acados_front_case(front, st, p, notify),
        )
