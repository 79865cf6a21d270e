"""The benchmark runs: paper Tables 4 and 5 reproduced, and our methods beside them.

:func:`run_benchmark` simulates every (arm, method) pair and returns summary rows with the
paper's figures beside ours. Each paper figure is compared in the window that reproduces
it (``docs/benchmark-spec.md``): the predictive method over [0, 7] s, the modified CTC over
[0, 10] s.
"""

from __future__ import annotations

import platform
from collections.abc import Callable, Iterable
from dataclasses import dataclass, field, replace
from typing import Any

from ..control.multisegment import MultiSegmentSettings
from ..control.paper import PredictiveSettings
from ..errors import SettingsError
from ..sim.noise import MeasurementNoise
from ..sim.plants import PlantSpec
from ..sim.result import SimulationResult
from ..sim.simulator import SimulationSettings
from . import registry
from .benchmark_arms import ARMS, load_benchmark
from .scenario import Scenario, TrackingProblem

METHODS = tuple(registry.METHODS)
"""Method names (the registry's): the paper's controller, ours, and the two
servo-constraint baselines."""

ERROR_KEYS = ("rms_error_m", "max_error_m", "rms_error_7s_m", "max_error_7s_m")

PAPER = {
    ("3dof", "vpc-paper"): {
        "rms_error_m": 0.0191,
        "max_error_m": 0.0493,
        "window": "7s",
        "t_opt_mean_s": 0.00091,
        "t_opt_max_s": 0.00385,
        "t_sim_s": 3.554,
    },
    ("3dof", "ctc-modified"): {"rms_error_m": 0.0916, "max_error_m": 0.2841, "window": "10s"},
    ("3dof", "ctc-original"): {"status": "diverged"},
    ("4dof", "vpc-paper"): {
        "rms_error_m": 0.0031,
        "max_error_m": 0.0075,
        "window": "7s",
        "t_opt_mean_s": 0.00111,
        "t_opt_max_s": 0.00340,
        "t_sim_s": 4.937,
    },
}
"""The paper's figures (Table 4, Sec. 3.4, Table 5) by (arm, method)."""

DEFAULT_PLANT_META = PlantSpec().describe()
"""The meta of the default plant (rows say the plant only when it differs)."""


@dataclass(frozen=True)
class BenchmarkConfig:
    """What to run.

    Attributes:
        arms: Arms to run ("3dof", "4dof").
        methods: Methods to run (see :data:`METHODS`).
        paper: Settings of the paper's controller.
        multisegment: Settings of the multi-segment controller.
        simulation: Plant settings.
        variant: Benchmark variant ("ccw" default, "cw" alternative).
        plant: Plant engine and model error (default: the RK4 plant on the arm itself).
        noise: Measurement noise of the controller's state (default none).
    """

    arms: tuple[str, ...] = ARMS
    methods: tuple[str, ...] = METHODS
    paper: PredictiveSettings = field(default_factory=PredictiveSettings)
    multisegment: MultiSegmentSettings = field(default_factory=MultiSegmentSettings)
    simulation: SimulationSettings = field(default_factory=SimulationSettings)
    variant: str = "ccw"
    plant: PlantSpec = field(default_factory=PlantSpec)
    noise: MeasurementNoise = field(default_factory=MeasurementNoise)

    def __post_init__(self) -> None:
        for arm in self.arms:
            if arm not in ARMS:
                raise SettingsError("arm", arm, f"use one of {ARMS}")
        for method in self.methods:
            if method not in METHODS:
                raise SettingsError("method", method, f"use one of {METHODS}")


def applicable(arm: str, method: str) -> bool:
    """The modified CTC is defined for the 3DoF arm only (its G3 output)."""
    return not (method == "ctc-modified" and arm != "3dof")


def method_settings(method: str, config: BenchmarkConfig):
    """The configuration's settings of a method (None for the baselines)."""
    settings_type = registry.method(method).settings_type
    if settings_type is None:
        return None
    for candidate in (config.paper, config.multisegment):
        if isinstance(candidate, settings_type):
            return candidate
    raise SettingsError("method", method, "the benchmark configuration has no settings for it")


def run_case(
    arm: str,
    method: str,
    config: BenchmarkConfig = BenchmarkConfig(),
    progress: Callable[[float], None] | None = None,
    duration_s: float | None = None,
) -> SimulationResult:
    """Simulate one (arm, method) pair of the benchmark.

    The simulated time is ``duration_s`` if given, else ``config.simulation.duration_s``
    (10 s by default, the benchmark's window).
    """
    problem = load_benchmark(arm, config.variant)
    meta = {
        "variant": config.variant,
        "coordinates": "joint (relative) angles, linearised in the deviation from q_s",
    }
    sim = config.simulation if duration_s is None else replace(
        config.simulation, duration_s=duration_s
    )  # fmt: skip
    return _simulate(problem, method, config, sim, progress, meta)


