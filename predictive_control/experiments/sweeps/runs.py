"""The runs of a sweep: fixed settings, one grid point each, and a stable key.

A grid point replaces some settings of a :class:`SweepBase`; :func:`configure` turns the
pair into a validated benchmark configuration and :func:`run_key` names it. The key hashes
the resolved settings, not the code version: use a new table after changing the code.
"""

from __future__ import annotations

import hashlib
import json
import math
import numbers
from collections.abc import Iterable
from dataclasses import dataclass, field, fields, is_dataclass, replace
from typing import Any

from ...control.multisegment import MultiSegmentSettings
from ...control.paper import PredictiveSettings
from ...errors import SettingsError
from ...model.model_error import scale_from_mapping
from ...sim.noise import MeasurementNoise
from ...sim.plants import PlantSpec
from ...sim.simulator import SimulationSettings
from ..benchmark import BenchmarkConfig
from ..benchmark_arms import ARMS
from ..scenario import Scenario
from .grid import PLANT_PARAMETERS, SWEEP_METHODS, Point, format_value


@dataclass(frozen=True)
class SweepBase:
    """The fixed part of a sweep: arm, method and the settings a grid point replaces.

    Attributes:
        arm: Benchmark arm ("3dof" or "4dof").
        method: "vpc-paper" or "vpc-multisegment" (a grid may vary it).
        paper: Settings of the paper's controller.
        multisegment: Settings of the multi-segment controller.
        simulation: Plant settings (RK4 step, divergence bounds, simulated time).
        duration_s: Simulated time [s]; None for ``simulation.duration_s`` (the
            benchmark's 10 s by default).
        variant: Benchmark variant ("ccw" or "cw").
        plant: Plant engine and model error; a point's ``plant_*`` factors replace the
            whole-arm stiffness / damping factors and the tip-mass factor.
        noise: Measurement noise.
        scenario: Any tracking scenario (robot, path, start, duration) to sweep instead
            of the benchmark arm ``arm``; None: the benchmark arm. With it,
            ``duration_s`` None means the scenario's own duration.
    """

    arm: str = "3dof"
    method: str = "vpc-paper"
    paper: PredictiveSettings = field(default_factory=PredictiveSettings)
    multisegment: MultiSegmentSettings = field(default_factory=MultiSegmentSettings)
    simulation: SimulationSettings = field(default_factory=SimulationSettings)
    duration_s: float | None = None
    variant: str = "ccw"
    plant: PlantSpec = field(default_factory=PlantSpec)
    noise: MeasurementNoise = field(default_factory=MeasurementNoise)
    scenario: Scenario | None = None

    def __post_init__(self) -> None:
        if self.scenario is None and self.arm not in ARMS:
            raise SettingsError("arm", self.arm, f"use one of {ARMS} or give a scenario")
        if self.scenario is not None and not isinstance(self.scenario, Scenario):
            raise SettingsError(
                "scenario", type(self.scenario).__name__, "a predictive_control Scenario"
            )
        if self.scenario is not None and self.scenario.run.dt_s != self.simulation.dt_s:
            # run_scenario integrates with simulation.dt_s: a scenario's own step must not
            # be dropped without a word.
            raise SettingsError(
                "scenario.run.dt_s",
                self.scenario.run.dt_s,
                f"the sweep's plant step is simulation.dt_s = {self.simulation.dt_s:g} s: "
                "give both the same step",
            )
        if self.method not in SWEEP_METHODS:
            raise SettingsError("method", self.method, f"use one of {SWEEP_METHODS}")
        if self.duration_s is not None and not (
            math.isfinite(self.duration_s) and self.duration_s > 0
        ):
            raise SettingsError("duration_s", self.duration_s, "must be positive")

    @property
    def label(self) -> str:
        """What the runs are on: the benchmark arm, or the scenario's name (its robot's
        when it has none)."""
        if self.scenario is None:
            return self.arm
        return self.scenario.label


@dataclass(frozen=True)
class Run:
    """One grid point to simulate.

    Attributes:
        key: Stable key (:func:`run_key`).
        point: Swept parameter values.
        base: Fixed settings.
        kind: "grid" or "boundary" (who asked for the run).
    """

    key: str
    point: dict[str, Any]
    base: SweepBase
    kind: str = "grid"


