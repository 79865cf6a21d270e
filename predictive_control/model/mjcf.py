"""MuJoCo's MJCF: joint springs, dampers, motors and options, read from the file itself.

Pinocchio's ``buildModelFromMJCF`` builds the kinematic tree, the inertias and the joint
armature (and reads ``damping`` and ``springref``), but it has no joint stiffness, no
actuators and no ``<option>``, so a spring or a motor's torque limit declared the MuJoCo
way would be lost::

    <default>
      <default class="spring"><joint stiffness="10" damping="2" springref="0"/></default>
    </default>
    <worldbody> ... <joint name="A3" class="spring"/> ... </worldbody>
    <actuator> <motor joint="A1"/> <motor joint="A2" gear="16" ctrlrange="-12 12"/> </actuator>

:func:`read_mjcf` reads what MuJoCo would apply, with the ``<default>`` classes resolved as
MuJoCo does (:mod:`.mjcf_classes`) and angles converted from degrees when ``<compiler
angle="degree">`` (MJCF's default) is in force:

* the actuators (:mod:`.mjcf_actuators`) say which joints are motor-driven, their entry of
  ``H`` (gear x gain), their torque limit and the rotor inertia they add;
* every other hinge or slide joint is passive, with MuJoCo's passive force
  ``-stiffness (q - springref) - damping q'``; a joint without ``stiffness`` is a free
  (or purely damped) joint, as in MuJoCo;
* ``<option gravity>`` and ``<flag gravity="disable">`` give the gravity, ``<flag
  clampctrl="disable">`` switches the control limits off.

Every attribute of ``<joint>`` and of the actuators is read, noted, refused or inert as
:mod:`.mjcf_attributes` lists it. ``<include>`` elements are expanded first
(:mod:`.mjcf_include`). Beyond them: a free joint (floating base), equality constraints,
springs on motor-driven or ball joints are errors; damping on
motor-driven joints, tendons, body ``gravcomp``, sensor noise, fluid forces, MuJoCo's own
step and integrator and disabled springs, dampers or actuation are named in a note.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from xml.etree.ElementTree import Element

from ..errors import PassiveJointError, UnsupportedModelError, URDFError
from .mjcf_actuators import MJCFMotor, read_actuators
from .mjcf_attributes import JOINT, NOTED, REFUSED, differs, unknown_attributes
from .mjcf_classes import CLASS_KEY, Compiler, default_classes, is_limited, joints, numbers
from .passive_joints import PassiveJoint

SPRING_JOINT_TYPES = {"hinge": "revolute", "slide": "prismatic"}
"""MJCF joint types that can be passive, and their URDF names (for units)."""
DEFAULT_GRAVITY = (0.0, 0.0, -9.81)
"""MuJoCo's default ``<option gravity>`` [m/s^2]."""
NOTED_FLAGS = ("spring", "damper", "actuation")
"""``<option><flag>`` switches that, disabled, take away what the toolkit models."""


@dataclass(frozen=True)
class MJCFDescription:
    """What the toolkit reads from an MJCF file beyond Pinocchio's model.

    Attributes:
        name: The ``<mujoco model>`` name.
        passive: Passive joints (no actuator) by name, with k, c, q_rest and their source.
        motors: Motor-driven joint -> its actuator (H entry, torque limit, rotor inertia).
        notes: Content MuJoCo applies that the toolkit does not model.
        floating: Why the robot has a floating base, or None.
        gravity: The file's gravity in the world frame [m/s^2].
        joint_types: Every joint of the file -> its MJCF type.
        compiler: The compiler settings (angle unit, autolimits).
    """

    name: str
    passive: dict[str, PassiveJoint]
    motors: dict[str, MJCFMotor]
    notes: list[str] = field(default_factory=list)
    floating: str | None = None
    gravity: tuple[float, float, float] = DEFAULT_GRAVITY
    joint_types: dict[str, str] = field(default_factory=dict)
    compiler: Compiler = field(default_factory=Compiler)
    ranges: dict[str, tuple[float, float]] = field(default_factory=dict)
    """The limited hinges' and slides' ``range`` [rad or m] by joint (MuJoCo's rule:
    ``limited``, ``autolimits``; degrees converted)."""

    @property
    def gears(self) -> dict[str, float]:
        """Motor-driven joint -> joint torque per unit input (its entry of H)."""
        return {joint: motor.h_entry for joint, motor in self.motors.items()}


def is_mjcf(root: Element) -> bool:
    """Whether a parsed XML file is MJCF (root ``<mujoco>``)."""
    return root.tag == "mujoco"


