"""Command-line options shared by the subcommands (controller and plant settings)."""

from __future__ import annotations

import argparse
import math
from dataclasses import replace

from ..control.multisegment import MultiSegmentSettings
from ..control.paper import PredictiveSettings
from ..errors import SettingsError
from ..model.model_error import parse_scale
from ..problem.basis import TimeBasis
from ..sim.noise import MeasurementNoise
from ..sim.plants import ENGINES, PlantSpec
from ..sim.simulator import SimulationSettings


def parse_basis(text: str) -> TimeBasis:
    """``poly2`` (polynomials up to t^2), ``poly3``, ``trig1`` (1, sin, cos), ..."""
    for prefix, kind in (("poly", "polynomial"), ("trig", "trigonometric")):
        if text.startswith(prefix) and text[len(prefix) :].isdigit():
            return TimeBasis(kind=kind, order=int(text[len(prefix) :]))
    raise SettingsError("basis", text, "write polyN (e.g. poly2) or trigN (e.g. trig1)")


def add_controller_options(parser: argparse.ArgumentParser) -> None:
    """Options of both predictive controllers and of the plant."""
    g = parser.add_argument_group("controller settings (defaults: paper Table 3)")
    g.add_argument("--w-r", type=float, default=None, help="tracking weight w_r [1/m] (2000)")
    g.add_argument("--w-tau", type=float, default=None, help="torque weight w_tau [1/Nm] (1)")
    g.add_argument(
        "--dt-apply", type=float, default=None, help="application interval Delta t_a [s] (0.005)"
    )
    g.add_argument("--horizon", type=float, default=None, help="horizon Delta t_e [s] (0.4)")
    g.add_argument(
        "--segments", type=int, default=None, help="segments K of the multi-segment method (16)"
    )
    g.add_argument("--basis", default=None, help="function system: poly2 (default), poly3, trig1")
    g.add_argument(
        "--linearisation",
        choices=("previous_plan", "end_average", "measured"),
        default=None,
        help="multi-segment linearisation points",
    )
    g.add_argument(
        "--terminal-weight",
        type=float,
        default=None,
        help="multi-segment terminal cost weight [s] (0.01; 0 = the paper's free end)",
    )
    g.add_argument(
        "--torque-rate-weight",
        type=float,
        default=None,
        help="multi-segment torque-rate weight w_d [s/Nm] (0: none; 0.003 removes the "
        "torque jumps at section starts)",
    )
    g.add_argument(
        "--torque-evaluation",
        choices=("planned", "linear"),
        default=None,
        help="torque from Eq. (5) on the planned motion (default) or the linear model",
    )
    g.add_argument(
        "--particular",
        choices=("sylvester", "integration"),
        default=None,
        help="paper's method: particular solution by Eq. (43) or numerical integration",
    )
    g.add_argument(
        "--homogeneous",
        choices=("dichotomy", "direct"),
        default=None,
        help="paper's method: homogeneous solution with mode splitting or e^{tA} (Eq. 41)",
    )
    p = parser.add_argument_group("plant")
    p.add_argument("--dt", type=float, default=None, help="RK4 step [s] (0.001)")


def controller_settings(
    args: argparse.Namespace,
) -> tuple[PredictiveSettings, MultiSegmentSettings]:
    """Settings of the paper's and the multi-segment controller from the options."""
    common = {}
    for opt, key in (
        ("w_r", "w_r"),
        ("w_tau", "w_tau"),
        ("dt_apply", "dt_apply_s"),
        ("horizon", "horizon_s"),
        ("torque_evaluation", "torque_evaluation"),
    ):
        value = getattr(args, opt, None)
        if value is not None:
            common[key] = value
    if getattr(args, "basis", None):
        common["basis"] = parse_basis(args.basis)
    paper = dict(common)
    for opt in ("particular", "homogeneous"):
        if getattr(args, opt, None):
            paper[opt] = getattr(args, opt)
    multi = dict(common)
    if getattr(args, "segments", None) is not None:
        multi["segments"] = args.segments
    if getattr(args, "linearisation", None):
        multi["linearisation"] = args.linearisation
    if getattr(args, "terminal_weight", None) is not None:
        multi["terminal_weight_s"] = args.terminal_weight
    if getattr(args, "torque_rate_weight", None) is not None:
        multi["w_torque_rate"] = args.torque_rate_weight
    return replace(PredictiveSettings(), **paper), replace(MultiSegmentSettings(), **multi)


def simulation_settings(args: argparse.Namespace, duration_s: float) -> SimulationSettings:
    """Plant settings from the options."""
    dt = getattr(args, "dt", None)
    if dt is not None and not (math.isfinite(dt) and dt > 0):
        raise SettingsError("dt", dt, "the time step must be positive")
    return SimulationSettings(duration_s=duration_s, dt_s=dt or 1e-3)


def add_plant_options(parser: argparse.ArgumentParser) -> None:
    """Options of the plant engine, model error and measurement noise."""
    g = parser.add_argument_group("plant model (the controller always plans with Pinocchio)")
    g.add_argument(
        "--plant",
        choices=ENGINES,
        default="pinocchio",
        help="engine of the plant: pinocchio (RK4, the default) or mujoco (MuJoCo's RK4 "
        "on the same robot file; needs the [mujoco] extra)",
    )
    g.add_argument(
        "--plant-robot",
        metavar="FILE",
        help="integrate another robot file with the same joints (model error)",
    )
    g.add_argument(
        "--plant-scale",
        action="append",
        default=[],
        metavar="Q[:NAME]=F",
        help="scale the plant: stiffness=F, damping=F (every passive joint), "
        "stiffness:JOINT=F, damping:JOINT=F, mass:LINK=F (mass and inertia); repeatable",
    )
    g.add_argument(
        "--noise-q", type=float, default=0.0, help="std of measured joint positions [rad] (0)"
    )
    g.add_argument(
        "--noise-v", type=float, default=0.0, help="std of measured joint speeds [rad/s] (0)"
    )
    g.add_argument("--seed", type=int, default=0, help="seed of the measurement noise (0)")


def plant_spec(args: argparse.Namespace) -> PlantSpec:
    """The plant from the options (model error validated, robot file not yet loaded)."""
    return PlantSpec(
        engine=getattr(args, "plant", "pinocchio"),
        robot_file=getattr(args, "plant_robot", None),
        scale=parse_scale(getattr(args, "plant_scale", None) or []),
    )


def noise_settings(args: argparse.Namespace) -> MeasurementNoise:
    """The measurement noise from the options."""
    return MeasurementNoise(
        q_std_rad=getattr(args, "noise_q", 0.0),
        v_std_rad_s=getattr(args, "noise_v", 0.0),
        seed=getattr(args, "seed", 0),
    )
