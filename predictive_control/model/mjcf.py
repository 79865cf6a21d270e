"""MuJoCo's MJCF: joint springs, dampers and motors, read from the file itself.

Pinocchio's ``buildModelFromMJCF`` builds the kinematic tree, the inertias and the
armature (and reads ``damping`` and ``springref``), but it has no joint stiffness, so a
spring declared the MuJoCo way would be lost::

    <default>
      <default class="spring"><joint stiffness="10" damping="2" springref="0"/></default>
    </default>
    <worldbody> ... <joint name="A3" class="spring"/> ... </worldbody>
    <actuator> <motor joint="A1"/> <motor joint="A2" gear="2"/> </actuator>

:func:`read_mjcf` reads what MuJoCo would apply, with the ``<default>`` classes resolved as
MuJoCo does (an element's ``class``, else the ``childclass`` of the nearest enclosing body
or frame, else the top-level ``main`` class; a nested class inherits its parent's
attributes) and ``springref`` converted from degrees when ``<compiler angle="degree">``
(MJCF's default) is in force:

* MJCF's ``<motor>`` elements say which joints are actuated; their ``gear`` is the joint's
  column of the distribution matrix ``H`` (joint torque = gear * actuator input).
* Every other hinge or slide joint is passive, with MuJoCo's passive force
  ``-stiffness (q - springref) - damping q'``; a joint without ``stiffness`` is a free
  (or purely damped) joint, as in MuJoCo.

What MuJoCo would apply and the toolkit cannot model is refused or noted: a free joint
(floating base), ``<include>``, equality constraints, springs on motor-driven or ball
joints and ``springdamper`` are errors; damping on motor-driven joints, ``frictionloss``,
actuators other than ``<motor>``, and tendons are named in a note.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from xml.etree.ElementTree import Element

from ..errors import PassiveJointError, UnsupportedModelError, URDFError
from .passive_joints import PassiveJoint

ACTUATOR_TAGS = (
    "motor", "general", "position", "velocity", "intvelocity", "damper", "cylinder",
    "muscle", "adhesion", "plugin",
)  # fmt: skip
"""MJCF actuator elements."""
EXACT_ACTUATORS = ("motor",)
"""Actuators whose force is gear * input, as the toolkit's motors."""
SPRING_JOINT_TYPES = {"hinge": "revolute", "slide": "prismatic"}
"""MJCF joint types that can be passive, and their URDF names (for units)."""


@dataclass(frozen=True)
class MJCFDescription:
    """What the toolkit reads from an MJCF file beyond Pinocchio's model.

    Attributes:
        name: The ``<mujoco model>`` name.
        passive: Passive joints (no actuator) by name, with k, c, q_rest and their source.
        gears: Actuated joint -> gear (joint torque per unit actuator input).
        notes: Content MuJoCo applies that the toolkit does not model.
        floating: Why the robot has a floating base, or None.
    """

    name: str
    passive: dict[str, PassiveJoint]
    gears: dict[str, float]
    notes: list[str] = field(default_factory=list)
    floating: str | None = None


def is_mjcf(root: Element) -> bool:
    """Whether a parsed XML file is MJCF (root ``<mujoco>``)."""
    return root.tag == "mujoco"


def read_mjcf(root: Element, file: str = "<string>") -> MJCFDescription:
    """Springs, dampers and motors of a parsed MJCF file (see the module docstring).

    Raises:
        UnsupportedModelError: ``<include>``, ``<equality>`` constraints, a spring on a
            motor-driven or ball joint, ``springdamper``, an actuator on something other
            than a joint.
        PassiveJointError: A value that is not a finite number, negative stiffness or
            damping, an unnamed passive joint.
        URDFError: A motor naming an unknown joint or two actuators on one joint.
    """
    if not is_mjcf(root):
        raise URDFError(f"root element is <{root.tag}>, not <mujoco>", file=file)
    for element in root.iter("include"):
        raise UnsupportedModelError(
            f"<include file='{element.get('file', '')}'> is not supported",
            file=file,
            hint="paste the included file's content into the model",
        )
    for equality in root.iter("equality"):
        if len(equality):
            raise UnsupportedModelError(
                f"equality constraints (<{equality[0].tag}>) are not supported",
                file=file,
                hint="the toolkit models open kinematic trees: remove <equality>",
            )
    degree = True
    for compiler in root.iter("compiler"):
        if compiler.get("angle") is not None:
            degree = compiler.get("angle") != "radian"
    classes = _default_classes(root)
    joints = _joints(root, classes, file)
    floating = next(
        (f"its body '{b}' has a free joint" for b, j in joints.values() if j["type"] == "free"),
        None,
    )
    gears, notes = _actuators(root, classes, joints, file)
    passive: dict[str, PassiveJoint] = {}
    damped_motors, frictional = [], []
    for name, (_body, attrs) in joints.items():
        kind = attrs["type"]
        stiffness = _number(attrs, "stiffness", name, file)
        damping = _number(attrs, "damping", name, file)
        if _number(attrs, "frictionloss", name, file) != 0:
            frictional.append(name)
        if "springdamper" in attrs:
            raise UnsupportedModelError(
                "springdamper is not supported",
                file=file,
                element=f"joint '{name}'",
                hint="give stiffness and damping instead",
            )
        if kind == "free":
            continue
        if name in gears:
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
        rest = _number(attrs, "springref", name, file)
        if kind == "hinge" and degree:
            rest = math.radians(rest)
        cls = attrs.get("__class__")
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
    if frictional:
        notes.append(f"frictionloss on {', '.join(frictional)}")
    if any(len(t) for t in root.iter("tendon")):
        notes.append("tendons (<tendon>)")
    return MJCFDescription(root.get("model", ""), passive, gears, notes, floating)


