"""Passive spring-damper joints: the URDF extension and its command-line form.

URDF has ``<dynamics damping>`` but neither a stiffness nor a spring rest position, and
Pinocchio's ``rnea``/``aba`` ignore ``model.damping``. The toolkit therefore reads passive
joints itself (see ``robots/README.md``)::

    <robot name="arm" xmlns:pc="urn:predictive-control:urdf:1">
      <joint name="A3" type="revolute">
        ...
        <dynamics damping="2.0"/>                           <!-- c [N m s/rad] -->
        <pc:passive stiffness="10.0" rest_position="0.0"/>  <!-- k [N m/rad], q_rest [rad] -->
      </joint>
    </robot>

A joint is passive if and only if it carries ``<pc:passive>``. The torque of a passive joint
is ``-k (q - q_rest) - c v`` (computed in one place: :meth:`Robot.passive_torque`).

The file is parsed with ``defusedxml`` and DTDs forbidden, so entity expansion attacks
(billion laughs) and external entities are rejected before anything is expanded or read.
"""

from __future__ import annotations

import math
import re
from dataclasses import dataclass
from pathlib import Path
from xml.etree.ElementTree import Element

import defusedxml.ElementTree as SafeET
from defusedxml import DefusedXmlException

from ..errors import PassiveJointError, URDFError

PC_NAMESPACE = "urn:predictive-control:urdf:1"
"""XML namespace of the passive-joint extension."""

MOVABLE_JOINT_TYPES = ("revolute", "continuous", "prismatic")


@dataclass(frozen=True)
class PassiveJoint:
    """A joint driven by a linear spring-damper instead of a motor.

    Attributes:
        name: Joint name in the URDF.
        stiffness: Spring stiffness k [N m/rad] (revolute) or [N/m] (prismatic), >= 0.
        damping: Damping coefficient c [N m s/rad] or [N s/m], >= 0.
        rest_position: Spring rest position q_rest [rad] or [m].
    """

    name: str
    stiffness: float = 0.0
    damping: float = 0.0
    rest_position: float = 0.0

    def __post_init__(self) -> None:
        for field, value in (
            ("stiffness", self.stiffness),
            ("damping", self.damping),
            ("rest_position", self.rest_position),
        ):
            if not isinstance(value, (int, float)) or not math.isfinite(value):
                raise PassiveJointError(
                    f"{field} must be a finite number, got {value!r}", joint=self.name
                )
        if self.stiffness < 0 or self.damping < 0:
            raise PassiveJointError(
                f"stiffness and damping must be >= 0, got k={self.stiffness}, c={self.damping}",
                joint=self.name,
                hint="a negative spring or damper would feed energy into the arm",
            )


@dataclass(frozen=True)
class URDFJoint:
    """What the toolkit needs to know of one URDF joint."""

    name: str
    type: str
    has_axis: bool
    damping: float


def parse_urdf_xml(text: str, file: str = "<string>") -> Element:
    """Parse URDF text safely (no DTD, no entities) and check the root element.

    Raises:
        URDFError: Not XML, entity definitions present, or the root is not ``<robot>``.
    """
    try:
        root = SafeET.fromstring(text, forbid_dtd=True, forbid_entities=True)
    except DefusedXmlException as exc:
        raise URDFError(
            f"XML with a DTD or entity definitions is refused ({type(exc).__name__})",
            file=file,
            hint="remove the <!DOCTYPE>/<!ENTITY> declarations; URDF needs none",
        ) from None
    except SafeET.ParseError as exc:
        raise URDFError(f"not well-formed XML: {exc}", file=file) from None
    if root.tag != "robot":
        raise URDFError(
            f"root element is <{root.tag}>, not <robot>",
            file=file,
            hint="a URDF file starts with <robot name='...'>",
        )
    return root


def read_urdf_text(path: str | Path) -> str:
    """Read a URDF file, with errors that name the file."""
    p = Path(path)
    if not p.exists():
        raise URDFError("file not found", file=str(p), hint="check the path or the robot name")
    if p.is_dir():
        raise URDFError("is a directory, not a URDF file", file=str(p))
    try:
        return p.read_text(encoding="utf-8")
    except UnicodeDecodeError:
        raise URDFError("not a text file (UTF-8 expected)", file=str(p)) from None
    except OSError as exc:
        raise URDFError(f"cannot be read: {exc.strerror}", file=str(p)) from None


