"""The options of a tracking run, in named groups: written once, used everywhere.

``track()``, ``prepare_track()``, :class:`~predictive_control.experiments.scenario.Scenario`
(suites and sweeps) and the command line take the same small frozen types, each validated
where it is built:

* :class:`RobotSource`: the robot file or name and how it is loaded (passive joints, TCP
  frame, locked joints, gravity, fixed base);
* :class:`Start`: the initial state (q0, v0, balanced springs, the start tolerance);
* :class:`RunOptions`: duration, plant step, the error tolerance of an ``ok`` run, the
  segments' adaptation to fast modes;
* :class:`~predictive_control.sim.plants.PlantSpec` and
  :class:`~predictive_control.sim.noise.MeasurementNoise` (the plant and the sensor).

A new option is a field of one group (and, for the command line, one argument that fills
it); it cannot drift between four lists. :func:`groups_from_keywords` reads the flat
keywords of the previous API (``track(robot, path, q0=..., plant="mujoco")``) into the
groups, with a DeprecationWarning, and refuses unknown ones naming the known ones.
"""

from __future__ import annotations

import math
import os
import warnings
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field

from ..checks import boolean, non_negative, positive
from ..errors import SettingsError, SettingsTypeError
from ..model.joint_limits import JointLimitOverride
from ..model.model_error import as_scale
from ..model.passive_joints import PassiveJoint
from ..model.robot import Robot, load_robot
from ..sim.noise import MeasurementNoise
from ..sim.plants import PlantSpec
from ..task.feasibility import START_TOLERANCE_M


def _vector(name: str, value, unit: str) -> tuple[float, ...] | None:
    if value is None:
        return None
    try:
        out = tuple(float(x) for x in value)
    except (TypeError, ValueError):
        raise SettingsTypeError(name, value, f"a sequence of numbers [{unit}]") from None
    if not all(math.isfinite(x) for x in out):
        raise SettingsError(name, list(out), f"finite numbers [{unit}]")
    return out


@dataclass(frozen=True)
class RobotSource:
    """A robot by file or name and how it is loaded
    (:func:`~predictive_control.model.robot.load_robot`).

    Attributes:
        robot: A URDF or MJCF path, a bundled robot name or an example-robot-data name.
        passive: Passive joints added to (or replacing) the file's.
        tcp_frame: TCP frame (default ``tcp`` if present, else the model's last frame).
        locked_joints: Joints frozen at a value [rad or m], as (name, value) pairs (a
            mapping is accepted).
        gravity: Gravity vector [m/s^2] (default the model's).
        fixed_base: Weld a floating base to the world.
        joint_limits: Keep the file's joint position and velocity limits (on by default:
            the plans stay inside them, a start outside them is refused, a run that
            leaves them ends ``limit``); False: none (``--ignore-joint-limits``). A field
            of the robot's source, not of the controller's settings, because the limits
            are the robot's, and three stages read them: the plan, the checks before the
            run and the run's status (for every method, the peers' included).
        joint_limit_overrides: Limits replacing the file's for some joints
            (``--joint-limit JOINT=LO:HI[:VMAX]``).
        tcp_offset: A tool point [m] on the TCP frame's link, in that frame's axes
            (``--tcp FRAME:x,y,z``); None: the frame's origin.
    """

    robot: str
    passive: tuple[PassiveJoint, ...] = ()
    tcp_frame: str | None = None
    locked_joints: tuple[tuple[str, float], ...] = ()
    gravity: tuple[float, float, float] | None = None
    fixed_base: bool = False
    joint_limits: bool = True
    joint_limit_overrides: tuple[JointLimitOverride, ...] = ()
    tcp_offset: tuple[float, float, float] | None = None

    def __post_init__(self) -> None:
        if isinstance(self.robot, os.PathLike):
            object.__setattr__(self, "robot", os.fspath(self.robot))
        if not isinstance(self.robot, str) or not self.robot:
            raise SettingsTypeError("robot", self.robot, "a robot file or name (a string)")
        passive = tuple(self.passive or ())
        if not all(isinstance(p, PassiveJoint) for p in passive):
            raise SettingsTypeError("passive", self.passive, "PassiveJoint values")
        object.__setattr__(self, "passive", passive)
        locks = self.locked_joints or ()
        locks = tuple(locks.items()) if isinstance(locks, Mapping) else tuple(locks)
        object.__setattr__(self, "locked_joints", tuple((str(n), v) for n, v in locks))
        gravity = _vector("gravity", self.gravity, "m/s^2")
        if gravity is not None and len(gravity) != 3:
            raise SettingsError("gravity", list(gravity), "a 3-vector [m/s^2]")
        object.__setattr__(self, "gravity", gravity)
        boolean("fixed_base", self.fixed_base)
        boolean("joint_limits", self.joint_limits)
        overrides = tuple(self.joint_limit_overrides or ())
        if not all(isinstance(o, JointLimitOverride) for o in overrides):
            raise SettingsTypeError(
                "joint_limit_overrides", self.joint_limit_overrides, "JointLimitOverride values"
            )
        object.__setattr__(self, "joint_limit_overrides", overrides)
        offset = _vector("tcp_offset", self.tcp_offset, "m")
        if offset is not None and len(offset) != 3:
            raise SettingsError("tcp_offset", list(offset), "a 3-vector x, y, z [m]")
        object.__setattr__(self, "tcp_offset", offset)

    def load(self, load_visuals: bool = True) -> Robot:
        """The loaded robot."""
        return load_robot(
            self.robot,
            tcp_frame=self.tcp_frame,
            passive=self.passive,
            locked_joints=dict(self.locked_joints) or None,
            gravity=self.gravity,
            fixed_base=self.fixed_base,
            load_visuals=load_visuals,
            joint_limits=self.joint_limits,
            joint_limit_overrides=self.joint_limit_overrides,
            tcp_offset=self.tcp_offset,
        )

    @property
    def is_plain(self) -> bool:
        """Only the robot is given (no loading option)."""
        return self == RobotSource(self.robot)


