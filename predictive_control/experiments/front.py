"""The accuracy/speed front: our multi-segment controller against the Crocoddyl and acados
peers.

One process runs every configuration of the controllers on the same arm, plant and cost
(issue 16): ours over (H, K), the Crocoddyl peer over integrator x node duration x FDDP
iterations x horizon (and, optionally, over its two spring-damper actuation models), the
acados peer over its node grids (:mod:`.peers.acados_front`). The runs are
interleaved and repeated (``repeats``): this shared machine's speed drifts by up to 5x, so
solve times are only compared as ratios measured in the same repeat, and every figure is
a median over the repeats. Errors and costs are deterministic (checked: the repeats must
agree).

For each of our configurations the ratios are taken against the fastest peer
configuration that reaches equal or better accuracy (RMS error over [0, 10] s).

:func:`callback_share` measures how much of a peer node is the spring-damper actuation
callback: the same problem solved with the Python actuation model and with its compiled
twin, alternately (their plans are identical, so the difference is the callback).
"""

from __future__ import annotations

import statistics
import time
from collections.abc import Callable, Iterator
from dataclasses import dataclass, field, replace
from typing import Any

import numpy as np

from ..control.multisegment import MultiSegmentSettings
from ..errors import PredictiveControlError, SettingsError
from ..model.dynamics import PartitionedDynamics
from ..problem.basis import TimeBasis
from ..sim.result import SimulationResult
from ..sim.simulator import SimulationSettings, simulate
from .benchmark import BenchmarkConfig, run_case
from .benchmark_arms import load_benchmark
from .peers.acados_front import ACADOS_NODES
from .peers.crocoddyl_settings import ACTUATIONS, INTEGRATORS, CrocoddylMPCSettings

OURS_FRONT = (
    (0.4, 8), (0.4, 8, 1), (0.4, 16), (0.6, 24), (0.8, 24), (0.8, 24, 1), (0.8, 32),
    (1.2, 48), (1.15, 44, 1, "end_average"), (1.2, 46, 1, "end_average"),
    (1.2, 48, 1, "end_average"), (1.2, 60), (1.2, 60, 1),
)  # fmt: skip
"""Our configurations (horizon H [s], segments K[, polynomial order of the reference
fit[, linearisation]]): 25 ms segments over 0.4-1.2 s, and the segment lengths that reach
the acados grids' accuracy in fewer segments or more (on the 3DoF arm the error follows
the segment length: H 0.8 s / K 24 tracks at 0.729 mm, below acados 80 x 10 ms; H 1.2 s
/ K 58-60 at 0.532-0.534 mm, below 120 x 10 ms). Without an order: the settings' basis
(poly2 by default); without a linearisation the settings' ("previous_plan").

With order 1 the segments' reference fit r_d(t) ~ a + b t has one basis function fewer
(N = nz + 2 states in the flows instead of nz + 3): on segments of 20-33 ms the fit's
error is far below the tracking error (3DoF arm, H 1.2 s / K 48: 0.5472 mm with poly1 and
with poly2), in 0.97-0.98x the time (``docs/front_acados.json``). With "end_average"
(each segment linearised at the mean of the previous plan's states at its ends) H 1.2 s
tracks at 0.533 mm with K 46 and 0.530 mm with K 48 (0.547 mm at K 48 with
"previous_plan"), H 1.15 s / K 44 at 0.534 mm; at H 0.4 s / K 8 and 0.8 s / K 24 it is the
less accurate (3.579 and 0.735 mm against 3.521 and 0.729), so it is only in the front
near 1.2 s. (Near 1.2 s the error is not monotone in H or K: 0.538 mm at H 1.2 s / K 44,
0.553 at H 1.25 s / K 46, so these points are measured picks, not a trend.)"""
PEER_INTEGRATORS = ("euler", "rk4")
PEER_NODE_DTS_S = (0.01, 0.005)
PEER_ITERATIONS = (1, 3)
PEER_HORIZONS_S = (0.4, 0.8)
OURS = "vpc-multisegment"
PEER = "crocoddyl-fddp"
PEERS = ("crocoddyl", "acados")
"""The peers a front may run."""


