"""Joint springs declared the Gazebo way in a URDF.

Gazebo (classic and new) converts a URDF to SDFormat and copies joint extensions from
``<gazebo reference="JOINT">`` blocks; two of them declare a joint spring::

    <gazebo reference="joint2">
      <springStiffness>10</springStiffness>   <!-- k [N m/rad] or [N/m] -->
      <springReference>0</springReference>    <!-- q_rest [rad] or [m] -->
    </gazebo>

The damping stays in the joint's ``<dynamics damping>``, as in our own ``<pc:passive>``. A
joint with a Gazebo spring is passive (it has no motor of its own), exactly as if it
carried ``<pc:passive>``; :func:`read_gazebo_springs` returns the same
:class:`~predictive_control.model.passive_joints.PassiveJoint`.

The other joint tags that sdformat's converter gives a meaning (``stopCfm``, ``stopErp``,
``fudgeFactor``, ``provideFeedback``, ``implicitSpringDamper``, ``cfmDamping``,
``preserveFixedJoint``, ``disableFixedJointLumping``) concern joint limits, solver
settings and fixed-joint lumping, none of which the toolkit's rigid-body model has; any
other tag in a joint's block is copied by Gazebo into the SDFormat joint, where it may
change the dynamics, so :func:`gazebo_joint_notes` names it.
"""

from __future__ import annotations

import math
from xml.etree.ElementTree import Element

from ..errors import PassiveJointError
from .passive_joints import MOVABLE_JOINT_TYPES, UNITS, PassiveJoint, urdf_joints_checked

SPRING_TAGS = ("springStiffness", "springReference")
"""The Gazebo joint tags that declare a spring."""

NEUTRAL_JOINT_TAGS = (
    "stopCfm",
    "stopErp",
    "fudgeFactor",
    "provideFeedback",
    "implicitSpringDamper",
    "cfmDamping",
    "preserveFixedJoint",
    "disableFixedJointLumping",
)
"""Gazebo joint tags with no counterpart in the toolkit's model (limits, solver, lumping)."""


def _joint_blocks(root: Element) -> list[tuple[str, Element]]:
    """(reference, block) of every ``<gazebo reference=...>`` directly under ``<robot>``."""
    return [(g.get("reference", ""), g) for g in root.findall("gazebo") if g.get("reference")]


def read_gazebo_springs(root: Element, file: str = "<string>") -> dict[str, PassiveJoint]:
    """The joint springs of the ``<gazebo reference>`` blocks of a parsed URDF.

    Args:
        root: The ``<robot>`` element.
        file: File name used in error messages.

    Returns:
        Passive joints by name; damping from the joint's ``<dynamics damping>``.

    Raises:
        PassiveJointError: A spring tag on a link or on a fixed/floating joint, an unknown
            reference, ``<springReference>`` without ``<springStiffness>``, a value that is
            not a finite number (or a negative stiffness), or two blocks of one joint that
            disagree.
    """
    joints = urdf_joints_checked(root, file)
    links = {link.get("name", "") for link in root.findall("link")}
    found: dict[str, dict[str, float]] = {}
    for reference, block in _joint_blocks(root):
        tags = {child.tag: child for child in block if child.tag in SPRING_TAGS}
        if not tags:
            continue
        where = f"<gazebo reference='{reference}'>"
        if reference not in joints:
            hint = (
                f"'{reference}' is a link; springs belong in a block whose reference is the "
                "joint's name"
                if reference in links
                else f"joints: {', '.join(sorted(joints))}"
            )
            raise PassiveJointError(
                f"{where} declares a spring but names no joint", file=file, hint=hint
            )
        info = joints[reference]
        if info.type not in MOVABLE_JOINT_TYPES:
            raise PassiveJointError(
                f"{where} declares a spring on a joint of type '{info.type}'",
                joint=reference,
                file=file,
                hint="only revolute, continuous and prismatic joints can carry a spring",
            )
        k_unit, _, q_unit = UNITS[info.type]
        if "springStiffness" not in tags:
            raise PassiveJointError(
                f"{where} has <springReference> but no <springStiffness>",
                joint=reference,
                file=file,
                hint=f"add <springStiffness>K</springStiffness> in {k_unit}",
            )
        values = {}
        for tag, unit in (("springStiffness", k_unit), ("springReference", q_unit)):
            if tag in tags:
                values[tag] = _value(tags[tag], tag, unit, reference, file)
        previous = found.get(reference)
        if previous is not None and previous != values:
            raise PassiveJointError(
                f"two <gazebo reference='{reference}'> blocks give different springs "
                f"({_show(previous)} and {_show(values)})",
                joint=reference,
                file=file,
                hint="keep one declaration",
            )
        found[reference] = values
    passive = {}
    for name, values in found.items():
        info = joints[name]
        if not math.isfinite(info.damping):
            raise PassiveJointError(
                f"<dynamics damping> = {info.damping} is not finite", joint=name, file=file
            )
        try:
            passive[name] = PassiveJoint(
                name,
                values["springStiffness"],
                info.damping,
                values.get("springReference", 0.0),
                source=f"Gazebo <springStiffness> in {file}",
            )
        except PassiveJointError as exc:
            raise PassiveJointError(exc.reason, joint=name, file=file, hint=exc.hint) from None
    return passive


def gazebo_joint_notes(root: Element) -> list[str]:
    """Tags of joint ``<gazebo>`` blocks that Gazebo applies and the toolkit does not model."""
    joints = {j.get("name", "") for j in root.findall("joint")}
    notes = []
    for reference, block in _joint_blocks(root):
        if reference not in joints:
            continue
        for child in block:
            if child.tag not in (*SPRING_TAGS, *NEUTRAL_JOINT_TAGS):
                notes.append(f"<gazebo reference='{reference}'><{child.tag}>")
    return notes


def _value(element: Element, tag: str, unit: str, joint: str, file: str) -> float:
    text = (element.text or "").strip()
    try:
        value = float(text)
    except ValueError:
        value = math.nan
    if not math.isfinite(value):
        raise PassiveJointError(
            f"<{tag}>{text}</{tag}> is not a finite number",
            joint=joint,
            file=file,
            hint=f"write a number in {unit}",
        )
    return value


def _show(values: dict[str, float]) -> str:
    return ", ".join(f"{k}={v:g}" for k, v in sorted(values.items()))


__all__ = ["gazebo_joint_notes", "read_gazebo_springs"]