@dataclass(frozen=True)
class Start:
    """The initial state of a run.

    Attributes:
        q0: Initial configuration, one value per joint [rad or m] (or Pinocchio's
            configuration); None: the TCP on the path's start at rest in static
            equilibrium.
        v0: Initial velocity [rad/s or m/s]; None: at rest.
        balance_springs: Set the passive joints' rest positions so that q0 is in static
            equilibrium.
        tolerance_m: Largest distance of the path's start from the TCP at q0 [m], checked
            before the run; None: not checked.
    """

    q0: tuple[float, ...] | None = None
    v0: tuple[float, ...] | None = None
    balance_springs: bool = False
    tolerance_m: float | None = START_TOLERANCE_M

    def __post_init__(self) -> None:
        object.__setattr__(self, "q0", _vector("q0", self.q0, "rad or m"))
        object.__setattr__(self, "v0", _vector("v0", self.v0, "rad/s or m/s"))
        boolean("balance_springs", self.balance_springs)
        if self.tolerance_m is not None:
            positive("tolerance_m", self.tolerance_m, "m")


@dataclass(frozen=True)
class RunOptions:
    """How long and how finely a run is simulated, and when it counts as ``ok``.

    Attributes:
        duration_s: Simulated time [s]; None: the path's duration + 2 s.
        dt_s: Plant (RK4) step [s].
        max_error_m: A finished run whose max |E_r| exceeds this [m] is ``poor``; None:
            5 % of the path's extent, at least 1 mm.
        adapt_segments: Raise the multi-segment controller's segments when the arm's
            fastest mode at the start needs shorter ones (with a note); False: refuse.
    """

    duration_s: float | None = None
    dt_s: float = 1e-3
    max_error_m: float | None = None
    adapt_segments: bool = True

    def __post_init__(self) -> None:
        if self.duration_s is not None:
            positive("duration_s", self.duration_s, "s")
        positive("dt_s", self.dt_s, "s")
        if self.max_error_m is not None:
            non_negative("max_error_m", self.max_error_m, "m")
        boolean("adapt_segments", self.adapt_segments)


GROUP_KEYWORDS: dict[str, tuple[type, dict[str, str]]] = {
    "source": (
        RobotSource,
        {n: n for n in ("passive", "tcp_frame", "locked_joints", "gravity", "fixed_base")},
    ),
    "start": (
        Start,
        {"q0": "q0", "v0": "v0", "balance_springs": "balance_springs",
         "start_tolerance_m": "tolerance_m"},
    ),
    "run": (RunOptions, {n: n for n in ("duration_s", "dt_s", "max_error_m", "adapt_segments")}),
    "noise": (
        MeasurementNoise, {"noise_q": "q_std_rad", "noise_v": "v_std_rad_s", "seed": "seed"}
    ),
}  # fmt: skip
"""The previous API's flat keywords, by the group that holds them now (keyword -> field)."""
PLANT_KEYWORDS = ("plant", "plant_robot", "plant_scale")
"""The previous API's plant keywords (a PlantSpec now)."""


