"""``benchmark --robustness``: the benchmark under model error, noise and delay.

Each predictive controller (and the Crocoddyl peer where it is importable) tracks the
benchmark path while the plant differs from the controller's model. The cases
(:data:`CASES`) are the nominal plant, the passive springs' stiffness -/+ 20 %, their
damping -/+ 50 %, the tip mass -/+ 20 % (link ``tip``, the payload of both benchmark arms)
encoder-like measurement noise (1e-4 rad, 1e-2 rad/s) and a computation delay of one
and of two re-planning intervals (each plan applied 5 or 10 ms after its measurement,
planned from the state predicted over the delay). Every case runs
on the engine of the configuration's plant (``--plant mujoco``: an engine independent of
the controller's). The table gives RMS / max |E_r| over [0, 10] s and their ratios to the
method's nominal row.
"""

from __future__ import annotations

from collections.abc import Callable, Iterator
from dataclasses import dataclass, field, replace
from typing import Any

from ..model.model_error import ModelScale
from ..sim.noise import MeasurementNoise
from ..sim.result import SimulationResult
from .benchmark import BenchmarkConfig, benchmark_row, run_case, run_peer_case

ENCODER_NOISE = MeasurementNoise(q_std_rad=1e-4, v_std_rad_s=1e-2, seed=0)
"""Encoder-like measurement noise of the noisy row (issue 15)."""
ROBUSTNESS_METHODS = ("vpc-paper", "vpc-multisegment")
"""Our controllers in the table (the peer is added when importable)."""
PEER_METHOD = "crocoddyl-fddp"


@dataclass(frozen=True)
class RobustnessCase:
    """One row kind of the table.

    Attributes:
        label: Row label.
        scale: Model error of the plant (on top of the configuration's plant).
        noise: Measurement noise, or None for the configuration's.
        delay_s: Computation delay of the controllers [s] (the peer's too).
        pending: Why the case is not run yet (empty: it runs).
    """

    label: str
    scale: ModelScale = field(default_factory=ModelScale)
    noise: MeasurementNoise | None = None
    delay_s: float = 0.0
    pending: str = ""


CASES = (
    RobustnessCase("nominal"),
    RobustnessCase("stiffness -20 %", ModelScale(stiffness=0.8)),
    RobustnessCase("stiffness +20 %", ModelScale(stiffness=1.2)),
    RobustnessCase("damping -50 %", ModelScale(damping=0.5)),
    RobustnessCase("damping +50 %", ModelScale(damping=1.5)),
    RobustnessCase("tip mass -20 %", ModelScale(link_mass=(("tip", 0.8),))),
    RobustnessCase("tip mass +20 %", ModelScale(link_mass=(("tip", 1.2),))),
    RobustnessCase("noisy (1e-4 rad, 1e-2 rad/s)", noise=ENCODER_NOISE),
    RobustnessCase("delayed one interval (5 ms)", delay_s=0.005),
    RobustnessCase("delayed two intervals (10 ms)", delay_s=0.010),
)
"""The rows of ``benchmark --robustness``, in order."""


def case_config(config: BenchmarkConfig, case: RobustnessCase) -> BenchmarkConfig:
    """The benchmark configuration of one case: the configuration's plant engine and
    robot with the case's model error and noise."""
    plant = replace(config.plant, scale=case.scale)
    noise = config.noise if case.noise is None else case.noise
    out = replace(config, plant=plant, noise=noise)
    if case.delay_s:
        out = replace(
            out,
            paper=replace(out.paper, delay_s=case.delay_s),
            multisegment=replace(out.multisegment, delay_s=case.delay_s),
        )
    return out