@dataclass(frozen=True)
class FrontConfig:
    """What the front runs.

    Attributes:
        arm: Benchmark arm ("3dof" or "4dof").
        ours: Our configurations: (H [s], K), optionally with the polynomial order of the
            basis and then the linearisation (:data:`OURS_FRONT`).
        peer_integrators, peer_node_dts_s, peer_iterations, peer_horizons_s: The peer's
            grid (all combinations).
        peer_actuations: Spring-damper actuation models of the peer ("native" is the
            compiled one, the fastest; "python" the Python callback).
        peers: The peers to run ("crocoddyl", "acados").
        acados_nodes: (H [s], node duration [s]) of the acados configurations.
        repeats: Interleaved repeats of the whole set (medians over them).
        duration_s: Simulated time per run [s] (the benchmark's 10 s).
        multisegment: Our base settings (H and K are replaced; the weights, re-planning
            interval and terminal weight are shared with the peer: the same cost).
    """

    arm: str = "3dof"
    ours: tuple[tuple, ...] = OURS_FRONT
    peer_integrators: tuple[str, ...] = PEER_INTEGRATORS
    peer_node_dts_s: tuple[float, ...] = PEER_NODE_DTS_S
    peer_iterations: tuple[int, ...] = PEER_ITERATIONS
    peer_horizons_s: tuple[float, ...] = PEER_HORIZONS_S
    peer_actuations: tuple[str, ...] = ("native", "python")
    peers: tuple[str, ...] = ("crocoddyl",)
    acados_nodes: tuple[tuple[float, float], ...] = ACADOS_NODES
    repeats: int = 3
    duration_s: float = 10.0
    multisegment: MultiSegmentSettings = field(default_factory=MultiSegmentSettings)

    def __post_init__(self) -> None:
        for entry in self.ours:
            if not 2 <= len(entry) <= 4 or not entry[0] > 0 or int(entry[1]) < 1:
                raise SettingsError(
                    "ours", entry, "write (H [s] > 0, K >= 1[, basis order[, linearisation]])"
                )
        if not (isinstance(self.repeats, int) and self.repeats >= 1):
            raise SettingsError("repeats", self.repeats, "must be an integer >= 1")
        if not self.duration_s > 0:
            raise SettingsError("duration_s", self.duration_s, "must be positive")
        for name, allowed in (
            ("peer_integrators", INTEGRATORS),
            ("peer_actuations", ACTUATIONS),
            ("peers", PEERS),
        ):
            for value in getattr(self, name):
                if value not in allowed:
                    raise SettingsError(name, value, f"use values of {allowed}")

    def peer_settings(self) -> list[CrocoddylMPCSettings]:
        """Every peer configuration, with the multi-segment controller's cost."""
        st = self.multisegment
        out = []
        for actuation in self.peer_actuations:
            for integrator in self.peer_integrators:
                for horizon in self.peer_horizons_s:
                    for dt in self.peer_node_dts_s:
                        for iterations in self.peer_iterations:
                            out.append(
                                CrocoddylMPCSettings(
                                    w_r=st.w_r,
                                    w_tau=st.w_tau,
                                    horizon_s=horizon,
                                    node_dt_s=dt,
                                    replan_interval_s=st.dt_apply_s,
                                    iterations=iterations,
                                    terminal_weight_s=st.terminal_weight_s,
                                    integrator=integrator,
                                    actuation=actuation,
                                )
                            )
        return out

    def our_settings(self) -> list[MultiSegmentSettings]:
        """Every configuration of ours."""
        out = []
        for horizon_s, segments, *more in self.ours:
            st = replace(self.multisegment, horizon_s=horizon_s, segments=segments)
            if more:
                st = replace(st, basis=TimeBasis(kind="polynomial", order=int(more[0])))
            if len(more) > 1:
                st = replace(st, linearisation=more[1])
            out.append(st)
        return out


def quick_config() -> FrontConfig:
    """A short smoke run: one configuration of each kind per controller, 0.3 s, 1 repeat."""
    return FrontConfig(
        ours=((0.4, 8),),
        peer_integrators=("euler",),
        peer_node_dts_s=(0.01,),
        peer_iterations=(1,),
        peer_horizons_s=(0.4,),
        peer_actuations=("python",),
        repeats=1,
        duration_s=0.3,
    )


def our_label(st: MultiSegmentSettings) -> str:
    """e.g. "vpc-multisegment H 0.4 s, K 16" (the defaults), "... K 46, poly1, end_average"
    (what differs from them)."""
    default = MultiSegmentSettings()
    basis = "" if st.basis == default.basis else f", {st.basis.describe()}"
    linearisation = "" if st.linearisation == default.linearisation else f", {st.linearisation}"
    return f"{OURS} H {st.horizon_s:g} s, K {st.segments}{basis}{linearisation}"