@dataclass(frozen=True)
class Groups:
    """The option groups of one run (see the module docstring).

    Attributes:
        loading: Loading options given as the previous API's flat keywords (for a
            RobotSource built from a file or name).
        start, run, plant, noise: The groups.
        plant_robot: A loaded plant robot given as ``plant_robot=`` (previous API).
    """

    loading: dict = field(default_factory=dict)
    start: Start = field(default_factory=Start)
    run: RunOptions = field(default_factory=RunOptions)
    plant: PlantSpec = field(default_factory=PlantSpec)
    plant_robot: Robot | None = None
    noise: MeasurementNoise = field(default_factory=MeasurementNoise)

    def source(self, robot: str | os.PathLike[str] | RobotSource) -> RobotSource:
        """The RobotSource of ``robot`` with the loading options.

        Raises:
            TypeError: Loading options given beside a RobotSource.
        """
        if isinstance(robot, RobotSource):
            if self.loading:
                raise TypeError("give the loading options in the RobotSource, not beside it")
            return robot
        return RobotSource(os.fspath(robot), **self.loading)


def groups_from_keywords(
    function: str,
    legacy: Mapping[str, object],
    known: Sequence[str],
    start: Start | None,
    run: RunOptions | None,
    plant: PlantSpec | str | None,
    noise: MeasurementNoise | None,
) -> Groups:
    """The groups of a call, from its group arguments and the previous API's flat keywords.

    Args:
        function: The function's name, for messages (``track``).
        legacy: Flat keywords of the previous API (deprecated) and misspelt ones.
        known: The function's own keywords, for the message on an unknown one.
        start, run, plant, noise: The group arguments (None: the defaults; ``plant`` may be
            an engine name).

    Raises:
        TypeError: An unknown keyword (naming the function and its keywords), or a flat
            keyword given together with its group.
    """
    flat = {k for _, names in GROUP_KEYWORDS.values() for k in names} | set(PLANT_KEYWORDS)
    unknown = sorted(set(legacy) - flat)
    if unknown:
        raise TypeError(
            f"{function}() got unexpected keyword argument(s) {', '.join(map(repr, unknown))}; "
            f"its keywords: {', '.join(known)}"
        )
    if legacy:
        warnings.warn(
            f"{function}(..., {', '.join(sorted(legacy))}=...) is deprecated: pass the option "
            "groups (a RobotSource as the robot, start=Start(...), run=RunOptions(...), "
            "plant=PlantSpec(...), noise=MeasurementNoise(...))",
            DeprecationWarning,
            stacklevel=3,
        )
    given = {"start": start, "run": run, "noise": noise}
    built: dict[str, object] = {}
    for group, (kind, names) in GROUP_KEYWORDS.items():
        values = {names[k]: legacy[k] for k in names if k in legacy}
        if group == "source":
            built[group] = values
        elif values and given[group] is not None:
            raise TypeError(f"{function}(): give {', '.join(values)} in {group}= or alone")
        else:
            built[group] = given[group] if given[group] is not None else kind(**values)
    plant_robot = None
    engine = None
    if isinstance(plant, str):  # an engine name: the plant's one common option
        engine, plant = plant, None
    if any(k in legacy for k in PLANT_KEYWORDS):
        if plant is not None:
            raise TypeError(f"{function}(): give the plant in plant=PlantSpec(...) or alone")
        robot_arg = legacy.get("plant_robot")
        if isinstance(robot_arg, Robot):
            plant_robot, robot_arg = robot_arg, None
        plant = PlantSpec(
            engine=str(legacy.get("plant", engine or "pinocchio")),
            robot_file=robot_arg,
            scale=as_scale(legacy.get("plant_scale")),
        )
    elif engine is not None:
        plant = PlantSpec(engine=engine)
    return Groups(
        loading=built["source"],
        start=built["start"],
        run=built["run"],
        plant=plant if plant is not None else PlantSpec(),
        plant_robot=plant_robot,
        noise=built["noise"],
    )


__all__ = ["Groups", "RobotSource", "RunOptions", "Start", "groups_from_keywords"]