def run_scenario(
    scenario: Scenario,
    method: str,
    config: BenchmarkConfig = BenchmarkConfig(),
    progress: Callable[[float], None] | None = None,
    duration_s: float | None = None,
) -> SimulationResult:
    """Simulate any scenario (robot, path, start) with a method and the configuration's
    settings, plant and noise (``config.arms`` and ``config.variant`` are not used).

    The simulated time is ``duration_s`` if given, else the scenario's own (its
    ``duration_s``, or its path's duration + 2 s).
    """
    problem = scenario.build()
    duration = problem.default_duration_s() if duration_s is None else duration_s
    sim = replace(config.simulation, duration_s=duration)
    meta = {"scenario": scenario.label}
    return _simulate(problem, method, config, sim, progress, meta)


def _simulate(
    problem: TrackingProblem,
    method: str,
    config: BenchmarkConfig,
    sim: SimulationSettings,
    progress: Callable[[float], None] | None,
    meta: dict[str, Any],
) -> SimulationResult:
    """One closed loop of ``method`` on ``problem`` with the configuration's settings."""
    settings = method_settings(method, config)
    controller = registry.make_controller(method, problem, settings, sim.dt_s)
    meta = {"method": method, "settings": registry.settings_dict(settings), **meta}
    if settings is None:  # the baselines: the paper's weights give their cost J
        meta.update({"w_r": config.paper.w_r, "w_tau": config.paper.w_tau})
    return problem.simulate(controller, sim, progress=progress, meta=meta, **plant_options(config))


def run_peer_case(
    arm: str,
    config: BenchmarkConfig = BenchmarkConfig(),
    progress: Callable[[float], None] | None = None,
    terminal_weight_s: float | None = None,
) -> SimulationResult:
    """Simulate the Crocoddyl peer on a benchmark arm with the same cost as the
    multi-segment settings of ``config`` (weights, horizon, re-planning interval and
    terminal weight, unless ``terminal_weight_s`` is given), on the configuration's plant.

    Raises:
        PeerUnavailableError: Crocoddyl is missing or paired with a bad Pinocchio.
    """
    from ..model.dynamics import PartitionedDynamics
    from ..sim.simulator import simulate
    from .peers import CrocoddylMPC
    from .peers.crocoddyl_settings import same_cost_as

    extra = {} if terminal_weight_s is None else {"terminal_weight_s": terminal_weight_s}
    settings = same_cost_as(config.multisegment, **extra)
    bench = load_benchmark(arm, config.variant)
    controller = CrocoddylMPC(bench.robot, bench.trajectory, settings)
    meta = {
        "arm": arm,
        "method": controller.name,
        "robot": bench.robot.name,
        "w_r": settings.w_r,
        "w_tau": settings.w_tau,
        "settings": dict(settings.__dict__),
    }
    return simulate(
        PartitionedDynamics(bench.robot), controller, bench.trajectory, bench.q0,
        settings=config.simulation, progress=progress, meta=meta, **plant_options(config),
    )  # fmt: skip


def plant_options(config: BenchmarkConfig) -> dict[str, Any]:
    """The plant and noise keywords of :func:`~predictive_control.sim.simulator.simulate`."""
    return {
        "plant": config.plant.engine,
        "plant_robot": config.plant.robot_file,
        "plant_scale": config.plant.scale,
        "noise_q": config.noise.q_std_rad,
        "noise_v": config.noise.v_std_rad_s,
        "seed": config.noise.seed,
    }


def benchmark_row(result: SimulationResult) -> dict[str, Any]:
    """The summary row of a result with the paper's figures and our/paper ratios."""
    row = result.summary()
    plant = result.meta.get("plant")
    if plant is not None and plant != DEFAULT_PLANT_META:
        row["plant"] = plant
    if "noise" in result.meta:
        row["noise"] = result.meta["noise"]
    paper = PAPER.get((row["arm"], row["method"]))
    row["paper"] = paper
    if paper and "rms_error_m" in paper:
        suffix = "_7s" if paper["window"] == "7s" else ""
        ours_rms, ours_max = row[f"rms_error{suffix}_m"], row[f"max_error{suffix}_m"]
        row["paper_window"] = "[0, 7] s" if suffix else "[0, 10] s"
        if ours_rms is not None and row["status"] == "ok":
            row["ratio_rms"] = ours_rms / paper["rms_error_m"]
            row["ratio_max"] = ours_max / paper["max_error_m"]
    return row


