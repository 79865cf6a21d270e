"""Passive spring-damper joints: our URDF extension, its command-line form, and the one
value object (:class:`PassiveJoint`) that every spring reader returns.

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

Other forms of the same declaration have readers of their own, all returning
:class:`PassiveJoint`: Gazebo's ``<springStiffness>`` (:mod:`.gazebo_springs`), MuJoCo's
joint ``stiffness`` (:mod:`.mjcf`) and ``--passive`` (:func:`parse_passive_spec`). The
torque of a passive joint is ``-k (q - q_rest) - c v`` (computed in one place:
:meth:`Robot.passive_torque`).

Nothing in the ``pc`` namespace is skipped: an unknown element or attribute, a
``<pc:passive>`` without ``stiffness``, a namespace that looks like ours with another
URI and a joint's ``<passive>`` in no or another namespace are errors that say what to
write instead.

The file is parsed with ``defusedxml`` and DTDs forbidden, so entity expansion attacks
(billion laughs) and external entities are rejected before anything is expanded or read.
"""

from __future__ import annotations

import io
import math
import re
from dataclasses import dataclass, field
from pathlib import Path
from xml.etree.ElementTree import Element

import defusedxml.ElementTree as SafeET
from defusedxml import DefusedXmlException

from ..errors import PassiveJointError, URDFError

PC_NAMESPACE = "urn:predictive-control:urdf:1"
"""XML namespace of the passive-joint extension."""

PC_ATTRIBUTES = ("stiffness", "rest_position")
"""The attributes of ``<pc:passive>``; ``stiffness`` is required."""

MOVABLE_JOINT_TYPES = ("revolute", "continuous", "prismatic")

UNITS = {
    "revolute": ("N m/rad", "N m s/rad", "rad"),
    "continuous": ("N m/rad", "N m s/rad", "rad"),
    "prismatic": ("N/m", "N s/m", "m"),
}
"""Units of (k, c, q_rest) by joint type."""