def peer_label(st: CrocoddylMPCSettings) -> str:
    """e.g. "crocoddyl-fddp rk4 40 x 10 ms, 1 it, native"."""
    return f"{PEER} {st.describe()}, {st.actuation}"


def _run_ours(config: FrontConfig, st: MultiSegmentSettings, progress) -> SimulationResult:
    bench_config = BenchmarkConfig(arms=(config.arm,), methods=(OURS,), multisegment=st)
    return run_case(config.arm, OURS, bench_config, progress, duration_s=config.duration_s)


def _run_peer(config: FrontConfig, st: CrocoddylMPCSettings, progress) -> SimulationResult:
    from .peers.crocoddyl_mpc import CrocoddylMPC

    bench = load_benchmark(config.arm)
    controller = CrocoddylMPC(bench.robot, bench.trajectory, st)
    meta = {"arm": config.arm, "method": PEER, "w_r": st.w_r, "w_tau": st.w_tau}
    return simulate(
        PartitionedDynamics(bench.robot),
        controller,
        bench.trajectory,
        bench.q0,
        settings=SimulationSettings(duration_s=config.duration_s),
        progress=progress,
        meta=meta,
    )


def _cases(
    config: FrontConfig, notify: Callable[[str], None] | None = None
) -> Iterator[tuple[str, dict[str, Any], Callable]]:
    for st in config.our_settings():
        settings = {"horizon_s": st.horizon_s, "segments": st.segments,
                    "basis": st.basis.describe(), "linearisation": st.linearisation}  # fmt: skip
        yield (
            our_label(st),
            {"controller": OURS, **settings},
            lambda p, st=st: _run_ours(config, st, p),
        )
    if "acados" in config.peers:
        from .peers.acados_front import acados_cases

        yield from acados_cases(config, notify)
    for st in config.peer_settings() if "crocoddyl" in config.peers else ():
        settings = {
            "horizon_s": st.horizon_s,
            "integrator": st.integrator,
            "node_dt_s": st.node_dt_s,
            "n_nodes": st.n_nodes,
            "iterations": st.iterations,
            "actuation": st.actuation,
        }
        yield (
            peer_label(st),
            {"controller": PEER, **settings},
            lambda p, st=st: _run_peer(config, st, p),
        )


def run_front(
    config: FrontConfig = FrontConfig(),
    on_run: Callable[[str, int, dict[str, Any]], None] | None = None,
    progress_factory: Callable[[str], Callable[[float], None]] | None = None,
    notify: Callable[[str], None] | None = None,
) -> list[dict[str, Any]]:
    """Run every configuration ``repeats`` times, interleaved; one row per configuration.

    Row keys: ``label``, ``controller`` and its settings, ``status``, ``rms_error_m``,
    ``max_error_m``, ``achieved_cost`` (J), ``t_opt_mean_s`` / ``t_opt_max_s`` /
    ``t_opt_median_s`` (medians over the repeats of each run's figure) and per repeat
    ``runs`` (mean / max t_opt, t_sim; an acados run also its ``acados_time_tot_*_s``,
    whose medians the row has too). ``notify`` is called with note lines (acados
    compiling a solver).

    Raises:
        PeerUnavailableError: Crocoddyl (or the compiled actuation) is unusable here.
        PredictiveControlError: Repeats disagree on the error (a non-deterministic run).
    """
    cases = list(_cases(config, notify))
    rows: dict[str, dict[str, Any]] = {}
    for repeat in range(config.repeats):
        for label, settings, run in cases:
            progress = (
                progress_factory(f"{repeat + 1}/{config.repeats} {label}")
                if (progress_factory)
                else None
            )
            result = run(progress)
            summary = result.summary()
            run_figures = {
                "t_opt_mean_s": summary["t_opt_mean_s"],
                "t_opt_median_s": summary["t_opt_median_s"],
                "t_opt_max_s": summary["t_opt_max_s"],
                "t_sim_s": summary["t_sim_s"],
                **_acados_times(result.meta.get("peer_figures") or {}),
            }
            row = rows.setdefault(
                label,
                {
                    "label": label,
                    **settings,
                    "status": summary["status"],
                    "rms_error_m": summary["rms_error_m"],
                    "max_error_m": summary["max_error_m"],
                    "achieved_cost": summary.get("achieved_cost"),
                    "max_abs_torque_Nm": summary["max_abs_torque_Nm"],
                    "runs": [],
                },
            )
            if summary["rms_error_m"] != row["rms_error_m"]:
                raise PredictiveControlError(
                    f"{label}: repeat {repeat + 1} gave RMS {summary['rms_error_m']} m, "
                    f"repeat 1 {row['rms_error_m']} m; the runs are not deterministic"
                )
            row["runs"].append(run_figures)
            if on_run is not None:
                on_run(label, repeat, row)
    out = []
    for row in rows.values():
        for key in row["runs"][0]:
            values = [r[key] for r in row["runs"] if r.get(key) is not None]
            row[key] = statistics.median(values) if values else None
        out.append(row)
    return out


