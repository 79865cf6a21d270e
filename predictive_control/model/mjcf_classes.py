"""MJCF's defaults, compiler settings and joints, resolved as MuJoCo's compiler does.

An element's attributes are its own over those of its ``<default>`` class: its ``class``,
else (joints) the ``childclass`` of the nearest enclosing body or frame, else the top-level
``main`` class; a nested class inherits its parent's attributes. MuJoCo keeps one actuator
default per class, which any actuator element in the ``<default>`` sets: a ``<motor>``
there makes it a plain gain-1 actuator, a servo shortcut (``<position>``, ...) a servo,
recorded under :data:`SERVO_KEY` so that a ``<general>`` of that class is seen to inherit it.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from xml.etree.ElementTree import Element

from ..errors import PassiveJointError, URDFError
from .mjcf_attributes import ACTUATOR, ACTUATOR_TAGS

SERVO_KEY = "__servo__"
"""Key of an actuator default set by a servo shortcut (the shortcut's tag)."""
CLASS_KEY = "__class__"
"""Key of an element's resolved class name."""
MOTOR_DEFAULTS = {"dyntype": "none", "gaintype": "fixed", "gainprm": "1", "biastype": "none"}
"""What a ``<motor>`` in a ``<default>`` sets besides its own attributes."""

Classes = dict[str, dict[str, dict[str, str]]]
"""class -> element kind (``joint``, ``actuator``) -> attributes."""


@dataclass(frozen=True)
class Compiler:
    """The ``<compiler>`` settings that change what the file means.

    Attributes:
        degree: Angles in degrees (MJCF's default) rather than radians.
        autolimits: Ranges switch their limits on (MuJoCo >= 2.3.3's default, True);
            without it a range needs its ``...limited`` attribute.
    """

    degree: bool = True
    autolimits: bool = True

    @classmethod
    def of(cls, root: Element) -> Compiler:
        """The settings of a parsed file (later ``<compiler>`` elements win)."""
        degree, autolimits = True, True
        for compiler in root.iter("compiler"):
            if compiler.get("angle") is not None:
                degree = compiler.get("angle") != "radian"
            if compiler.get("autolimits") is not None:
                autolimits = compiler.get("autolimits") == "true"
        return cls(degree, autolimits)


def default_classes(root: Element) -> Classes:
    """Every ``<default>`` class with its parents' attributes (see the module docstring)."""
    classes: Classes = {}

    def visit(default: Element, inherited: dict[str, dict[str, str]], top: bool) -> None:
        name = default.get("class", "main" if top else "")
        own = {tag: dict(attrs) for tag, attrs in inherited.items()}
        for child in default:
            if child.tag == "default":
                continue
            if child.tag not in ACTUATOR_TAGS:
                own.setdefault(child.tag, {}).update(child.attrib)
                continue
            actuator = own.setdefault("actuator", {})
            if child.tag == "motor":
                actuator.pop(SERVO_KEY, None)
                actuator.update(MOTOR_DEFAULTS)
            elif child.tag != "general":
                actuator[SERVO_KEY] = child.tag
            actuator.update(child.attrib)
        classes[name] = own
        for child in default.findall("default"):
            visit(child, own, False)

    for default in root.findall("default"):
        visit(default, {}, True)
    classes.setdefault("main", {})
    return classes


def actuator_attributes(element: Element, classes: Classes, file: str) -> dict[str, str]:
    """An actuator element's attributes over its class's actuator default.

    A ``<motor>`` takes only the shared attributes from the default (MuJoCo resets the
    gain, bias and dynamics of every shortcut).

    Raises:
        URDFError: The class is not defined.
    """
    cls = element.get("class", "main")
    if cls not in classes:
        raise URDFError(
            f"<{element.tag}> uses class '{cls}', which no <default> defines", file=file
        )
    inherited = dict(classes[cls].get("actuator", {}))
    if element.tag == "motor":
        inherited = {k: v for k, v in inherited.items() if k in ACTUATOR}
    inherited.update(element.attrib)
    inherited[CLASS_KEY] = cls
    return inherited


MJCF_JOINT_TYPES = ("hinge", "slide", "ball", "free")
"""The joint types of MJCF."""


def joints(root: Element, classes: Classes, file: str) -> dict[str, tuple[str, dict[str, str]]]:
    """Joint name -> (body name, attributes with the default classes applied)."""
    found: dict[str, tuple[str, dict[str, str]]] = {}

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
                attrs = dict(classes[cls].get("joint", {})) if child.tag == "joint" else {}
                attrs.update(child.attrib)
                attrs[CLASS_KEY] = cls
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
                if attrs["type"] not in MJCF_JOINT_TYPES:
                    raise URDFError(
                        f"type {attrs['type']!r} is not an MJCF joint type",
                        file=file,
                        element=f"joint '{name}'",
                        hint=f"write type= one of {', '.join(MJCF_JOINT_TYPES)}",
                    )
                if name in found:
                    raise URDFError(
                        f"the joint name is used twice (in bodies '{found[name][0]}' and '{body}')",
                        file=file,
                        element=f"joint '{name}'",
                        hint="rename one of them (MuJoCo requires unique names)",
                    )
                found[name] = (body, attrs)

    for worldbody in root.findall("worldbody"):
        visit(worldbody, "main", "world")
    return found


def numbers(attrs: dict[str, str], key: str, default: str, where: str, file: str) -> list[float]:
    """An attribute's values as finite floats (the default's when absent).

    Raises:
        URDFError: A value is not a finite number.
    """
    raw = attrs.get(key, default)
    try:
        values = [float(x) for x in raw.split()]
    except ValueError:
        values = [math.nan]
    if not values or not all(math.isfinite(x) for x in values):
        raise URDFError(f"{key}={raw!r} is not a list of finite numbers", file=file, element=where)
    return values


def is_limited(
    attrs: dict[str, str], flag: str, key: str, compiler: Compiler, where: str, file: str
) -> tuple[bool, list[float]]:
    """MuJoCo's rule for a range: limited when ``flag="true"``, or ``"auto"`` (the default)
    with a range whose lower bound is below its upper; with ``autolimits="false"`` an
    ``auto`` flag beside a nonzero range is an error, as in MuJoCo's compiler.

    Returns:
        (limited, [lower, upper]).

    Raises:
        URDFError: An unknown flag value, a range that is not two numbers, the compiler's
            autolimits error, or a limited range with lower >= upper.
    """
    value = attrs.get(flag, "auto")
    if value not in ("true", "false", "auto"):
        raise URDFError(f"{flag}={value!r}: use true, false or auto", file=file, element=where)
    bounds = numbers(attrs, key, "0 0", where, file)
    if len(bounds) != 2:
        raise URDFError(
            f"{key} needs two numbers, got {attrs.get(key)!r}", file=file, element=where
        )
    has_range = bounds != [0.0, 0.0]
    if value == "auto" and has_range and not compiler.autolimits:
        raise URDFError(
            f"has {key} but no {flag}, and the compiler's autolimits is false",
            file=file,
            element=where,
            hint=f'give {flag}="true" or "false", as MuJoCo requires',
        )
    limited = value == "true" or (value == "auto" and bounds[0] < bounds[1])
    if limited and bounds[0] >= bounds[1]:
        raise URDFError(
            f"{key}={attrs.get(key, '0 0')!r} is empty (lower >= upper)", file=file, element=where
        )
    return limited, bounds


__all__ = ["Compiler", "actuator_attributes", "default_classes", "is_limited", "joints"]