def robustness_rows(
    config: BenchmarkConfig,
    methods: tuple[str, ...] = ROBUSTNESS_METHODS,
    peer: bool | None = None,
    progress_factory: Callable[[str], Any] | None = None,
) -> Iterator[tuple[dict[str, Any], SimulationResult | None]]:
    """Run every case for every method (and the peer) on every arm of ``config``.

    Args:
        config: Arms, controller settings and the plant engine.
        methods: Our methods to run.
        peer: Include the Crocoddyl peer; None: when it is importable here.
        progress_factory: ``label -> context manager yielding a progress callback``.

    Yields:
        (row, result) as each run finishes; rows carry ``case`` and ``arm``; pending
        cases yield a row with status "pending" and no result.
    """
    if peer is None:
        from .peers import crocoddyl_available

        peer = crocoddyl_available()
    all_methods = (*methods, PEER_METHOD) if peer else methods
    for arm in config.arms:
        for method in all_methods:
            for case in CASES:
                if case.pending:
                    yield _pending_row(arm, method, case), None
                    continue
                cfg = case_config(replace(config, arms=(arm,)), case)
                label = f"{arm} {method} {case.label}"
                result = _run(arm, method, cfg, label, progress_factory)
                row = benchmark_row(result)
                row["case"] = case.label
                yield row, result
                if result.status == "interrupted":
                    raise KeyboardInterrupt


def _run(arm, method, cfg, label, progress_factory) -> SimulationResult:
    if progress_factory is None:
        return _simulate(arm, method, cfg, None)
    with progress_factory(label) as progress:
        return _simulate(arm, method, cfg, progress)


def _simulate(arm: str, method: str, cfg: BenchmarkConfig, progress) -> SimulationResult:
    if method != PEER_METHOD:
        return run_case(arm, method, cfg, progress)
    return run_peer_case(arm, cfg, progress)  # the same cost as ``benchmark --peer``


def _pending_row(arm: str, method: str, case: RobustnessCase) -> dict[str, Any]:
    return {
        "arm": arm,
        "method": method,
        "case": case.label,
        "status": "pending",
        "message": case.pending,
        "rms_error_m": None,
        "max_error_m": None,
    }


def format_robustness(rows: list[dict[str, Any]], engine: str) -> str:
    """The rows as a table: RMS / max [mm] over [0, 10] s and the ratios to nominal."""
    header = (
        f"{'arm':4} {'method':17} {'case':30} {'RMS [mm]':>9} {'max [mm]':>9} "
        f"{'RMS/nom':>8} {'max/nom':>8}  status"
    )
    lines = [f"robustness on the {engine} plant (controller plans with Pinocchio)", header]
    lines.append("-" * len(header))
    nominal = {
        (r["arm"], r["method"]): r for r in rows if r["case"] == "nominal" and r["status"] == "ok"
    }
    for r in rows:
        ok = r["status"] == "ok"
        rms = f"{1000 * r['rms_error_m']:9.2f}" if ok else f"{'-':>9}"
        mx = f"{1000 * r['max_error_m']:9.2f}" if ok else f"{'-':>9}"
        base = nominal.get((r["arm"], r["method"]))
        if ok and base is not None:
            ratios = (
                f"{r['rms_error_m'] / base['rms_error_m']:8.2f} "
                f"{r['max_error_m'] / base['max_error_m']:8.2f}"
            )
        else:
            ratios = f"{'-':>8} {'-':>8}"
        status = r["status"]
        if status == "diverged":
            status = f"diverged at {r['diverged_at_s']:.2f} s"
        elif status in ("pending", "skipped"):
            status = f"{status}: {r.get('message', '')}"
        lines.append(f"{r['arm']:4} {r['method']:17} {r['case']:30} {rms} {mx} {ratios}  {status}")
    lines.append(
        "Model error: the plant's springs, dampers or tip mass scaled, the controller's model "
        "nominal; noisy: Gaussian noise on the measured q, q' (seed 0)."
    )
    return "\n".join(lines)


def peer_skip_note() -> str | None:
    """Why the peer is left out here, or None when it runs."""
    from .peers import PeerUnavailableError, require_crocoddyl

    try:
        require_crocoddyl()
    except PeerUnavailableError as exc:
        return str(exc)
    return None


__all__ = [
    "CASES",
    "ENCODER_NOISE",
    "RobustnessCase",
    "case_config",
    "format_robustness",
    "peer_skip_note",
    "robustness_rows",
]
