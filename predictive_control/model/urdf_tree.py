"""The tree of a URDF and the link elements urdfdom needs, checked before Pinocchio reads it.

urdfdom, Pinocchio's URDF parser, refuses a file whose links and joints do not form one
named tree (or whose revolute and prismatic joints lack their ``<limit>``) with a line on
the console and an exception that names neither the element nor the fix ("The XML stream
does not contain a valid URDF model"). :func:`check_urdf_tree` finds the same faults on
the parsed XML first and raises a :class:`~predictive_control.errors.ModelError` that
does. Where a link's ``<inertial>``, ``<visual>`` or ``<collision>`` is one urdfdom
cannot read, it prints a console line and Pinocchio builds the model anyway, without that
link's rotational inertia (an ``<inertial>`` without a complete ``<inertia>``: the link
becomes a point mass) or without all of its visuals (one broken ``<geometry>``):
:func:`check_urdf_links` refuses those. (Both are called by
:func:`~predictive_control.model.validation.validate_urdf`.)
"""

from __future__ import annotations

import math
from xml.etree.ElementTree import Element

from ..errors import ModelError


class _Faults:
    """Raises a :class:`ModelError` naming the file and the element."""

    def __init__(self, file: str):
        self.file = file

    def fail(self, element: str, message: str, hint: str) -> None:
        raise ModelError(message, file=self.file, element=element, hint=hint)


URDF_JOINT_TYPES = ("revolute", "continuous", "prismatic", "fixed", "floating", "planar")
"""The joint types of the URDF specification."""


def check_urdf_tree(root: Element, file: str) -> None:
    """Refuse a file whose links and joints are not one named tree, or whose limits
    urdfdom (Pinocchio's URDF parser) cannot read: unnamed or repeated links and joints,
    unknown joint types, a joint whose parent or child link is not defined, a link with two
    parent joints (which urdfdom reads into a tree of its own choosing), more than one root
    link or a link the root does not reach (a loop), a revolute or prismatic joint without
    ``<limit>``, and a ``<limit>`` without ``effort`` or ``velocity``.

    Raises:
        ModelError: The first such fault, naming the file, the joint or link and the fix.
    """
    check = _Faults(file)
    links: list[str] = []
    for link in root.findall("link"):
        name = link.get("name", "")
        if not name:
            check.fail("<link>", "a <link> has no name", "give every link a unique name='...'")
        if name in links:
            check.fail(f"link '{name}'", "the link name is used twice", "rename one of them")
        links.append(name)
    known = set(links)
    parent_of: dict[str, str] = {}
    children: dict[str, list[str]] = {}
    joints: set[str] = set()
    for joint in root.findall("joint"):
        name, kind = joint.get("name", ""), joint.get("type", "")
        element = f"joint '{name}'"
        if not name:
            check.fail("<joint>", "a <joint> has no name", "give every joint a unique name='...'")
        if name in joints:
            check.fail(element, "the joint name is used twice", "rename one of them")
        joints.add(name)
        if kind not in URDF_JOINT_TYPES:
            check.fail(element, f"type {kind!r} is not a URDF joint type",
                       f"write type= one of {', '.join(URDF_JOINT_TYPES)}")  # fmt: skip
        ends = {}
        for end in ("parent", "child"):
            tag = joint.find(end)
            ends[end] = "" if tag is None else tag.get("link", "")
            if not ends[end]:
                check.fail(element, f"no <{end} link='...'/>",
                           f"name the joint's {end} link: <{end} link='LINK'/>")  # fmt: skip
            if ends[end] not in known:
                listed = ", ".join(links[:12]) + (", ..." if len(links) > 12 else "")
                check.fail(element, f"its {end} link {ends[end]!r} is not defined",
                           f"define <link name='{ends[end]}'/> or name one of the links: "
                           f"{listed}")  # fmt: skip
        child = ends["child"]
        if child in parent_of:
            check.fail(element, f"link {child!r} is already the child of joint "
                       f"{parent_of[child]!r}",
                       "a URDF is a tree: give each link at most one parent joint")  # fmt: skip
        parent_of[child] = name
        children.setdefault(ends["parent"], []).append(child)
        limit = joint.find("limit")
        if limit is None and kind in ("revolute", "prismatic"):
            check.fail(element, f"a {kind} joint without <limit>",
                       "URDF requires <limit lower='..' upper='..' effort='..' velocity='..'/> "
                       "on revolute and prismatic joints; add one (effort='0': no torque "
                       "limit), or make an unbounded revolute joint type='continuous'")  # fmt: skip
        if limit is not None:
            for attribute in ("effort", "velocity"):
                if limit.get(attribute) is None:
                    check.fail(element, f"<limit> without {attribute}",
                               "URDF requires both effort='..' (the motor's limit [N m or "
                               "N], 0 for none) and velocity='..' [rad/s or m/s] in "
                               "<limit>")  # fmt: skip
    roots = [name for name in links if name not in parent_of]
    if len(roots) > 1:
        check.fail(f"links {', '.join(repr(r) for r in roots[:4])}",
                   f"{len(roots)} root links (links with no parent joint)",
                   "a URDF is one tree: join every link but one to a parent joint")  # fmt: skip
    if links and not roots:
        check.fail("<robot>", "every link has a parent joint: the joints form a loop",
                   "a URDF is a tree: one link (the base) must be no joint's child")  # fmt: skip
    if roots:
        reached, stack = {roots[0]}, [roots[0]]
        while stack:
            for child in children.get(stack.pop(), []):
                if child not in reached:
                    reached.add(child)
                    stack.append(child)
        stray = [name for name in links if name not in reached]
        if stray:
            check.fail(f"link {stray[0]!r}", "the joints form a loop that the root does not reach",
                       "a URDF is a tree: remove the joint that closes the loop")  # fmt: skip


