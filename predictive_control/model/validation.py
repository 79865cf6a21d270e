"""Physical validity of a robot file, checked on the raw text before any parser reads it.

A URDF parser replaces a value it cannot read by 0 (a ``nan`` inertia becomes a massless
link, with an error line that scrolls past), and a negative mass only fails deep inside a
solve. So every number that defines the dynamics is read here from the XML attributes
themselves, and a file that cannot describe a physical arm is refused before any
computation, naming the file, the element and the fix:

* every number finite (a ``nan`` or ``inf`` anywhere is an error);
* a link's mass >= 0, and > 0 unless its inertia is zero too (a massless link);
* its inertia positive semidefinite and satisfying the triangle inequality of the
  principal moments (I_1 + I_2 >= I_3 for every ordering), within :data:`INERTIA_REL_TOL`;
* the tree (checked first, :mod:`.urdf_tree`): links and joints named once each, URDF
  joint types, parent and child links that exist, one root link, no loop, a ``<limit>``
  with ``effort`` and ``velocity`` on every revolute and prismatic joint (what urdfdom,
  Pinocchio's parser, refuses with only a console line), and the link elements urdfdom
  drops with only a console line (an ``<inertial>`` without a complete ``<inertia>``, a
  ``<visual>`` or ``<collision>`` without a readable ``<geometry>``, a second
  ``<inertial>``, ``<limit>``, ``<axis>``, ... where URDF allows one);
* joint axes non-zero;
* position limits with lower < upper (lower == upper, as exporters write for "no
  limit", is read as no position range, with a note), effort and velocity limits >= 0;
* ``<dynamics>`` damping and friction (URDF), ``stiffness``, ``damping``, ``armature`` and
  ``frictionloss`` (MJCF) >= 0.

An inconsistent inertia (not positive semidefinite, triangle inequality missed, a massless
link with an inertia) is an error on a link that moves; on a link welded to the world it
cannot enter the dynamics and is named in a note instead (``example-robot-data``'s TIAGo
has such an antenna link). :func:`validate_urdf` and :func:`validate_mjcf` collect them
from the raw file and :func:`check_inertias` decides once Pinocchio's model says which links
move; it also checks every moving body's inertia in the built model, for inertias a file
gives in a form not read here (MJCF geometry with a density).
"""

from __future__ import annotations

import math
from collections.abc import Iterator
from dataclasses import dataclass, field
from xml.etree.ElementTree import Element

import numpy as np
import pinocchio as pin

from ..errors import ModelError, PassiveJointError
from .urdf_tree import (
    URDF_INERTIA_ATTRIBUTES,
    check_single_elements,
    check_urdf_links,
    check_urdf_tree,
)

INERTIA_ABS_TOL = 1e-15
"""Absolute slack of the inertia checks [kg m^2]: entries of 1e-35 to 1e-20 (rounding dust
of a zero inertia in a CAD export, as in iCub's head and ankles) lie far below the inertia
of any part an arm is built of (a 1 mg, 1 mm part: ~1e-13 kg m^2)."""
INERTIA_REL_TOL = 1e-6
"""Relative slack of the inertia checks (PSD and triangle inequality), as a fraction of the
trace: CAD exports round inertias to 6-9 significant digits, so an inertia that is valid
before rounding may miss the inequalities by ~1e-9 of its trace; 1e-6 leaves a margin and
still refuses every physically wrong inertia (those miss by a fraction of the trace)."""

INERTIA_HINT = (
    "give the link's inertia about its centre of mass: a symmetric positive semidefinite "
    "matrix whose principal moments satisfy I1 + I2 >= I3 (e.g. a solid box of mass m and "
    "sides a, b, c has ixx = m (b^2 + c^2) / 12)"
)


def _numbers(raw: str | None, count: int | None) -> list[float] | None:
    """The whitespace-separated numbers of an attribute, or None when they do not parse."""
    if raw is None:
        return None
    try:
        values = [float(x) for x in raw.split()]
    except ValueError:
        return None
    if count is not None and len(values) != count:
        return None
    return values