def read_mjcf(root: Element, file: str = "<string>") -> MJCFDescription:
    """Springs, dampers, motors and options of a parsed MJCF file (see the module docstring).

    Raises:
        UnsupportedModelError: ``<include>`` not expanded (:mod:`.mjcf_include`),
            ``<equality>`` constraints, a spring on a motor-driven or ball joint, a
            refused attribute or actuator (:mod:`.mjcf_attributes`).
        PassiveJointError: A value that is not a finite number, negative stiffness or
            damping, an unnamed passive joint.
        URDFError: An actuator naming an unknown joint, two actuators on one joint, a bad
            range.
    """
    if not is_mjcf(root):
        raise URDFError(f"root element is <{root.tag}>, not <mujoco>", file=file)
    for element in root.iter("include"):
        raise UnsupportedModelError(
            f"<include file='{element.get('file', '')}'> is not expanded",
            file=file,
            hint="load the file by its path (load_robot expands includes relative to it)",
        )
    for equality in root.iter("equality"):
        if len(equality):
            raise UnsupportedModelError(
                f"equality constraints (<{equality[0].tag}>) are not supported",
                file=file,
                hint="the toolkit models open kinematic trees: remove <equality>",
            )
    compiler = Compiler.of(root)
    classes = default_classes(root)
    found = joints(root, classes, file)
    floating = next(
        (f"its body '{b}' has a free joint" for b, j in found.values() if j["type"] == "free"),
        None,
    )
    gravity, clamp_ctrl, notes = _options(root, file)
    actuation = read_actuators(root, classes, found, compiler, clamp_ctrl, file)
    motors = actuation.motors
    passive: dict[str, PassiveJoint] = {}
    noted: dict[str, list[str]] = {}
    damped_motors = []
    ranges: dict[str, tuple[float, float]] = {}
    for name, (_body, attrs) in found.items():
        kind = attrs["type"]
        if kind == "free":
            continue
        stiffness, damping = _spring(attrs, name, file)
        _check_attributes(attrs, name, compiler, file, noted)
        limited, bounds = is_limited(attrs, "limited", "range", compiler, f"joint '{name}'", file)
        if limited and kind in SPRING_JOINT_TYPES:
            if kind == "hinge" and compiler.degree:
                bounds = [math.radians(b) for b in bounds]
            ranges[name] = (float(bounds[0]), float(bounds[1]))
        if name in motors:
            if stiffness != 0:
                raise UnsupportedModelError(
                    f"has a spring (stiffness={stiffness:g}) and an actuator",
                    file=file,
                    element=f"joint '{name}'",
                    hint="the toolkit models springs on joints without a motor: remove "
                    "the stiffness or the actuator",
                )
            if damping != 0:
                damped_motors.append(name)
            continue
        if kind not in SPRING_JOINT_TYPES:
            if stiffness != 0 or damping != 0:
                raise UnsupportedModelError(
                    f"a spring or damper on a {kind} joint is not supported",
                    file=file,
                    element=f"joint '{name}'",
                    hint="only hinge and slide joints can be passive",
                )
            continue
        rest = numbers(attrs, "springref", "0", f"joint '{name}'", file)[0]
        if kind == "hinge" and compiler.degree:
            rest = math.radians(rest)
        cls = attrs.get(CLASS_KEY)
        origin = f" (class '{cls}')" if cls not in (None, "main") else ""
        form = "stiffness" if stiffness != 0 else "no <motor>"
        try:
            passive[name] = PassiveJoint(
                name, stiffness, damping, rest, source=f"MJCF joint {form}{origin} in {file}"
            )
        except PassiveJointError as exc:
            raise PassiveJointError(exc.reason, joint=name, file=file, hint=exc.hint) from None
    if damped_motors:
        notes.append(
            f"joint damping on the motor-driven joints {', '.join(damped_motors)} (the "
            "motors are taken to supply it)"
        )
    notes += [f"{what} on {', '.join(names)}" for what, names in noted.items()]
    notes += actuation.notes
    notes += _body_and_sensor_notes(root)
    return MJCFDescription(
        name=root.get("model", ""),
        passive=passive,
        motors=motors,
        notes=notes,
        floating=floating,
        gravity=gravity,
        joint_types={name: attrs["type"] for name, (_b, attrs) in found.items()},
        compiler=compiler,
        ranges=ranges,
    )