URDF_INERTIA_ATTRIBUTES = ("ixx", "ixy", "ixz", "iyy", "iyz", "izz")
"""The attributes of ``<inertia>``, all six required by urdfdom."""
URDF_SHAPES = {
    "box": (("size", 3),),
    "cylinder": (("radius", 1), ("length", 1)),
    "sphere": (("radius", 1),),
    "mesh": (("filename", 0),),
}
"""The geometry shapes of the URDF specification and their required attributes (name,
count of numbers; 0: text)."""


SINGLE_ELEMENTS = {
    "link": ("inertial",),
    "inertial": ("origin", "mass", "inertia"),
    "joint": ("parent", "child", "origin", "axis", "limit", "dynamics", "mimic",
              "calibration", "safety_controller"),
}  # fmt: skip
"""Elements URDF allows once in their parent (urdfdom reads the first and drops the rest)."""


def check_single_elements(root: Element, file: str) -> None:
    """Refuse a link, inertial or joint with two of an element URDF allows once (two
    ``<inertial>`` in a link, two ``<limit>`` in a joint, ...): urdfdom, and so Pinocchio,
    would read the first and drop the others without a word.

    Raises:
        ModelError: Naming the file, the link or joint, the element and the fix.
    """
    check = _Faults(file)
    for kind in ("link", "joint"):
        for owner in root.findall(kind):
            element = f"{kind} '{owner.get('name', '')}'"
            parents = [owner, *(owner.findall("inertial") if kind == "link" else [])]
            for parent in parents:
                for tag in SINGLE_ELEMENTS[parent.tag]:
                    count = len(parent.findall(tag))
                    if count > 1:
                        inside = "" if parent is owner else f" in its <{parent.tag}>"
                        check.fail(element, f"{count} <{tag}> elements{inside}",
                                   f"keep one: URDF allows one <{tag}> there, and the "
                                   "parser reads the first and drops the others")  # fmt: skip


def check_urdf_links(root: Element, file: str) -> None:
    """Refuse a link whose ``<inertial>`` lacks ``<inertia>`` or one of its six
    attributes, or whose ``<visual>`` or ``<collision>`` has no readable ``<geometry>``
    (none, empty, an unknown shape, a shape without its size attributes or with the
    wrong count of numbers): urdfdom drops such an element, and Pinocchio then reads the
    link as a point mass or without its visuals (module docstring).

    Raises:
        ModelError: The first such fault, naming the file, the link, the element and the fix.
    """
    check = _Faults(file)
    for link in root.findall("link"):
        element = f"link '{link.get('name', '')}'"
        for inertial in link.findall("inertial"):
            inertia = inertial.find("inertia")
            if inertia is None:
                check.fail(element, "<inertial> without <inertia>",
                           "add <inertia ixx='..' ixy='..' ixz='..' iyy='..' iyz='..' "
                           "izz='..'/> [kg m^2] about the centre of mass, all zero for a "
                           "point mass")  # fmt: skip
            missing = [a for a in URDF_INERTIA_ATTRIBUTES if inertia.get(a) is None]
            if missing:
                check.fail(element, f"<inertia> without {', '.join(missing)}",
                           "URDF requires all six of ixx, ixy, ixz, iyy, iyz, izz [kg m^2]: "
                           "write the missing ones, 0 for the products of inertia in a "
                           "principal axis frame")  # fmt: skip
        for kind in ("visual", "collision"):
            for number, item in enumerate(link.findall(kind), start=1):
                _check_geometry(check, f"{element}, <{kind}> {number}", item)


def _check_geometry(check: _Faults, element: str, item: Element) -> None:
    geometry = item.find("geometry")
    shapes = [] if geometry is None else [c for c in geometry if isinstance(c.tag, str)]
    if not shapes:
        where = "no <geometry>" if geometry is None else "an empty <geometry>"
        check.fail(element, f"{where}",
                   "give it one shape: <geometry><box size='x y z'/></geometry>, or "
                   "<cylinder radius length>, <sphere radius>, <mesh filename>; or remove "
                   "the element")  # fmt: skip
    shape = shapes[0]
    if shape.tag not in URDF_SHAPES:
        check.fail(element, f"<{shape.tag}> is not a URDF geometry",
                   f"use one of {', '.join(f'<{s}>' for s in URDF_SHAPES)}")  # fmt: skip
    for attribute, count in URDF_SHAPES[shape.tag]:
        raw = shape.get(attribute)
        if raw is None or not raw.strip():
            check.fail(element, f"<{shape.tag}> without {attribute}",
                       f"URDF requires {attribute}='..' in <{shape.tag}>")  # fmt: skip
        if count and not _is_numbers(raw, count):
            shape_text = "a number" if count == 1 else f"{count} numbers"
            check.fail(element, f"<{shape.tag} {attribute}={raw!r}> is not {shape_text}",
                       f"write {attribute} as {shape_text} [m]")  # fmt: skip
    scale = shape.get("scale") if shape.tag == "mesh" else None
    if scale is not None and not _is_numbers(scale, 3):
        check.fail(element, f"<mesh scale={scale!r}> is not 3 numbers",
                   "write scale as 3 numbers separated by spaces")  # fmt: skip


def _is_numbers(raw: str, count: int) -> bool:
    parts = raw.split()
    try:
        values = [float(p) for p in parts]
    except ValueError:
        return False
    return len(values) == count and all(math.isfinite(v) for v in values)