@dataclass(frozen=True)
class InertiaIssue:
    """A physically inconsistent inertia in the file: on a moving link it is an error."""

    link: str
    element: str
    message: str


@dataclass
class FileIssues:
    """What the raw file's check found that needs the built model to judge, and notes.

    Attributes:
        inertias: Inconsistent inertias, by link (body) name.
        notes: Readings to tell the user (e.g. lower == upper read as no position range).
    """

    inertias: list[InertiaIssue] = field(default_factory=list)
    notes: list[str] = field(default_factory=list)


class _Checker:
    """Raises a :class:`ModelError` naming the file and the element; collects issues."""

    def __init__(self, file: str):
        self.file = file
        self.issues = FileIssues()

    def fail(self, element: str, message: str, hint: str, joint: str | None = None) -> None:
        """Raise; a spring or damper value (``joint`` given) as a PassiveJointError."""
        if joint is not None:
            raise PassiveJointError(message, joint=joint, file=self.file, hint=hint)
        raise ModelError(message, file=self.file, element=element, hint=hint)

    def vector(
        self,
        element: str,
        owner: Element,
        attribute: str,
        count: int | None,
        default: str,
        joint: str | None = None,
    ) -> list[float]:
        """The attribute's numbers, all finite (``default`` when it is absent)."""
        raw = owner.get(attribute, default)
        values = _numbers(raw, count)
        shape = "a number" if count == 1 else f"{count or 'several'} numbers"
        if values is None:
            hint = f"write {attribute} as {shape}" + ("" if count == 1 else " separated by spaces")
            self.fail(element, f"<{owner.tag}> {attribute}={raw!r} is not {shape}", hint, joint)
        if not all(math.isfinite(v) for v in values):
            self.fail(
                element,
                f"<{owner.tag}> {attribute}={raw!r} is not finite",
                f"give {attribute} as finite numbers",
                joint,
            )
        return values

    def number(
        self,
        element: str,
        owner: Element,
        attribute: str,
        default: str | None = None,
        minimum: float | None = None,
        what: str = "",
        joint: str | None = None,
    ) -> float | None:
        """The attribute's value, finite and >= ``minimum`` (None when absent, no default).
        ``joint``: the value is a spring or damper's (errors are PassiveJointErrors)."""
        if owner.get(attribute) is None and default is None:
            return None
        (value,) = self.vector(element, owner, attribute, 1, default or "0", joint)
        if minimum is not None and value < minimum:
            self.fail(
                element,
                f"<{owner.tag}> {attribute}={value:g} is negative",
                f"{what or attribute} must be >= {minimum:g}",
                joint,
            )
        return value

    def inertia(self, link: str, element: str, mass: float, matrix: np.ndarray, where: str) -> None:
        """A negative mass is an error; an inconsistent inertia is collected for the link."""
        if mass < 0:
            self.fail(
                element,
                f"mass {mass:g} kg is negative",
                f"a link's mass is >= 0 kg: fix the mass in {where}",
            )
        message = inertia_inconsistency(mass, matrix, where)
        if message is not None:
            self.issues.inertias.append(InertiaIssue(link, element, message))