def _spring(attrs: dict[str, str], joint: str, file: str) -> tuple[float, float]:
    """The linear stiffness and damping of a joint; MuJoCo's polynomial terms are refused.

    Raises:
        PassiveJointError: A value that is not a finite number.
        UnsupportedModelError: A nonzero quadratic or cubic coefficient.
    """
    values = []
    for key in ("stiffness", "damping"):
        try:
            coefficients = numbers(attrs, key, "0", f"joint '{joint}'", file)
        except URDFError:
            raise PassiveJointError(
                f"{key}={attrs.get(key)!r} is not a finite number", joint=joint, file=file
            ) from None
        if any(c != 0 for c in coefficients[1:]):
            raise UnsupportedModelError(
                f"a polynomial {key} ({attrs[key]!r}) is not supported",
                file=file,
                element=f"joint '{joint}'",
                hint=f"give one {key} coefficient (the linear one)",
            )
        values.append(coefficients[0])
    return values[0], values[1]


def _check_attributes(attrs, joint: str, compiler: Compiler, file: str, noted) -> None:
    """Refuse a joint's unknown and refused attributes; collect its noted ones."""
    where = f"joint '{joint}'"
    unknown = unknown_attributes("joint", attrs)
    if unknown:
        raise UnsupportedModelError(
            f"attribute(s) {', '.join(unknown)}, which the toolkit does not know",
            file=file,
            element=where,
            hint="see predictive_control/model/mjcf_attributes.py for what is read",
        )
    limited, _ = is_limited(attrs, "limited", "range", compiler, where, file)
    if limited:
        noted.setdefault(
            "joint limits (limited / range: kept by the controller's plans and checked in "
            "the run's status; the plants do not stop the joints there)",
            [],
        ).append(joint)
    for name, treatment in JOINT.items():
        if name in ("limited", "range") or not differs(attrs.get(name), treatment.default):
            continue
        if treatment.kind == REFUSED:
            raise UnsupportedModelError(
                f"{name}={attrs[name]!r} is not supported ({treatment.how})",
                file=file,
                element=where,
                hint=f"remove {name}",
            )
        if treatment.kind == NOTED:
            noted.setdefault(f"joint {name} ({treatment.how})", []).append(joint)


def _options(root: Element, file: str) -> tuple[tuple[float, float, float], bool, list[str]]:
    """(gravity [m/s^2], whether controls are clamped, notes) of the ``<option>`` elements."""
    gravity, clamp_ctrl, notes = DEFAULT_GRAVITY, True, []
    for option in root.iter("option"):
        if option.get("gravity") is not None:
            values = numbers(option.attrib, "gravity", "", "<option>", file)
            if len(values) != 3:
                raise URDFError(
                    f"gravity={option.get('gravity')!r} needs 3 numbers",
                    file=file,
                    element="<option>",
                )
            gravity = (values[0], values[1], values[2])
        settings = [f"{k}={option.get(k)}" for k in ("timestep", "integrator") if option.get(k)]
        if settings:
            notes.append(
                f"<option {' '.join(settings)}> (the plants step with the toolkit's dt and RK4)"
            )
        fluid = [k for k in ("density", "viscosity", "wind") if differs(option.get(k), "0")]
        if fluid:
            notes.append(f"fluid forces (<option {', '.join(fluid)}>)")
        if option.get("actuatorgroupdisable"):
            notes.append(f"<option actuatorgroupdisable={option.get('actuatorgroupdisable')}>")
        for flag in option.findall("flag"):
            if flag.get("gravity") == "disable":
                gravity = (0.0, 0.0, 0.0)
            if flag.get("clampctrl") == "disable":
                clamp_ctrl = False
            off = [k for k in NOTED_FLAGS if flag.get(k) == "disable"]
            if off:
                notes.append(f'<flag {", ".join(off)}="disable"> (the toolkit applies them)')
    return gravity, clamp_ctrl, notes


def _body_and_sensor_notes(root: Element) -> list[str]:
    """Gravity compensation of bodies, noisy sensors and tendons."""
    notes = []
    compensated = [b.get("name", "?") for b in root.iter("body") if differs(b.get("gravcomp"), "0")]
    if compensated:
        notes.append(f"body gravcomp (gravity compensation) on {', '.join(compensated)}")
    noisy = [
        s.get("name", s.tag)
        for sensors in root.iter("sensor")
        for s in sensors
        if isinstance(s.tag, str) and differs(s.get("noise"), "0")
    ]
    if noisy:
        notes.append(f"sensor noise on {', '.join(noisy)} (see the toolkit's own --noise-q)")
    if any(len(t) for t in root.iter("tendon")):
        notes.append("tendons (<tendon>)")
    return notes


__all__ = ["MJCFDescription", "is_mjcf", "read_mjcf"]
