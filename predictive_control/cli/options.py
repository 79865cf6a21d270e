"""Command-line options shared by the subcommands (controller and plant settings)."""

from __future__ import annotations

import argparse
import math
from collections.abc import Callable
from dataclasses import fields

from ..errors import SettingsError
from ..experiments.registry import METHODS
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
    g.add_argument(
        "--segment-solver",
        choices=("compiled", "dichotomy"),
        default=None,
        help="multi-segment section solver: compiled (default) or dichotomy (any fast mode)",
    )
    g.add_argument(
        "--affine-terms",
        choices=("point", "plan"),
        default=None,
        help="multi-segment models' constant terms: point (default, the Taylor constants at "
        "each segment's point) or plan (exact along the previous plan: on the flexible arm "
        "one 0.1 s segment with --basis poly5 tracks more closely than 8 segments)",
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
    g.add_argument(
        "--posture-weight",
        type=float,
        default=None,
        help="posture weight w_q [1/rad] towards the start posture (default: 1 on a "
        "redundant arm, more motors than path coordinates; else 0)",
    )
    g.add_argument(
        "--velocity-weight",
        type=float,
        default=None,
        help="joint-velocity weight w_v [s/rad] (default: 0.3 on a redundant arm, else 0)",
    )
    g.add_argument(
        "--static-effort",
        choices=("auto", "on", "off"),
        default=None,
        help="penalise the torque above static equilibrium, tau - tau_s(q) (auto: on "
        "when gravity or springs load the motors)",
    )
    g.add_argument(
        "--torque-limit",
        action="append",
        default=[],
        metavar="JOINT=N",
        help="limit the torque of a motor-driven joint [N m at the joint] (repeatable; "
        "default the robot file's: URDF <limit effort>, MJCF motor ranges)",
    )
    g.add_argument(
        "--limit-weight",
        type=float,
        default=None,
        help="multi-segment penalty weight of an active torque limit [1/Nm] (20)",
    )
    g.add_argument(
        "--torque-bounds",
        choices=("penalty", "hard"),
        default=None,
        help="how a multi-segment plan holds an active torque limit: penalty rows (default) "
        "or hard, the torque on the limit as a constraint of the segment",
    )
    g.add_argument(
        "--limit-relinearisation",
        choices=("on", "off"),
        default=None,
        help="re-linearise each re-plan of the limits' active sets at the plan before it "
        "(off; with --torque-bounds hard and --limit-iterations 8 it tracks torque limits "
        "that bind hard more closely, at 1.5-1.8x the plan call)",
    )
    g.add_argument(
        "--limit-iterations",
        type=int,
        default=None,
        help="most re-plans per section for the active sets of the torque and joint limits (3)",
    )
    g.add_argument(
        "--delay",
        type=float,
        default=None,
        help="computation delay [s]: each plan applies from the measurement time plus this, "
        "planned from the state predicted over it (0)",
    )
    g.add_argument(
        "--observer",
        choices=("on", "off"),
        default=None,
        help="disturbance observer: estimate the generalised force the model misses and "
        "include it in the plans (default: on for vpc-multisegment, off for vpc-paper)",
    )
    g.add_argument(
        "--observer-gain", type=float, default=None, help="observer gain per section (0.5)"
    )
    p = parser.add_argument_group("plant")
    p.add_argument("--dt", type=float, default=None, help="RK4 step [s] (0.001)")


OPTION_FIELDS = {
    "w_r": "w_r", "w_tau": "w_tau", "dt_apply": "dt_apply_s", "horizon": "horizon_s",
    "torque_evaluation": "torque_evaluation", "particular": "particular",
    "homogeneous": "homogeneous", "segments": "segments", "linearisation": "linearisation",
    "segment_solver": "segment_solver", "affine_terms": "affine_terms",
    "terminal_weight": "terminal_weight_s", "torque_rate_weight": "w_torque_rate",
    "posture_weight": "w_posture", "velocity_weight": "w_velocity",
    "limit_weight": "limit_weight", "torque_bounds": "torque_bounds", "delay": "delay_s",
    "observer_gain": "observer_gain", "limit_iterations": "max_limit_iterations",
}  # fmt: skip
"""Command-line option (argparse dest) -> settings field of the methods that have it."""


def controller_settings(args: argparse.Namespace) -> dict[str, object]:
    """Every registered method's settings from the options (None for the baselines).

    An option sets the field of that name on every method whose settings have it (the
    benchmark runs several methods with one command line).
    """
    given = {}
    for opt, key in OPTION_FIELDS.items():
        value = getattr(args, opt, None)
        if value is not None:
            given[key] = value
    if getattr(args, "basis", None):
        given["basis"] = parse_basis(args.basis)
    observer = getattr(args, "observer", None)
    if observer is not None:
        given["disturbance_observer"] = observer == "on"
    relinearise = getattr(args, "limit_relinearisation", None)
    if relinearise is not None:
        given["limit_relinearisation"] = relinearise == "on"
    effort = getattr(args, "static_effort", None)
    if effort is not None:
        given["static_effort"] = {"auto": None, "on": True, "off": False}[effort]
    limits = parse_torque_limits(getattr(args, "torque_limit", None) or [])
    if limits:
        given["torque_limits"] = limits
    out = {}
    for name, method in METHODS.items():
        if method.settings_type is None:
            out[name] = None
            continue
        names = {f.name for f in fields(method.settings_type)}
        out[name] = method.settings_type(**{k: v for k, v in given.items() if k in names})
    return out


def parse_joint_values(
    items: list[str], option: str, requirement: str, valid: Callable[[float], bool]
) -> dict[str, float]:
    """``["A1=0.5", "A2=3"]`` -> {"A1": 0.5, "A2": 3.0}; a bad item is a SettingsError
    naming the option and what ``requirement`` asks."""
    out = {}
    for item in items:
        name, sep, value = item.partition("=")
        try:
            number = float(value)
        except ValueError:
            number = math.nan
        if not sep or not name or not valid(number):
            raise SettingsError(option, item, requirement)
        out[name] = number
    return out


def parse_torque_limits(items: list[str]) -> dict[str, float]:
    """``["A1=33", "A2=26"]`` -> {"A1": 33.0, "A2": 26.0} [N m]."""
    return parse_joint_values(
        items, "--torque-limit", "write JOINT=N with a positive limit in N m", lambda x: x > 0
    )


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