def inertia_inconsistency(mass: float, matrix: np.ndarray, where: str) -> str | None:
    """Why a link's (mass [kg], 3x3 inertia about its centre of mass [kg m^2]) cannot be a
    physical body, or None: a massless link with an inertia, an inertia that is not
    symmetric or not positive semidefinite, or principal moments that miss the triangle
    inequality (each within :data:`INERTIA_ABS_TOL` + :data:`INERTIA_REL_TOL` x trace)."""
    matrix = np.asarray(matrix, dtype=float)
    size = float(np.max(np.abs(matrix)))
    if not math.isfinite(size):
        return f"the inertia in {where} is not finite"
    if mass == 0 and size > INERTIA_ABS_TOL:
        return f"mass 0 kg with a nonzero inertia in {where}"
    if size == 0.0:
        return None
    # The checks on the inertia scaled to unit size: the same inequalities, no overflow
    # for entries near the largest double (a fuzzed 9e307 kg m^2).
    unit = matrix / size
    slack = INERTIA_ABS_TOL / size + INERTIA_REL_TOL * float(np.sum(np.abs(np.diag(unit))))
    if np.max(np.abs(unit - unit.T)) > slack:
        return f"the inertia in {where} is not symmetric"
    moments = np.linalg.eigvalsh(0.5 * (unit + unit.T))
    shown = ", ".join(f"{size * m:.4g}" for m in moments)
    if moments[0] < -slack:
        return f"the inertia in {where} is not positive semidefinite (principal moments {shown})"
    if moments[0] + moments[1] < moments[2] - slack:
        first, second, third = (f"{size * m:.4g}" for m in moments)
        return (
            f"the inertia in {where} violates the triangle inequality (principal moments "
            f"{shown}: {first} + {second} < {third})"
        )
    return None


def validate_urdf(root: Element, file: str) -> FileIssues:
    """Refuse a URDF whose links or joints cannot describe a physical arm.

    Args:
        root: The parsed ``<robot>`` element.
        file: The file name for the messages.

    Returns:
        The inconsistent inertias (for :func:`check_inertias`) and notes.

    Raises:
        ModelError: The first invalid value, naming the file, the link or joint, the
            element and the fix.
    """
    check_urdf_tree(root, file)
    check_single_elements(root, file)
    check_urdf_links(root, file)
    check = _Checker(file)
    for link in root.findall("link"):
        name = link.get("name", "")
        element = f"link '{name}'"
        for inertial in link.findall("inertial"):
            _urdf_origin(check, element, inertial)
            mass_element = inertial.find("mass")
            if mass_element is None:
                check.fail(element, "<inertial> without <mass>", "add <mass value='M'/> in kg")
            if mass_element.get("value") is None:
                check.fail(element, "<mass> without value", "write <mass value='M'/> in kg")
            mass = check.number(element, mass_element, "value", what="the mass")
            inertia = inertial.find("inertia")
            values = {a: check.number(element, inertia, a) for a in URDF_INERTIA_ATTRIBUTES}
            matrix = np.array(
                [
                    [values["ixx"], values["ixy"], values["ixz"]],
                    [values["ixy"], values["iyy"], values["iyz"]],
                    [values["ixz"], values["iyz"], values["izz"]],
                ]
            )
            check.inertia(name, element, mass, matrix, "<inertial><inertia>")
    for joint in root.findall("joint"):
        _urdf_joint(check, joint)
    return check.issues


def _urdf_origin(check: _Checker, element: str, owner: Element) -> None:
    origin = owner.find("origin")
    if origin is not None:
        check.vector(element, origin, "xyz", 3, "0 0 0")
        check.vector(element, origin, "rpy", 3, "0 0 0")