def _acados_times(figures: dict[str, Any]) -> dict[str, float]:
    """acados' own solve times of a run (``time_tot`` mean / median / max) [s]."""
    return {k: v for k, v in figures.items() if k.startswith("acados_time_tot")}


def _ok(row: dict[str, Any]) -> bool:
    return row["status"] == "ok" and row["rms_error_m"] is not None


def front_ratios(
    rows: list[dict[str, Any]], actuation: str | None = None, peer: str | None = None
) -> list[dict[str, Any]]:
    """For each of our rows: the fastest peer row with RMS <= ours, and ours / peer.

    The time ratios are medians over the repeats of the ratio within each repeat (both
    measured in the same pass over the configurations). ``actuation`` restricts the
    peer rows to one actuation model (None: all); ``peer`` to one peer's method name
    (e.g. "acados-rti"; None: every peer).

    Returns:
        One dict per row of ours: ``ours``, ``peer`` (label or None when no peer
        configuration is as accurate), ``ratio_rms``, ``ratio_max``, ``ratio_J``,
        ``ratio_t_mean`` (median, with ``ratio_t_mean_range``), ``ratio_t_max``.
    """
    peers = _peer_rows(rows, actuation, peer)
    out = []
    for mine in (r for r in rows if r["controller"] == OURS and _ok(r)):
        good = [p for p in peers if p["rms_error_m"] <= mine["rms_error_m"]]
        best = min(good, key=lambda p: p["t_opt_mean_s"]) if good else None
        out.append(_pair(mine, best))
    return out


def peer_front_ratios(
    rows: list[dict[str, Any]], actuation: str | None = None, peer: str | None = None
) -> list[dict[str, Any]]:
    """The other way round (the view of issue 22's floors): for each peer row, the fastest
    of our rows with RMS <= the peer's, and ours / peer (ratios as :func:`front_ratios`;
    ``ours`` None when none of ours is as accurate).

    Returns:
        One dict per peer row, with the keys of :func:`front_ratios`.
    """
    ours = [r for r in rows if r["controller"] == OURS and _ok(r)]
    out = []
    for theirs in _peer_rows(rows, actuation, peer):
        good = [m for m in ours if m["rms_error_m"] <= theirs["rms_error_m"]]
        best = min(good, key=lambda m: m["t_opt_mean_s"]) if good else None
        out.append(_pair(best, theirs))
    return out


def _peer_rows(rows, actuation, peer) -> list[dict[str, Any]]:
    return [
        r
        for r in rows
        if r["controller"] != OURS
        and peer in (None, r["controller"])
        and _ok(r)
        and actuation in (None, r.get("actuation"))
    ]


def _pair(mine: dict[str, Any] | None, theirs: dict[str, Any] | None) -> dict[str, Any]:
    """ours / peer of two rows (times: medians over the repeats of the ratio within each
    repeat); only the labels when one of them is None."""
    entry: dict[str, Any] = {
        "ours": None if mine is None else mine["label"],
        "peer": None if theirs is None else theirs["label"],
    }
    if mine is None or theirs is None:
        return entry
    per_repeat = [
        a["t_opt_mean_s"] / b["t_opt_mean_s"] for a, b in zip(mine["runs"], theirs["runs"])
    ]
    per_repeat_max = [
        a["t_opt_max_s"] / b["t_opt_max_s"] for a, b in zip(mine["runs"], theirs["runs"])
    ]
    entry.update(
        ratio_rms=mine["rms_error_m"] / theirs["rms_error_m"],
        ratio_max=mine["max_error_m"] / theirs["max_error_m"],
        ratio_J=mine["achieved_cost"] / theirs["achieved_cost"],
        ratio_t_mean=statistics.median(per_repeat),
        ratio_t_mean_range=[min(per_repeat), max(per_repeat)],
        ratio_t_max=statistics.median(per_repeat_max),
    )
    return entry