def configure(base: SweepBase, point: Point) -> tuple[str, BenchmarkConfig]:
    """The method and benchmark configuration of a grid point (settings validated).

    Raises:
        SettingsError: A value is out of range, or ``segments`` is set for vpc-paper.
    """
    method = point.get("method", base.method)
    if method not in SWEEP_METHODS:
        raise SettingsError("method", method, f"use one of {SWEEP_METHODS}")
    settings = {k: v for k, v in point.items() if k != "method" and k not in PLANT_PARAMETERS}
    paper, multi = base.paper, base.multisegment
    if method == "vpc-paper":
        if "segments" in settings:
            raise SettingsError("segments", settings["segments"], "vpc-paper has no segments")
        paper = replace(paper, **settings)
    else:
        multi = replace(multi, **settings)
    config = BenchmarkConfig(
        arms=(base.arm,),
        methods=(method,),
        paper=paper,
        multisegment=multi,
        simulation=base.simulation,
        variant=base.variant,
        plant=_plant(base.plant, point),
        noise=base.noise,
    )
    return method, config


def _plant(plant: PlantSpec, point: Point) -> PlantSpec:
    """The base plant with a point's ``plant_*`` factors."""
    factors = {k: point[k] for k in PLANT_PARAMETERS if k in point}
    if not factors:
        return plant
    swept = scale_from_mapping(factors)
    scale = plant.scale
    masses = dict(scale.link_mass) | dict(swept.link_mass)
    scale = replace(
        scale,
        stiffness=swept.stiffness if "plant_stiffness" in factors else scale.stiffness,
        damping=swept.damping if "plant_damping" in factors else scale.damping,
        link_mass=tuple(masses.items()),
    )
    return replace(plant, scale=scale)


def run_key(base: SweepBase, point: Point) -> str:
    """A key naming the run: readable values plus a hash of every resolved setting.

    Equal settings give equal keys whichever grid or bisection asked for them, so the
    table doubles as a cache. Safe as a directory name.
    """
    method, config = configure(base, point)
    settings = config.paper if method == "vpc-paper" else config.multisegment
    described = {
        "arm": base.label,
        "method": method,
        "variant": base.variant,
        "duration_s": base.duration_s,
        "simulation": repr(base.simulation),
        "settings": repr(settings),
    }
    if not config.plant.is_default:  # keys of nominal runs stay those of earlier tables
        described["plant"] = repr(config.plant)
    if config.noise.active:
        described["noise"] = repr(config.noise)
    if base.scenario is not None:
        described["scenario"] = canonical(base.scenario)
    digest = hashlib.sha1(json.dumps(described, sort_keys=True).encode()).hexdigest()[:10]
    values = "_".join(f"{k}={format_value(point[k])}" for k in sorted(point) if k != "method")
    return "-".join(p for p in (_safe(base.label), method, values, digest) if p)


def canonical(value: Any) -> str:
    """``repr`` of a value with only the dataclass fields that take part in ``==``.

    A field kept out of the comparison is provenance, not physics (a passive joint's
    ``source``: read from a file or from ``--passive``), and a number is written as the
    float it equals (``20``, ``20.0`` and ``np.float64(20.0)`` alike): equal scenarios then
    get equal keys whether they were written in Python or on the command line.
    """
    if isinstance(value, numbers.Real) and not isinstance(value, bool):
        return repr(float(value))
    if is_dataclass(value) and not isinstance(value, type):
        inner = ", ".join(
            f"{f.name}={canonical(getattr(value, f.name))}" for f in fields(value) if f.compare
        )
        return f"{type(value).__name__}({inner})"
    if isinstance(value, tuple | list):
        items = ", ".join(canonical(v) for v in value)
        return f"({items},)" if isinstance(value, tuple) and len(value) == 1 else f"({items})"
    return repr(value)


def _safe(label: str) -> str:
    """A label usable in a directory name (a scenario may be named by its robot file)."""
    return "".join(c if c.isalnum() or c in "._" else "_" for c in label)


def plan_runs(base: SweepBase, points: Iterable[Point], kind: str = "grid") -> list[Run]:
    """The runs of some grid points; bad settings fail here, before anything runs."""
    return [Run(run_key(base, p), dict(p), base, kind) for p in points]