def _urdf_joint(check: _Checker, joint: Element) -> None:
    kind = joint.get("type", "")
    element = f"joint '{joint.get('name', '')}'"
    _urdf_origin(check, element, joint)
    axis = joint.find("axis")
    if axis is not None and kind not in ("fixed", "floating"):
        xyz = check.vector(element, axis, "xyz", 3, "1 0 0")
        if not any(xyz):
            check.fail(
                element,
                "<axis xyz='0 0 0'> has no direction",
                "give the joint axis a nonzero direction, e.g. xyz='0 0 1'",
            )
    limit = joint.find("limit")
    if limit is not None:
        for attribute in ("effort", "velocity"):
            check.number(element, limit, attribute, minimum=0.0, what=f"the {attribute} limit")
        lower = check.number(element, limit, "lower")
        upper = check.number(element, limit, "upper")
        bounded = kind in ("revolute", "prismatic")
        if bounded and lower is not None and upper is not None:
            if lower > upper:
                check.fail(
                    element,
                    f"<limit lower={lower:g} upper={upper:g}>: lower is above upper",
                    "give lower < upper, or make the joint fixed if it cannot move",
                )
            if lower == upper:
                check.issues.notes.append(
                    f"{element}: <limit lower={lower:g} upper={upper:g}> read as no position "
                    "range (exporters write equal bounds for none; give lower < upper for one)"
                )
    dynamics = joint.find("dynamics")
    if dynamics is not None:
        name = joint.get("name", "")
        for attribute in ("damping", "friction"):
            check.number(
                element,
                dynamics,
                attribute,
                minimum=0.0,
                what=f"the {attribute} coefficient",
                joint=name if attribute == "damping" else None,
            )
    mimic = joint.find("mimic")
    if mimic is not None:
        if not mimic.get("joint"):
            check.fail(element, "<mimic> names no joint",
                       "write <mimic joint='LEADER' multiplier='..' offset='..'/>")  # fmt: skip
        check.number(element, mimic, "multiplier")
        check.number(element, mimic, "offset")
    safety = joint.find("safety_controller")
    if safety is not None:
        if safety.get("k_velocity") is None:
            check.fail(element, "<safety_controller> without k_velocity",
                       "URDF requires k_velocity='..' in <safety_controller>: add it, or "
                       "remove the element, which the toolkit does not read")  # fmt: skip
        for attribute in ("k_velocity", "k_position", "soft_lower_limit", "soft_upper_limit"):
            check.number(element, safety, attribute)
    calibration = joint.find("calibration")
    if calibration is not None:
        for attribute in ("rising", "falling"):
            check.number(element, calibration, attribute)


MJCF_JOINT_COEFFICIENTS = ("stiffness", "damping", "armature", "frictionloss")
"""MJCF joint attributes that are coefficients: finite and >= 0."""


def validate_mjcf(root: Element, file: str) -> FileIssues:
    """Refuse an MJCF file whose bodies or joints cannot describe a physical arm.

    Every ``<inertial>`` (mass, ``diaginertia`` or ``fullinertia``, position), every
    ``<joint>`` element, defaults included (axis, range, coefficients, ``springref``,
    ``ref``), and the ``mass`` / ``density`` of every ``<geom>``.

    Returns:
        The inconsistent inertias (for :func:`check_inertias`) and notes.

    Raises:
        ModelError: The first invalid value, naming the file, the body or joint and the fix.
    """
    check = _Checker(file)
    for body in root.iter("body"):
        if len(body.findall("inertial")) > 1:
            check.fail(f"body '{body.get('name', '')}'", "2 or more <inertial> elements",
                       "keep one: MuJoCo allows one <inertial> per body")  # fmt: skip
    for body, element in _with_body(root):
        label = f"body '{body}'"
        if element.tag == "inertial":
            check.vector(label, element, "pos", 3, "0 0 0")
            if element.get("mass") is None:
                check.fail(label, "<inertial> without mass", "give <inertial mass='M' .../>")
            mass = check.number(label, element, "mass", what="the mass")
            matrix = _mjcf_inertia(check, label, element)
            check.inertia(body, label, mass, matrix, "<inertial>")
        elif element.tag == "geom":
            for attribute in ("mass", "density"):
                check.number(label, element, attribute, minimum=0.0)
        elif element.tag == "joint":
            name = element.get("name")
            joint = f"joint '{name}'" if name else f"a joint of {label}"
            spring = name or None
            for attribute in MJCF_JOINT_COEFFICIENTS:
                is_spring = attribute in ("stiffness", "damping")
                check.number(
                    joint, element, attribute, minimum=0.0, joint=spring if is_spring else None
                )
            for attribute in ("springref", "ref"):
                check.number(
                    joint, element, attribute, joint=spring if attribute == "springref" else None
                )
            if element.get("axis") is not None:
                axis = check.vector(joint, element, "axis", 3, "0 0 1")
                if not any(axis):
                    check.fail(
                        joint,
                        "axis='0 0 0' has no direction",
                        "give the joint axis a nonzero direction, e.g. axis='0 0 1'",
                    )
            if element.get("range") is not None:
                lower, upper = check.vector(joint, element, "range", 2, "0 0")
                if lower > upper and element.get("limited") != "false":
                    check.fail(
                        joint,
                        f"range='{element.get('range')}': lower is above upper",
                        "give range='LOWER UPPER' with LOWER < UPPER, or drop the range",
                    )
    return check.issues