@dataclass(frozen=True)
class PassiveJoint:
    """A joint driven by a linear spring-damper instead of a motor.

    Attributes:
        name: Joint name in the robot file.
        stiffness: Spring stiffness k [N m/rad] (revolute) or [N/m] (prismatic), >= 0.
        damping: Damping coefficient c [N m s/rad] or [N s/m], >= 0.
        rest_position: Spring rest position q_rest [rad] or [m].
        source: Where the declaration comes from (e.g. ``<pc:passive> in arm.urdf``);
            not part of equality, so the same spring read from two forms compares equal.
    """

    name: str
    stiffness: float = 0.0
    damping: float = 0.0
    rest_position: float = 0.0
    source: str = field(default="", compare=False)

    def __post_init__(self) -> None:
        for label, value in (
            ("stiffness", self.stiffness),
            ("damping", self.damping),
            ("rest_position", self.rest_position),
        ):
            if not isinstance(value, (int, float)) or not math.isfinite(value):
                raise PassiveJointError(
                    f"{label} must be a finite number, got {value!r}", joint=self.name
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


def _siblings(file: str) -> str:
    """``; robots beside it: a, b`` (the URDF files next to ``file`` that share its stem,
    as example-robot-data ships ``ur3.urdf`` beside ``ur3_robot.urdf``), or ""."""
    path = Path(file)
    try:
        names = sorted(
            q.stem for q in path.parent.glob(f"{path.stem}*.urdf") if q.name != path.name
        )
    except OSError:
        return ""
    return f"; robots beside it: {', '.join(names)}" if names else ""


XACRO_NAMESPACES = ("http://www.ros.org/wiki/xacro", "http://ros.org/wiki/xacro")
"""The namespace URIs xacro files bind their ``xacro:`` prefix to."""
XACRO_HINT = (
    "expand it first with xacro, ROS's macro tool, also on PyPI as 'xacro': xacro FILE > "
    "robot.urdf, then load robot.urdf; a $(find PACKAGE) in it needs that package's ROS "
    "workspace"
)


def _refuse_unexpanded_xacro(root: Element, file: str) -> None:
    """Refuse a xacro file (a ``xacro:`` element left, or a ``${...}`` / ``$(...)``
    substitution in an attribute), naming the first such element and its link or joint.

    Raises:
        URDFError: With the xacro command as the fix.
    """
    for child in root:
        owner = f"{child.tag} '{child.get('name', '')}'" if isinstance(child.tag, str) else ""
        for element in child.iter():
            tag = element.tag if isinstance(element.tag, str) else ""
            if any(tag.startswith(f"{{{uri}}}") for uri in XACRO_NAMESPACES):
                local = tag.split("}", 1)[1]
                raise URDFError(f"an unexpanded xacro file: <xacro:{local} "
                                f"name='{element.get('name', '')}'>", file=file,
                                hint=XACRO_HINT)  # fmt: skip
            for key, value in element.attrib.items():
                if "${" in value or "$(" in value:
                    where = owner if element is child else f"{owner}: <{tag}>"
                    raise URDFError(f"an unexpanded xacro substitution in {where}: "
                                    f"{key}='{value}'", file=file, hint=XACRO_HINT)  # fmt: skip


def parse_urdf_xml(text: str, file: str = "<string>") -> Element:
    """Parse URDF text safely (no DTD, no entities) and check the root element.

    Raises:
        URDFError: Not XML, entity definitions present, the root is not ``<robot>``, or a
            namespace looks like ours with another URI.
    """
    root = parse_xml(text, file)
    if root.tag != "robot":
        sdf = root.tag == "sdf"
        raise URDFError(
            f"root element is <{root.tag}>, not <robot>"
            + (": an SDFormat (Gazebo) file, which the toolkit does not read" if sdf else ""),
            file=file,
            hint=(
                "give the robot as URDF or MJCF, e.g. the URDF the SDF was made from or "
                "a ROS robot_description"
                if sdf
                else "a URDF file starts with <robot name='...'>, an MJCF file with <mujoco>"
            ),
        )
    if root.find("link") is None:
        macros = "xacro" in text
        raise URDFError(
            "<robot> has no <link>: there is no robot to build",
            file=file,
            hint=(
                "the file looks like a xacro macro file or its unexpanded output; run "
                "xacro on the top-level .urdf.xacro that calls the macros"
                if macros
                else "a URDF needs at least one <link name='...'>"
            )
            + _siblings(file),
        )
    _refuse_unexpanded_xacro(root, file)
    if not root.get("name"):
        raise URDFError(
            "<robot> has no name attribute",
            file=file,
            hint="URDF requires <robot name='...'> (Pinocchio refuses the file without it)",
        )
    check_namespaces(text, file)
    return root


def parse_xml(text: str, file: str = "<string>") -> Element:
    """Parse XML text safely (no DTD, no entities).

    Raises:
        URDFError: Not XML or entity definitions present.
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
    return root


def declared_namespaces(text: str) -> list[tuple[str, str]]:
    """Every ``xmlns:prefix="uri"`` declaration of a (well-formed) XML text, in order."""
    events = SafeET.iterparse(
        io.BytesIO(text.encode("utf-8")), events=("start-ns",), forbid_dtd=True
    )
    return [ns for _, ns in events]


def check_namespaces(text: str, file: str) -> None:
    """Refuse a namespace that looks like ours but has another URI (e.g. a wrong version).

    Raises:
        URDFError: ``xmlns:pc`` bound to another URI, or a ``predictive-control`` URI that
            is not :data:`PC_NAMESPACE`.
    """
    for prefix, uri in declared_namespaces(text):
        ours_by_name = prefix == "pc" or "predictive-control" in uri or "predictive_control" in uri
        if ours_by_name and uri != PC_NAMESPACE:
            raise URDFError(
                f"namespace xmlns:{prefix}={uri!r} is not the toolkit's, so its elements "
                "would be ignored",
                file=file,
                hint=f'declare xmlns:{prefix or "pc"}="{PC_NAMESPACE}"',
            )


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
    raw: str | None, label: str, joint: str, file: str | None, allow_any: bool = False
) -> float:
    try:
        value = float(raw)  # type: ignore[arg-type]
    except (TypeError, ValueError):
        raise PassiveJointError(
            f"{label}={raw!r} is not a number", joint=joint, file=file
        ) from None
    if not allow_any and not math.isfinite(value):
        raise PassiveJointError(f"{label}={raw!r} is not finite", joint=joint, file=file)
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
            continuous joint without axis, without ``stiffness``, twice on one joint, with
            an unknown attribute or child, or with negative / non-finite numbers.
        URDFError: Another element or attribute in the ``pc`` namespace, or a plain
            ``<passive>`` (no namespace) in a joint.
    """
    tag = f"{{{PC_NAMESPACE}}}passive"
    joints = urdf_joints_checked(root, file)
    _check_pc_content(root, file)
    passive: dict[str, PassiveJoint] = {}
    for owner in root.findall("joint"):
        elements = owner.findall(tag)
        if not elements:
            continue
        name = owner.get("name", "")
        if len(elements) > 1:
            raise PassiveJointError(
                f"{len(elements)} <pc:passive> elements in one joint",
                joint=name,
                file=file,
                hint="keep one <pc:passive stiffness='K' rest_position='Q'/>",
            )
        element = elements[0]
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
        unknown = sorted(a for a in element.attrib if a not in PC_ATTRIBUTES)
        if unknown:
            raise PassiveJointError(
                f"<pc:passive> has unknown attribute(s) {', '.join(unknown)}",
                joint=name,
                file=file,
                hint=f"its attributes are {' and '.join(PC_ATTRIBUTES)} "
                f"(k [{UNITS[info.type][0]}], q_rest [{UNITS[info.type][2]}])",
            )
        if "stiffness" not in element.attrib:
            raise PassiveJointError(
                "<pc:passive> without stiffness",
                joint=name,
                file=file,
                hint=f"write stiffness='K' in {UNITS[info.type][0]} "
                "(stiffness='0' for a pure damper)",
            )
        if len(element):
            raise PassiveJointError(
                f"<pc:passive> has child element <{_local(element[0].tag)}>",
                joint=name,
                file=file,
                hint="<pc:passive> takes attributes only",
            )
        stiffness = _number(element.get("stiffness"), "stiffness", name, file)
        rest = _number(element.get("rest_position", "0"), "rest_position", name, file)
        if not math.isfinite(info.damping):
            raise PassiveJointError(
                f"<dynamics damping> = {info.damping} is not finite", joint=name, file=file
            )
        try:
            passive[name] = PassiveJoint(
                name, stiffness, info.damping, rest, source=f"<pc:passive> in {file}"
            )
        except PassiveJointError as exc:
            raise PassiveJointError(exc.reason, joint=name, file=file, hint=exc.hint) from None
    return passive


def _local(tag: str) -> str:
    return tag.rsplit("}", 1)[-1]


def _check_pc_content(root: Element, file: str) -> None:
    """Refuse ``pc`` elements other than ``<pc:passive>`` in a joint, ``pc`` attributes,
    and a ``<passive>`` in a joint without namespace or in another namespace."""
    prefix = f"{{{PC_NAMESPACE}}}"
    parents = {child: parent for parent in root.iter() for child in parent}
    for element in root.iter():
        tag = element.tag if isinstance(element.tag, str) else ""
        parent = parents.get(element)
        in_joint = parent is not None and parent.tag == "joint"
        where = f"joint '{parent.get('name', '')}'" if in_joint else None
        if tag.startswith(prefix):
            if _local(tag) == "passive" and not in_joint:
                raise PassiveJointError(
                    "<pc:passive> must be a child of a <joint> element",
                    file=file,
                    hint="move it into the <joint> whose spring it describes",
                )
            if _local(tag) != "passive":
                raise URDFError(
                    f"unknown element <pc:{_local(tag)}>",
                    file=file,
                    element=where,
                    hint="the pc namespace has one element, <pc:passive stiffness='K' "
                    "rest_position='Q'/>, as a child of a movable <joint>",
                )
        elif tag == "passive" and in_joint:
            raise URDFError(
                "<passive> without the pc namespace is ignored by every URDF reader",
                file=file,
                element=where,
                hint=f'write <pc:passive .../> and declare xmlns:pc="{PC_NAMESPACE}" on <robot>',
            )
        elif tag.startswith("{") and _local(tag) == "passive" and in_joint:
            uri = tag[1:].split("}", 1)[0]
            raise URDFError(
                f"<passive> in the namespace {uri!r}, not the toolkit's, would be ignored: "
                "the joint would be taken as motor-driven",
                file=file,
                element=where,
                hint=f'bind its prefix to the toolkit\'s namespace: xmlns:pc="{PC_NAMESPACE}"',
            )
        for attribute in element.attrib:
            if attribute.startswith(prefix):
                raise URDFError(
                    f"unknown attribute pc:{_local(attribute)} on <{_local(tag)}>",
                    file=file,
                    element=where,
                    hint="springs are declared with a <pc:passive stiffness='K' "
                    "rest_position='Q'/> child of the joint",
                )


def urdf_joints_checked(root: Element, file: str) -> dict[str, URDFJoint]:
    """Like :func:`urdf_joints` but with errors naming the file (and the joint once)."""
    try:
        return urdf_joints(root)
    except PassiveJointError as exc:
        raise PassiveJointError(exc.reason, joint=exc.joint, file=file, hint=exc.hint) from None


_SPEC = re.compile(r"^\s*([^:\s]+)\s*:(.*)$")


def parse_passive_spec(spec: str) -> PassiveJoint:
    """Parse the command-line form ``JOINT:K:C[:Q_REST]`` of a passive joint.

    Args:
        spec: e.g. ``"A3:10:2"`` or ``"elbow_joint:50:1.5:0.2"``; K in [N m/rad],
            C in [N m s/rad], Q_REST in [rad] for a revolute joint, [N/m], [N s/m] and
            [m] for a prismatic one.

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
    return PassiveJoint(name, *values, source=f"--passive {spec.strip()}")