def callback_share(
    arm: str = "3dof",
    integrators: tuple[str, ...] = PEER_INTEGRATORS,
    node_dts_s: tuple[float, ...] = PEER_NODE_DTS_S,
    horizon_s: float = 0.4,
    repeats: int = 200,
    t_s: float = 2.5,
) -> list[dict[str, Any]]:
    """The Python actuation callback's share of a peer node, per integrator and node dt.

    The same OCP (the benchmark's cost, references of the path at ``t_s``, the plan from
    a converged solve as the guess) is solved with one FDDP iteration ``repeats`` times
    with the Python actuation model and with the compiled one, alternately. Both give the
    same plan, so ``1 - t_native / t_python`` is the share of the node's time spent in the
    callback (its calls through Boost.Python and its numpy work). The Python ``calc`` /
    ``calcDiff`` calls per node are counted too.

    Returns:
        One dict per (integrator, node dt): times per node and iteration [s] of both, the
        share, and the callback calls per node.

    Raises:
        PeerUnavailableError: Crocoddyl or the compiled actuation is unusable here.
    """
    from .peers.crocoddyl_problem import CrocoddylProblem, PassiveSpringDamperActuation
    from .peers.native_actuation import load_native_actuation

    load_native_actuation()
    bench = load_benchmark(arm)
    out = []
    for integrator in integrators:
        for dt in node_dts_s:
            base = CrocoddylMPCSettings(
                horizon_s=horizon_s, node_dt_s=dt, integrator=integrator, terminal_weight_s=0.01
            )
            problems = {
                a: CrocoddylProblem(bench.robot, bench.trajectory.axes, replace(base, actuation=a))
                for a in ACTUATIONS
            }
            offsets = (np.arange(base.n_nodes + 1) + (0.0 if integrator == "euler" else 0.5)) * dt
            offsets[-1] = horizon_s
            refs = np.zeros((base.n_nodes + 1, 3))
            refs[:, list(bench.trajectory.axes)] = bench.trajectory.position(t_s + offsets)
            x0 = np.concatenate([bench.q0, np.zeros(bench.robot.nv)])
            guess = None
            for ocp in problems.values():
                ocp.set_references(refs)
                xs = [x0] * (base.n_nodes + 1)
                us = [np.zeros(bench.robot.n_actuators)] * base.n_nodes
                xs_, us_, _ = ocp.solve(x0, xs, us, 100)
                guess = guess or (list(xs_), list(us_))
            times = {a: [] for a in ACTUATIONS}
            for _ in range(repeats):
                for a, ocp in problems.items():
                    start = time.perf_counter()
                    ocp.solve(x0, guess[0], guess[1], 1)
                    times[a].append(time.perf_counter() - start)
            calls = _count_calls(PassiveSpringDamperActuation, problems["python"], guess)
            t_py = statistics.median(times["python"]) / base.n_nodes
            t_cpp = statistics.median(times["native"]) / base.n_nodes
            out.append(
                {
                    "integrator": integrator,
                    "node_dt_s": dt,
                    "n_nodes": base.n_nodes,
                    "t_node_python_s": t_py,
                    "t_node_native_s": t_cpp,
                    "callback_share": 1.0 - t_cpp / t_py,
                    "calc_calls_per_node": calls[0] / base.n_nodes,
                    "calcdiff_calls_per_node": calls[1] / base.n_nodes,
                }
            )
    return out


def _count_calls(cls, ocp, guess) -> tuple[int, int]:
    """(calc, calcDiff) calls of the Python actuation in one FDDP iteration."""
    counts = [0, 0]
    calc, calc_diff = cls.calc, cls.calcDiff

    def counted_calc(self, data, x, u=None):
        counts[0] += 1
        return calc(self, data, x, u)

    def counted_diff(self, data, x, u=None):
        counts[1] += 1
        return calc_diff(self, data, x, u)

    cls.calc, cls.calcDiff = counted_calc, counted_diff
    try:
        ocp.solve(ocp.problem.x0, guess[0], guess[1], 1)
    finally:
        cls.calc, cls.calcDiff = calc, calc_diff
    return counts[0], counts[1]