def _with_body(root: Element) -> Iterator[tuple[str, Element]]:
    """(enclosing body name or 'default class', element) for every element of the file."""

    def visit(element: Element, body: str) -> Iterator[tuple[str, Element]]:
        for child in element:
            name = body
            if child.tag == "body":
                name = child.get("name", body)
            elif child.tag == "default":
                name = f"default class '{child.get('class', 'main')}'"
            yield name, child
            yield from visit(child, name)

    yield from visit(root, "world")


def _mjcf_inertia(check: _Checker, label: str, element: Element) -> np.ndarray:
    if element.get("fullinertia") is not None:
        xx, yy, zz, xy, xz, yz = check.vector(label, element, "fullinertia", 6, "")
        return np.array([[xx, xy, xz], [xy, yy, yz], [xz, yz, zz]])
    if element.get("diaginertia") is not None:
        return np.diag(check.vector(label, element, "diaginertia", 3, ""))
    check.fail(
        label,
        "<inertial> without diaginertia or fullinertia",
        "give diaginertia='IXX IYY IZZ' or fullinertia='...'",
    )
    raise AssertionError  # unreachable: fail raises


def check_inertias(model: pin.Model, issues: FileIssues, file: str) -> list[str]:
    """Judge the file's inconsistent inertias by whether their links move, and check the
    inertia of every moving body of the built model (links welded together summed).

    Args:
        model: The model Pinocchio built from the file (before any joint is locked).
        issues: What :func:`validate_urdf` / :func:`validate_mjcf` collected.
        file: The file name for the messages.

    Returns:
        Notes: the file's readings and the inconsistent inertias of links welded to the
        world (they do not enter the dynamics).

    Raises:
        ModelError: An inconsistent inertia on a link that moves, or a moving body whose
            inertia in the built model is not finite or not a physical inertia.
    """
    welded, notes = [], list(issues.notes)
    for issue in issues.inertias:
        frame = model.getFrameId(issue.link) if model.existFrame(issue.link) else None
        if frame is not None and model.frames[frame].parentJoint == 0:
            welded.append(f"link '{issue.link}' ({issue.message})")
            continue
        raise ModelError(issue.message, file=file, element=issue.element, hint=INERTIA_HINT)
    if welded:
        notes.append(
            "inconsistent inertias of links welded to the world, which do not enter the "
            f"dynamics: {'; '.join(welded)}"
        )
    for jid in range(1, model.njoints):
        inertia = model.inertias[jid]
        element = f"the body moved by joint '{model.names[jid]}'"
        values = np.concatenate([[inertia.mass], inertia.lever, inertia.inertia.ravel()])
        if not np.all(np.isfinite(values)):
            raise ModelError(
                "its inertia is not finite",
                file=file,
                element=element,
                hint="check the masses and inertias of the links on this joint",
            )
        message = inertia_inconsistency(float(inertia.mass), inertia.inertia, "the model")
        if message is not None or inertia.mass < 0:
            raise ModelError(
                message or f"mass {inertia.mass:g} kg is negative",
                file=file,
                element=element,
                hint=INERTIA_HINT,
            )
    return notes


__all__ = [
    "INERTIA_ABS_TOL",
    "INERTIA_REL_TOL",
    "FileIssues",
    "InertiaIssue",
    "check_inertias",
    "inertia_inconsistency",
    "validate_mjcf",
    "validate_urdf",
]