def _default_classes(root: Element) -> dict[str, dict[str, dict[str, str]]]:
    """class -> element tag -> attributes, each class with its parents' attributes."""
    classes: dict[str, dict[str, dict[str, str]]] = {}

    def visit(default: Element, inherited: dict[str, dict[str, str]], top: bool) -> None:
        name = default.get("class", "main" if top else "")
        own = {tag: dict(attrs) for tag, attrs in inherited.items()}
        for child in default:
            if child.tag != "default":
                # MuJoCo keeps one actuator default per class, set by any shortcut element
                tag = "actuator" if child.tag in ACTUATOR_TAGS else child.tag
                own.setdefault(tag, {}).update(child.attrib)
        classes[name] = own
        for child in default.findall("default"):
            visit(child, own, False)

    for default in root.findall("default"):
        visit(default, {}, True)
    classes.setdefault("main", {})
    return classes


def _joints(root: Element, classes: dict, file: str) -> dict[str, tuple[str, dict[str, str]]]:
    """Joint name -> (body name, attributes with the default classes applied)."""
    joints: dict[str, tuple[str, dict[str, str]]] = {}

    def visit(element: Element, childclass: str, body: str) -> None:
        for child in element:
            if child.tag in ("body", "frame"):
                name = child.get("name", body) if child.tag == "body" else body
                visit(child, child.get("childclass", childclass), name)
            elif child.tag in ("joint", "freejoint"):
                cls = child.get("class", childclass)
                if cls not in classes:
                    raise URDFError(
                        f"joint uses class '{cls}', which no <default> defines",
                        file=file,
                        element=f"body '{body}'",
                    )
                attrs = dict(classes[cls].get("joint", {}))
                attrs.update(child.attrib)
                attrs["__class__"] = cls
                if child.tag == "freejoint":
                    attrs["type"] = "free"
                attrs.setdefault("type", "hinge")
                name = child.get("name")
                if not name:
                    if attrs["type"] == "free":
                        name = f"{body}_freejoint"
                    else:
                        raise PassiveJointError(
                            f"a {attrs['type']} joint in body '{body}' has no name",
                            file=file,
                            hint="give every joint a name='...'",
                        )
                joints[name] = (body, attrs)

    for worldbody in root.findall("worldbody"):
        visit(worldbody, "main", "world")
    return joints


def _actuators(
    root: Element, classes: dict, joints: dict, file: str
) -> tuple[dict[str, float], list[str]]:
    gears: dict[str, float] = {}
    other: list[str] = []
    for section in root.findall("actuator"):
        for element in section:
            if element.tag not in ACTUATOR_TAGS:
                continue
            cls = element.get("class", "main")
            if cls not in classes:
                raise URDFError(
                    f"<{element.tag}> uses class '{cls}', which no <default> defines", file=file
                )
            attrs = dict(classes[cls].get("actuator", {}))
            attrs.update(element.attrib)
            label = f"<{element.tag} name='{attrs.get('name', '')}'>"
            joint = attrs.get("joint")
            if joint is None:
                raise UnsupportedModelError(
                    f"{label} drives no joint (tendon, site or body transmission)",
                    file=file,
                    hint="the toolkit's motors act on joints: give joint='...'",
                )
            if joint not in joints:
                raise URDFError(f"{label} names no joint '{joint}'", file=file)
            if joint in gears:
                raise URDFError(
                    f"two actuators drive joint '{joint}'",
                    file=file,
                    hint="keep one actuator per joint",
                )
            try:
                gear = float(attrs.get("gear", "1").split()[0])
            except (ValueError, IndexError):
                gear = math.nan
            if not math.isfinite(gear) or gear == 0:
                raise URDFError(
                    f"{label} has gear {attrs.get('gear')!r}: a finite nonzero number needed",
                    file=file,
                )
            gears[joint] = gear
            if element.tag not in EXACT_ACTUATORS:
                other.append(f"{label} on {joint}")
    notes = []
    if other:
        notes.append(
            "actuators other than <motor> are taken as torque motors (their gains and "
            f"biases are not modelled): {', '.join(other)}"
        )
    return gears, notes


def _number(attrs: dict[str, str], key: str, joint: str, file: str) -> float:
    raw = attrs.get(key, "0")
    try:
        value = float(raw)
    except ValueError:
        value = math.nan
    if not math.isfinite(value):
        raise PassiveJointError(f"{key}={raw!r} is not a finite number", joint=joint, file=file)
    return value


__all__ = ["MJCFDescription", "is_mjcf", "read_mjcf"]
