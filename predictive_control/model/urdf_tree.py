"""The tree of a URDF, checked before Pinocchio reads it.

urdfdom, Pinocchio's URDF parser, refuses a file whose links and joints do not form one
named tree (or whose revolute and prismatic joints lack their ``<limit>``) with a line on
the console and an exception that names neither the element nor the fix ("The XML stream
does not contain a valid URDF model"). :func:`check_urdf_tree` finds the same faults on
the parsed XML first and raises a :class:`~predictive_control.errors.ModelError` that
does. (It is called by :func:`~predictive_control.model.validation.validate_urdf`.)
"""

from __future__ import annotations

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