def urdf_joints(root: Element) -> dict[str, URDFJoint]:
    """The joints of a parsed URDF, by name."""
    joints: dict[str, URDFJoint] = {}
    for j in root.findall("joint"):
        name = j.get("name", "")
        dyn = j.find("dynamics")
        damping = 0.0
        if dyn is not None and dyn.get("damping") is not None:
            damping = _number(dyn.get("damping"), "damping", name, None, allow_any=True)
        joints[name] = URDFJoint(
            name=name,
            type=j.get("type", ""),
            has_axis=j.find("axis") is not None,
            damping=damping,
        )
    return joints


def _number(
    raw: str | None, field: str, joint: str, file: str | None, allow_any: bool = False
) -> float:
    try:
        value = float(raw)  # type: ignore[arg-type]
    except (TypeError, ValueError):
        raise PassiveJointError(
            f"{field}={raw!r} is not a number", joint=joint, file=file
        ) from None
    if not allow_any and not math.isfinite(value):
        raise PassiveJointError(f"{field}={raw!r} is not finite", joint=joint, file=file)
    return value


def read_passive_joints(root: Element, file: str = "<string>") -> dict[str, PassiveJoint]:
    """Read every ``<pc:passive>`` element of a parsed URDF (rules of ``robots/README.md``).

    Args:
        root: The ``<robot>`` element from :func:`parse_urdf_xml`.
        file: File name used in error messages.

    Returns:
        Passive joints by joint name, damping taken from ``<dynamics damping>``.

    Raises:
        PassiveJointError: Extension on an unknown, fixed or floating joint, on a
            continuous joint without axis, or with negative / non-finite numbers.
    """
    tag = f"{{{PC_NAMESPACE}}}passive"
    joints = urdf_joints_checked(root, file)
    passive: dict[str, PassiveJoint] = {}
    for element in root.iter(tag):
        owner = _owner_joint(root, element)
        if owner is None:
            raise PassiveJointError("<pc:passive> must be a child of a <joint> element", file=file)
        name = owner.get("name", "")
        info = joints[name]
        if info.type not in MOVABLE_JOINT_TYPES:
            raise PassiveJointError(
                f"<pc:passive> on a joint of type '{info.type}'",
                joint=name,
                file=file,
                hint="only revolute, continuous and prismatic joints can carry a spring",
            )
        if info.type == "continuous" and not info.has_axis:
            raise PassiveJointError(
                "<pc:passive> on a continuous joint without <axis>",
                joint=name,
                file=file,
                hint="give the joint an <axis xyz='...'/> so the spring acts about it",
            )
        stiffness = _number(element.get("stiffness", "0"), "stiffness", name, file)
        rest = _number(element.get("rest_position", "0"), "rest_position", name, file)
        if not math.isfinite(info.damping):
            raise PassiveJointError(
                f"<dynamics damping> = {info.damping} is not finite", joint=name, file=file
            )
        try:
            passive[name] = PassiveJoint(name, stiffness, info.damping, rest)
        except PassiveJointError as exc:
            raise PassiveJointError(exc.reason, joint=name, file=file, hint=exc.hint) from None
    return passive


def urdf_joints_checked(root: Element, file: str) -> dict[str, URDFJoint]:
    """Like :func:`urdf_joints` but with errors naming the file (and the joint once)."""
    try:
        return urdf_joints(root)
    except PassiveJointError as exc:
        raise PassiveJointError(exc.reason, joint=exc.joint, file=file, hint=exc.hint) from None


def _owner_joint(root: Element, element: Element) -> Element | None:
    for j in root.findall("joint"):
        if element in list(j):
            return j
    return None


_SPEC = re.compile(r"^\s*([^:\s]+)\s*:(.*)$")


def parse_passive_spec(spec: str) -> PassiveJoint:
    """Parse the command-line form ``JOINT:K:C[:Q_REST]`` of a passive joint.

    Args:
        spec: e.g. ``"A3:10:2"`` or ``"elbow_joint:50:1.5:0.2"``; K in [N m/rad],
            C in [N m s/rad], Q_REST in [rad].

    Raises:
        PassiveJointError: Malformed text or invalid numbers.
    """
    match = _SPEC.match(spec)
    fields = match.group(2).split(":") if match else []
    if match is None or len(fields) not in (2, 3):
        raise PassiveJointError(
            f"cannot read passive-joint specification {spec!r}",
            hint="write JOINT:K:C or JOINT:K:C:Q_REST, e.g. A3:10:2",
        )
    name = match.group(1)
    values = []
    for label, raw in zip(("stiffness K", "damping C", "rest position Q_REST"), fields):
        try:
            values.append(float(raw))
        except ValueError:
            raise PassiveJointError(
                f"{label} {raw!r} in {spec!r} is not a number", joint=name
            ) from None
    return PassiveJoint(name, *values)
