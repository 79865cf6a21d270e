"""The controller registry: every tracking method by name, with its settings type.

``track``, ``benchmark``, ``sweep`` and the command line's choices all come from
:data:`METHODS`, so a method is added in one place. A settings object of the wrong type is
an error that names both types; it is never replaced by defaults.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, fields
from typing import Any

from ..control.baselines import ServoConstraintController
from ..control.multisegment import MultiSegmentController, MultiSegmentSettings
from ..control.paper import PredictiveSettings, VariationalPredictiveController
from ..errors import SettingsError
from ..model.robot import frame_index
from ..task.relaxed_point import RelaxedPointPath
from ..task.tracking_task import TrackingTask

CTC_GAINS = (400.0, 40.0)
"""(K_p [1/s^2], K_d [1/s]) of the servo-constraint baselines (the spec's values)."""


@dataclass(frozen=True)
class Method:
    """A tracking method.

    Attributes:
        name: Its name on the command line and in results.
        description: One line for help texts.
        settings_type: The frozen settings class it takes (None: no settings).
        build: ``build(problem, settings, plant_step_s)`` -> controller.
        any_robot: Runs on any robot (``track``); False: the benchmark's 3DoF/4DoF only.
        sweepable: Its settings can be swept.
    """

    name: str
    description: str
    settings_type: type | None
    build: Callable[[Any, Any, float], Any]
    any_robot: bool = True
    sweepable: bool = True


def _multisegment(problem, settings, plant_step_s):
    task = TrackingTask(problem.trajectory)
    return MultiSegmentController(problem.dynamics, task, settings, plant_step_s)


def _paper(problem, settings, plant_step_s):
    task = TrackingTask(problem.trajectory)
    return VariationalPredictiveController(problem.dynamics, task, settings, plant_step_s)


def _ctc_original(problem, settings, plant_step_s):
    """The original servo-constraint CTC: the TCP itself is the output (unstable)."""
    dyn = problem.dynamics
    return ServoConstraintController(
        dyn, dyn.robot.tcp_frame_id, problem.trajectory, CTC_GAINS, name="ctc-original"
    )


def _ctc_modified(problem, settings, plant_step_s):
    """The modified servo-constraint CTC of the 3DoF benchmark: output G3 (stable)."""
    if getattr(problem, "arm", None) != "3dof":
        raise SettingsError(
            "method", "ctc-modified", "is defined for the 3DoF benchmark arm only (its G3)"
        )
    dyn = problem.dynamics
    frame = frame_index(dyn.model, "link3_center")
    elbow = 1.0 if problem.q0[1] >= 0 else -1.0
    reference = RelaxedPointPath(problem.trajectory, 0.8, 1.2, 0.9, elbow)
    return ServoConstraintController(dyn, frame, reference, CTC_GAINS, name="ctc-modified")


METHODS: dict[str, Method] = {
    m.name: m
    for m in (
        Method(
            "vpc-paper",
            "the paper's controller: one linearisation per section (Sec. 2)",
            PredictiveSettings,
            _paper,
        ),
        Method(
            "vpc-multisegment",
            "K linearisations per section joined at their corners (default)",
            MultiSegmentSettings,
            _multisegment,
        ),
        Method(
            "ctc-modified",
            "servo-constraint computed-torque control, output G3 (3DoF benchmark)",
            None,
            _ctc_modified,
            any_robot=False,
            sweepable=False,
        ),
        Method(
            "ctc-original",
            "servo-constraint computed-torque control, output the TCP (unstable)",
            None,
            _ctc_original,
            any_robot=False,
            sweepable=False,
        ),
    )
}
"""Every method, in the benchmark's order."""

TRACKING_METHODS = tuple(n for n, m in METHODS.items() if m.any_robot)
"""Methods that run on any robot (``track``'s choices); the first is... see DEFAULT."""
DEFAULT_METHOD = "vpc-multisegment"
SWEEP_METHODS = tuple(n for n, m in METHODS.items() if m.sweepable)


def method(name: str) -> Method:
    """The method of that name.

    Raises:
        SettingsError: No such method (the names are listed).
    """
    if name not in METHODS:
        raise SettingsError("method", name, f"use one of {tuple(METHODS)}")
    return METHODS[name]


def check_settings(name: str, settings) -> Any:
    """``settings`` if it is of the method's type, the defaults when None.

    Raises:
        SettingsError: A settings object of another type (both types are named).
    """
    m = method(name)
    if m.settings_type is None:
        if settings is not None:
            raise SettingsError("settings", type(settings).__name__, f"{name} takes none")
        return None
    if settings is None:
        return m.settings_type()
    if not isinstance(settings, m.settings_type):
        raise SettingsError(
            "settings",
            type(settings).__name__,
            f"method {name!r} takes {m.settings_type.__name__}, not {type(settings).__name__}",
        )
    return settings


def method_for(name: str | None, settings) -> str:
    """The method of a call: ``name`` (checked), or the one whose settings type
    ``settings`` is, or :data:`DEFAULT_METHOD`.

    Raises:
        SettingsError: Unknown method, or settings of another method's type.
    """
    if name is None:
        if settings is None:
            return DEFAULT_METHOD
        for method_name, m in METHODS.items():
            if m.settings_type is not None and type(settings) is m.settings_type:
                return method_name
        known = ", ".join(m.settings_type.__name__ for m in METHODS.values() if m.settings_type)
        raise SettingsError("settings", type(settings).__name__, f"settings of a method: {known}")
    method(name)
    check_settings(name, settings)
    return name


def make_controller(name: str, problem, settings=None, plant_step_s: float = 1e-3):
    """The controller of method ``name`` for a tracking problem (robot, path, start).

    Raises:
        SettingsError: Unknown method or settings of another method's type.
    """
    return method(name).build(problem, check_settings(name, settings), plant_step_s)


def settings_dict(settings) -> dict[str, Any]:
    """Settings as a JSON-able dict (bases described by name)."""
    if settings is None:
        return {"gains": list(CTC_GAINS)}
    out = {}
    for f in fields(settings):
        value = getattr(settings, f.name)
        if hasattr(value, "describe"):
            value = value.describe()
        elif isinstance(value, dict):
            value = dict(value)
        out[f.name] = value
    return out


LONG_SEGMENT_S = 0.2
"""A multi-segment plan's segment longer than this [s] (8x the defaults' 25 ms) is named in
the suggestion after a divergence: each segment is linearised at one point."""
LONG_HORIZON_S = 1.2
"""From this horizon [s] on, the suggestion no longer offers a longer one (the longest of
the benchmarks' configurations)."""


def suggest_fix(settings, start_warnings: tuple[str, ...] = ()) -> str:
    """Which setting to change after a divergence (paper Table 6's stable region); first
    what the start's checks found (``start_warnings``, e.g. springs that cannot hold q0:
    tuning the controller does not help a start the arm cannot stay at)."""
    tips = []
    if getattr(settings, "w_r", 2000) < 700:
        tips.append("raise w_r (the paper's 3DoF arm is stable for 700 <= w_r <= 3600 1/m)")
    horizon = getattr(settings, "horizon_s", 0.4)
    multi = hasattr(settings, "segments")
    if horizon < 0.32:
        tips.append("lengthen the horizon (0.32-0.45 s on the paper's 3DoF arm)")
    segment = horizon / settings.segments if multi else 0.0
    if segment > LONG_SEGMENT_S:
        tips.append(f"shorten the segments: H / K = {segment:.3g} s each, where the defaults "
                    "have 25 ms (more segments or a shorter horizon)")  # fmt: skip
    if not tips:
        longer = "a longer horizon, " if horizon < LONG_HORIZON_S else ""
        tips.append(
            ("try more segments, " if multi
             else "try the multi-segment method (--method vpc-multisegment), ")
            + f"{longer}a smaller application interval, a lower w_r or a slower path"
        )  # fmt: skip
    tip = "Suggestion: " + "; ".join(tips) + "."
    if start_warnings:  # the likely cause, before any setting
        return "The start was flagged: " + "; ".join(start_warnings) + ".\nElse: " + tip
    return tip
