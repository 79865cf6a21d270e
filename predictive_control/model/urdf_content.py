"""URDF content that changes the dynamics beyond what the toolkit reads as springs.

Three kinds, each handled so that nothing is dropped without a word:

* **Mimic joints** (``<mimic joint="..." multiplier offset>``): Pinocchio 4.1 builds them
  (``mimic=True``), but its ``aba`` and ``computeRNEADerivatives``, which the simulator and
  the controller's linearisation use, refuse models with mimic joints. So each mimic group
  (a joint and the joints that mimic it) is locked at positions that satisfy the mimic
  relation, with a note saying so (:func:`mimic_locks`).
* **A floating base**: a ``floating``/``planar`` joint in the file, a robot that
  ``example-robot-data``'s own loaders load with a free-flyer root joint, or an SRDF beside
  the file that declares a floating ``<virtual_joint>``. Welding such a base to the world
  gives a different robot, so it is refused unless asked for (:func:`floating_base`).
* **Everything else that Pinocchio ignores and a simulator would apply**: ``<dynamics
  friction>``, damping on motor-driven joints, non-standard ``<dynamics>`` attributes,
  transmission reductions, Gazebo joint tags, a joint's elements of other XML
  namespaces (other tools' extensions) and ``<safety_controller>`` soft limits (ROS
  controllers' margins inside ``<limit>``); :func:`ignored_dynamics` names them.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path
from xml.etree.ElementTree import Element

import defusedxml.ElementTree as SafeET
from defusedxml import DefusedXmlException

from ..errors import URDFError
from .gazebo_springs import gazebo_joint_notes
from .passive_joints import PC_NAMESPACE

FLOATING_ERD_FOLDERS = frozenset(
    {
        "a1_description", "anymal_b_simple_description", "anymal_c_simple_description",
        "b1_description", "bolt_description", "borinot_description", "cassie_description",
        "go1_description", "go2_description", "hector_description", "hextilt_description",
        "hyq_description", "icub_description", "iris_description", "laikago_description",
        "pr2_description", "quadruped_description", "romeo_description",
        "simple_humanoid_description", "solo_description", "talos_data",
    }
)  # fmt: skip
"""Folders of example-robot-data whose robots its loaders (``robots_loader.py``, 6.x) build
with a free-flyer root joint."""
FIXED_ERD_FILES = frozenset({"talos_left_arm.urdf"})
"""Files in those folders that the loaders build with a fixed base."""

DYNAMICS_ATTRIBUTES = ("damping", "friction")
"""The attributes of ``<dynamics>`` in the URDF specification."""


@dataclass(frozen=True)
class Mimic:
    """``q_follower = multiplier * q_leader + offset`` [rad or m]."""

    follower: str
    leader: str
    multiplier: float
    offset: float


def mimic_joints(root: Element, file: str) -> dict[str, Mimic]:
    """The ``<mimic>`` relations of a parsed URDF, by follower name.

    A ``<mimic>`` inside a fixed joint relates nothing (the joint cannot move; TALOS's
    gripper has such joints) and is left out; :func:`fixed_mimics` names them for a note.

    Raises:
        URDFError: A mimic without ``joint``, naming an unknown joint, with a non-finite
            number, or whose leader itself mimics another joint.
    """
    names = {j.get("name", "") for j in root.findall("joint")}
    found = {}
    for joint in root.findall("joint"):
        element = joint.find("mimic")
        if element is None or joint.get("type") == "fixed":
            continue
        name = joint.get("name", "")
        leader = element.get("joint", "")
        where = f"joint '{name}'"
        if leader not in names:
            raise URDFError(
                f"<mimic joint='{leader}'> names no joint of the file", file=file, element=where
            )
        values = []
        for attribute, default in (("multiplier", "1"), ("offset", "0")):
            raw = element.get(attribute, default)
            try:
                values.append(float(raw))
            except ValueError:
                values.append(math.nan)
            if not math.isfinite(values[-1]):
                raise URDFError(
                    f"<mimic {attribute}={raw!r}> is not a finite number",
                    file=file,
                    element=where,
                )
        found[name] = Mimic(name, leader, *values)
    for mimic in found.values():
        if mimic.leader in found:
            raise URDFError(
                f"mimics '{mimic.leader}', which itself mimics '{found[mimic.leader].leader}'",
                file=file,
                element=f"joint '{mimic.follower}'",
                hint="let every mimic joint follow a joint that does not mimic",
            )
    return found


def fixed_mimics(root: Element) -> list[str]:
    """Fixed joints that carry a ``<mimic>`` (which cannot act: the joint does not move)."""
    return [
        j.get("name", "")
        for j in root.findall("joint")
        if j.get("type") == "fixed" and j.find("mimic") is not None
    ]


def mimic_locks(
    root: Element, file: str, locked: dict[str, float]
) -> tuple[dict[str, float], str | None]:
    """Positions that lock every mimic group consistently, and the note saying so.

    The leader keeps a position given in ``locked``; else it follows from a follower's
    given position; else it is 0 (clipped into the joint's limits). Followers get
    ``multiplier * leader + offset``.

    Args:
        root: The ``<robot>`` element.
        file: File name used in messages.
        locked: Positions the user asked for [rad or m].

    Returns:
        (positions of the leaders and followers [rad or m], one-line note or None).

    Raises:
        URDFError: Given positions that break a mimic relation.
    """
    mimics = mimic_joints(root, file)
    fixed = fixed_mimics(root)
    fixed_note = (
        f"<mimic> on fixed joints, which do not move, has no effect: {_names(fixed)}"
        if fixed
        else None
    )
    if not mimics:
        return {}, fixed_note
    limits = _limits(root)
    groups: dict[str, list[Mimic]] = {}
    for mimic in mimics.values():
        groups.setdefault(mimic.leader, []).append(mimic)
    positions: dict[str, float] = {}
    for leader, followers in groups.items():
        value = locked.get(leader)
        for m in followers:
            if m.follower in locked and m.multiplier != 0:
                implied = (locked[m.follower] - m.offset) / m.multiplier
                if value is not None and not math.isclose(implied, value, abs_tol=1e-12):
                    raise URDFError(
                        f"--lock {m.follower}={locked[m.follower]:g} and {leader}={value:g} "
                        f"break the mimic relation {m.follower} = {m.multiplier:g} {leader} "
                        f"+ {m.offset:g}",
                        file=file,
                        hint="lock the leader only; its mimic joints follow",
                    )
                value = implied
        if value is None:
            lower, upper = limits.get(leader, (-math.inf, math.inf))
            value = min(max(0.0, lower), upper)
        positions[leader] = value
        for m in followers:
            positions[m.follower] = m.multiplier * value + m.offset
    shown = "; ".join(
        f"{leader} at {positions[leader]:g} with "
        + ", ".join(f"{m.follower} at {positions[m.follower]:g}" for m in followers)
        for leader, followers in groups.items()
    )
    note = (
        f"mimic joints are locked, not modelled (Pinocchio's aba and RNEA derivatives do not "
        f"support them): {shown}; --lock LEADER=VALUE sets another position"
    )
    return positions, note if fixed_note is None else f"{note} | {fixed_note}"


def _limits(root: Element) -> dict[str, tuple[float, float]]:
    out = {}
    for joint in root.findall("joint"):
        limit = joint.find("limit")
        if limit is None or joint.get("type") == "continuous":
            continue
        try:
            out[joint.get("name", "")] = (
                float(limit.get("lower", "-inf")),
                float(limit.get("upper", "inf")),
            )
        except ValueError:
            continue
    return out


def floating_base(root: Element, path: Path) -> str | None:
    """Why the URDF at ``path`` describes a floating-base robot, or None."""
    for joint in root.findall("joint"):
        if joint.get("type") in ("floating", "planar"):
            return f"its joint '{joint.get('name', '')}' is of type '{joint.get('type')}'"
    parts = path.resolve().parts
    if "example-robot-data" in parts and path.name not in FIXED_ERD_FILES:
        folder = next((p for p in parts if p in FLOATING_ERD_FOLDERS), None)
        if folder is not None:
            return "example-robot-data loads it with a free-flyer root joint"
    root_link = _root_link(root)
    for srdf in (path.parent.parent / "srdf" / f"{path.stem}.srdf", path.with_suffix(".srdf")):
        if not srdf.is_file():
            continue
        try:
            tree = SafeET.parse(str(srdf), forbid_dtd=True)
        except (DefusedXmlException, SafeET.ParseError, OSError):
            continue
        for vj in tree.getroot().iter("virtual_joint"):
            if vj.get("type") in ("floating", "planar") and vj.get("child_link") == root_link:
                return (
                    f"{srdf.name} declares a {vj.get('type')} virtual joint "
                    f"'{vj.get('name', '')}' for its base link '{root_link}'"
                )
    return None


def _root_link(root: Element) -> str | None:
    child_elements = (j.find("child") for j in root.findall("joint"))
    children = {c.get("link") for c in child_elements if c is not None}
    for link in root.findall("link"):
        if link.get("name") not in children:
            return link.get("name")
    return None


def ignored_dynamics(root: Element, passive: set[str], locked: set[str] = frozenset()) -> list[str]:
    """What Pinocchio ignores, a simulator such as Gazebo applies, and the toolkit does not
    model: one entry per kind, naming the joints.

    Args:
        root: The ``<robot>`` element.
        passive: Names of the passive joints (their damping is modelled).
        locked: Names of locked joints (they do not move: their friction and damping do
            nothing).
    """
    friction, damping, extra = [], [], {}
    for joint in root.findall("joint"):
        name = joint.get("name", "")
        dyn = joint.find("dynamics")
        if dyn is None or name in locked:
            continue
        if _nonzero(dyn.get("friction")):
            friction.append(name)
        if _nonzero(dyn.get("damping")) and name not in passive:
            damping.append(name)
        for attribute in dyn.attrib:
            if attribute not in DYNAMICS_ATTRIBUTES:
                extra.setdefault(attribute, []).append(name)
    notes = []
    if friction:
        notes.append(f"Coulomb friction <dynamics friction> on {_names(friction)}")
    if damping:
        notes.append(
            f"<dynamics damping> on the motor-driven joints {_names(damping)} (the motors "
            "are taken to supply it)"
        )
    if extra:
        joints = sorted({j for names in extra.values() for j in names})
        notes.append(f"non-standard <dynamics {', '.join(sorted(extra))}> on {_names(joints)}")
    reductions = []
    for transmission in root.iter("transmission"):
        for element in transmission.iter("mechanicalReduction"):
            if _nonzero(element.text, reference=1.0):
                reductions.append(f"{transmission.get('name', '?')}: {element.text.strip()}")
    if reductions:
        notes.append(f"transmission reductions ({', '.join(reductions)})")
    foreign = {}
    for joint in root.findall("joint"):
        if joint.get("name", "") in locked:
            continue
        for element in joint:
            tag = element.tag if isinstance(element.tag, str) else ""
            if tag.startswith("{") and not tag.startswith(f"{{{PC_NAMESPACE}}}"):
                uri, local = tag[1:].split("}", 1)
                foreign.setdefault(f"<{local}> ({uri})", []).append(joint.get("name", ""))
    if foreign:
        parts = [f"{what} on {_names(names)}" for what, names in sorted(foreign.items())]
        notes.append(f"elements of other namespaces in <joint>, not read: {'; '.join(parts)}")
    soft = [
        joint.get("name", "")
        for joint in root.findall("joint")
        if joint.find("safety_controller") is not None and joint.get("name", "") not in locked
    ]
    if soft:
        notes.append(
            f"<safety_controller> soft limits on {_names(soft)} (a ROS controller's margins, "
            "not read: the joint limits are <limit>'s)"
        )
    notes.extend(gazebo_joint_notes(root))
    return notes


def _nonzero(raw: str | None, reference: float = 0.0) -> bool:
    if raw is None:
        return False
    try:
        return float(raw) != reference
    except ValueError:
        return True


def _names(names: list[str]) -> str:
    return ", ".join(names) if len(names) <= 6 else f"{', '.join(names[:6])}, ... ({len(names)})"