def run_benchmark(
    config: BenchmarkConfig = BenchmarkConfig(),
    on_row: Callable[[dict[str, Any], SimulationResult], None] | None = None,
    progress_factory: Callable[[str], Callable[[float], None]] | None = None,
) -> list[dict[str, Any]]:
    """Run every applicable (arm, method) pair; rows are reported as they finish."""
    rows = []
    for arm, method in cases(config):
        progress = progress_factory(f"{arm} {method}") if progress_factory else None
        result = run_case(arm, method, config, progress)
        row = benchmark_row(result)
        rows.append(row)
        if on_row is not None:
            on_row(row, result)
        if result.status == "interrupted":
            raise KeyboardInterrupt
    return rows


def cases(config: BenchmarkConfig) -> Iterable[tuple[str, str]]:
    """The (arm, method) pairs a configuration runs."""
    return [(a, m) for a in config.arms for m in config.methods if applicable(a, m)]


def machine_description(plant: PlantSpec | None = None) -> dict[str, str]:
    """Where the figures were measured (with the MuJoCo version when it is the plant)."""
    import numpy
    import pinocchio
    import scipy

    machine = {
        "python": platform.python_version(),
        "machine": platform.machine(),
        "processor": platform.processor() or platform.machine(),
        "system": f"{platform.system()} {platform.release()}",
        "numpy": numpy.__version__,
        "scipy": scipy.__version__,
        "pinocchio": pinocchio.__version__,
    }
    if plant is not None and plant.engine == "mujoco":
        from ..sim.mujoco_plant import import_mujoco

        machine["mujoco"] = import_mujoco().__version__
    return machine


def format_table(rows: list[dict[str, Any]]) -> str:
    """The benchmark rows as a fixed-width text table (errors in mm, times in ms / s)."""

    def mm(x):
        return "   -   " if x is None else f"{1000 * x:7.2f}"

    header = (
        f"{'arm':4} {'method':17} {'RMS10':>7} {'max10':>7} {'RMS7':>7} {'max7':>7} "
        f"{'max|tau| [Nm]':>15} {'t_opt mean/max [ms]':>19} {'t_sim[s]':>8} {'J':>8} "
        f"{'status':>9}  paper (window): RMS / max [mm], ratio ours/paper"
    )
    lines = [header, "-" * len(header)]
    for r in rows:
        tau = (
            "/".join(f"{x:.1f}" for x in r["max_abs_torque_Nm"]) if r["max_abs_torque_Nm"] else "-"
        )
        t_opt = (
            f"{1000 * r['t_opt_mean_s']:.3f}/{1000 * r['t_opt_max_s']:.2f}"
            if r.get("t_opt_mean_s") is not None
            else "-"
        )
        J = (
            f"{r['achieved_cost']:.0f}"
            if r.get("achieved_cost") is not None and r["status"] == "ok"
            else "-"
        )
        status = r["status"]
        if status == "skipped":
            lines.append(f"{r['arm']:4} {r['method']:17} skipped: {r.get('message', '')}")
            continue
        if status == "diverged":
            status = f"div@{r['diverged_at_s']:.2f}s"
        paper = r.get("paper") or {}
        if "rms_error_m" in paper:
            ref = (
                f"{r['paper_window']}: {1000 * paper['rms_error_m']:.1f} / "
                f"{1000 * paper['max_error_m']:.1f}"
            )
            if "ratio_rms" in r:
                ref += f", ratio {r['ratio_rms']:.3f} / {r['ratio_max']:.3f}"
            if "t_opt_mean_s" in paper:
                ref += (
                    f"; t_opt {1000 * paper['t_opt_mean_s']:.2f}/{1000 * paper['t_opt_max_s']:.2f}"
                    f" ms, t_sim {paper['t_sim_s']:.2f} s"
                )
        elif paper.get("status"):
            ref = f"paper: {paper['status']}"
        else:
            ref = ""
        ok = r["status"] == "ok"
        errs = [r[k] if ok else None for k in ERROR_KEYS]
        if not ok:
            tau = "-"
        lines.append(
            f"{r['arm']:4} {r['method']:17} {mm(errs[0])} {mm(errs[1])} "
            f"{mm(errs[2])} {mm(errs[3])} {tau:>15} {t_opt:>19} "
            f"{r['t_sim_s']:8.2f} {J:>8} {status:>9}  {ref}"
        )
    lines.append(
        "RMS10/max10: |E_r| over [0, 10] s; RMS7/max7: over [0, 7] s; errors in mm; "
        "J: closed-loop cost int(w_r^2 |E_r|^2 + w_tau^2 |tau|^2) dt over [0, 10] s; "
        "diverged rows show no errors (the JSON keeps the partial run's figures)."
    )
    return "\n".join(lines)
