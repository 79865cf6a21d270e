"""What one robot file gives: its Pinocchio model and everything read beside it.

The first seam of :func:`~predictive_control.model.robot.load_robot`: a URDF or MJCF
file checked (:mod:`.validation`), built by Pinocchio, its springs read in every form
(``<pc:passive>``, Gazebo's, MJCF's), its mimic joints, floating base, motors' gears and
limits, its visual geometry and what it has that is not modelled, in one
:class:`RobotFile`.
"""

from __future__ import annotations

import contextlib
import io
import re
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field, replace
from pathlib import Path
from xml.etree import ElementTree as ET
from xml.etree.ElementTree import Element

import numpy as np
import pinocchio as pin

from ..errors import PassiveJointError, UnsupportedModelError, URDFError
from .gazebo_springs import read_gazebo_springs
from .mjcf import is_mjcf, read_mjcf
from .mjcf_include import expand_includes, expanded_file, moving_top_bodies
from .mjcf_inertia import compiler_inertia_sources, mujoco_inertias
from .mjcf_placement import restore_root_placement, restore_site_placements
from .motor_limits import MotorLimit, urdf_motor_limits
from .passive_joints import (
    PassiveJoint,
    parse_urdf_xml,
    parse_xml,
    read_passive_joints,
    urdf_joints_checked,
)
from .urdf_content import floating_base, ignored_dynamics, mimic_locks
from .validation import check_inertias, validate_mjcf, validate_urdf


def show_passive(pj: PassiveJoint) -> str:
    """``k=.., c=.., q_rest=..`` of a passive joint, for messages."""
    return f"k={pj.stiffness:g}, c={pj.damping:g}, q_rest={pj.rest_position:g}"


def read_robot_file(path: Path, text: str, root: Element, file: str) -> RobotFile:
    """The content of a URDF or MJCF file (by its root element).

    Raises:
        URDFError, PassiveJointError, ModelError, UnsupportedModelError: with the file,
            the element and the fix.
    """
    if is_mjcf(root):
        return read_mjcf_file(path, expand_includes(root, path, file), file)
    return read_urdf_file(path, text, file)


@dataclass
class RobotFile:
    """What one robot file gives: the model and everything read beside it."""

    name: str
    source: str
    model: pin.Model
    passive: dict[str, PassiveJoint]
    joint_types: dict[str, str]
    ignored: Callable[[set[str], set[str]], list[str]]
    """(passive joints, locked joints) -> what the file has that is not modelled."""
    floating: str | None
    visuals: Callable[[pin.Model, list[str]], tuple[pin.GeometryModel | None, str]]
    gears: dict[str, float] = field(default_factory=dict)
    limits: dict[str, MotorLimit] | None = None
    """MJCF: the actuators' limits by joint; None: the URDF's ``<limit effort>``."""
    ranges: dict[str, tuple[float, float]] | None = None
    """MJCF: the limited joints' ranges [rad or m]; None: the URDF's ``<limit>`` (in the
    model)."""
    mimic_locks: Callable[[dict[str, float]], dict[str, float]] = lambda locked: {}
    mimic_note: str = ""
    checks: list[str] = field(default_factory=list)
    """Notes of the validity check (:mod:`.validation`): readings and welded links."""

    def gear(self, joint: str) -> float:
        """Joint torque per unit input of the joint's motor (1 when the file gives none)."""
        return self.gears.get(joint, 1.0)

    def motor_limits(self, model: pin.Model, actuated: list[str]) -> tuple[MotorLimit, ...]:
        """The file's torque limits of the motor-driven joints (of the final model)."""
        if self.limits is None:
            return urdf_motor_limits(model, actuated, self.source)
        return tuple(self.limits[j] for j in actuated if j in self.limits)


def read_urdf_file(path: Path, text: str, file: str) -> RobotFile:
    """A URDF's model, springs (``<pc:passive>``, Gazebo), mimic locks and notes."""
    root = parse_urdf_xml(text, file)
    issues = validate_urdf(root, file)
    declared = merge_declarations(
        [read_passive_joints(root, file), read_gazebo_springs(root, file)], file
    )
    try:
        model = pin.buildModelFromXML(text)
    except Exception as exc:  # Pinocchio raises plain RuntimeError/ValueError
        raise URDFError(f"Pinocchio cannot build a model: {exc}", file=file) from None
    content = RobotFile(
        name=root.get("name", path.stem),
        source=file,
        model=model,
        passive=declared,
        joint_types={n: j.type for n, j in urdf_joints_checked(root, file).items()},
        ignored=lambda passive, locked: ignored_dynamics(root, passive, locked),
        floating=floating_base(root, path),
        visuals=lambda m, dirs: _load_visuals(m, text, dirs),
        checks=check_inertias(model, issues, file),
    )
    note: list[str] = []

    def locks(locked: dict[str, float]) -> dict[str, float]:
        positions, line = mimic_locks(root, file, locked)
        note[:] = [line] if line else []
        content.mimic_note = line or ""
        return positions

    content.mimic_locks = locks
    return content


def read_mjcf_file(path: Path, root, file: str) -> RobotFile:
    """An MJCF file's model (Pinocchio, with what its parser leaves out put back: the
    welded root body's placement, site placements, the actuators' rotor inertia, the
    gravity, the body inertias MuJoCo's compiler computes (:mod:`.mjcf_inertia`)),
    springs, motors and notes (:mod:`.mjcf`)."""
    issues = validate_mjcf(root, file)
    description = read_mjcf(root, file)
    with expanded_file(root, path) as readable:
        try:
            model = pin.buildModelFromMJCF(str(readable))
        except Exception as exc:  # Pinocchio raises plain RuntimeError/ValueError
            raise URDFError(f"Pinocchio cannot build a model: {exc}", file=file) from None
    names = {model.names[j]: model.joints[j].shortname() for j in range(1, model.njoints)}
    missing = [
        n for n, kind in description.joint_types.items() if n not in names and kind != "free"
    ]
    if missing:
        raise UnsupportedModelError(
            f"Pinocchio's MJCF parser builds no joint {', '.join(missing)} (it builds only "
            "the first body under <worldbody> and its subtree)",
            file=file,
            hint="put every moving body under one top-level body",
        )
    compiled = compiler_inertia_sources(root)
    if compiled:
        model = mujoco_inertias(model, path, compiled, file)
    checks = check_inertias(model, issues, file)
    if compiled:
        checks.append(f"body inertias computed by MuJoCo's compiler: {'; '.join(compiled)}")
    degree = description.compiler.degree
    if len(moving_top_bodies(root)) <= 1:  # else the root is WORLD_BODY, at the origin
        model = restore_root_placement(model, root, degree, file)
    model = restore_site_placements(model, root, degree, file)
    for joint, motor in description.motors.items():
        model.armature[model.joints[model.getJointId(joint)].idx_v] += motor.armature
    model.gravity.linear = np.array(description.gravity)

    def visuals(m: pin.Model, dirs: list[str]) -> tuple[pin.GeometryModel | None, str]:
        captured = io.StringIO()
        try:
            with contextlib.redirect_stderr(captured), expanded_file(root, path) as readable:
                return pin.buildGeomFromMJCF(m, str(readable), pin.GeometryType.VISUAL), ""
        except Exception as exc:
            first = str(exc).strip().splitlines()[0] if str(exc).strip() else type(exc).__name__
            return None, f"visual geometry could not be loaded ({first}); the viewer draws frames"

    return RobotFile(
        name=description.name or path.stem,
        source=file,
        model=model,
        passive=description.passive,
        joint_types={},
        ignored=lambda passive, locked: list(description.notes),
        floating=description.floating,
        visuals=visuals,
        gears=description.gears,
        limits={j: m.limit for j, m in description.motors.items() if m.limit is not None},
        ranges=description.ranges,
        checks=checks,
    )


def merge_declarations(
    forms: Sequence[Mapping[str, PassiveJoint]], file: str
) -> dict[str, PassiveJoint]:
    """One :class:`PassiveJoint` per joint from several forms of declaration in one file.

    Raises:
        PassiveJointError: Two forms declare one joint with different values; the message
            names both.
    """
    merged: dict[str, PassiveJoint] = {}
    for form in forms:
        for name, pj in form.items():
            old = merged.get(name)
            if old is None:
                merged[name] = pj
            elif old == pj:
                merged[name] = replace(old, source=f"{old.source} and {pj.source}")
            else:
                raise PassiveJointError(
                    f"two spring declarations disagree ({old.source}: {show_passive(old)}; "
                    f"{pj.source}: {show_passive(pj)})",
                    joint=name,
                    file=file,
                    hint="keep one of them",
                )
    return merged


MISSING_MESH = re.compile(r"Mesh (.+?) could not be found")
"""Pinocchio's message for a mesh file it cannot resolve (its path as the URDF writes it)."""
MAX_MISSING_MESHES = 50
"""Most missing meshes left out one by one before the visuals are given up."""


def _load_visuals(
    model: pin.Model, text: str, package_dirs: list[str]
) -> tuple[pin.GeometryModel | None, str]:
    """Build the visual geometry. A mesh that cannot be found is left out with the
    ``<visual>`` elements that use it (Pinocchio would otherwise drop every visual), and
    the note names them; any other failure keeps the model, without visuals, and says why."""
    missing: list[str] = []
    while True:
        captured = io.StringIO()
        try:
            with contextlib.redirect_stderr(captured):
                geom = pin.buildGeomFromUrdfString(
                    model, text, pin.GeometryType.VISUAL, package_dirs=package_dirs
                )
        except Exception as exc:
            message = str(exc).strip()
            found = MISSING_MESH.search(message)
            if found and len(missing) < MAX_MISSING_MESHES:
                pruned = _without_mesh(text, found.group(1))
                if pruned is not None:
                    missing.append(found.group(1))
                    text = pruned
                    continue
            first = message.splitlines()[0] if message else type(exc).__name__
            return None, f"visual meshes could not be loaded ({first}); the viewer draws frames"
        if not missing:
            return geom, ""
        return geom, (
            f"visual meshes not found, their visuals left out: {', '.join(missing)} "
            "(a package:// path resolves in load_robot's package_dirs or ROS_PACKAGE_PATH, "
            "a relative one from the file's folder)"
        )


def _without_mesh(text: str, filename: str) -> str | None:
    """The URDF text without the ``<visual>`` elements whose mesh is ``filename`` (None if
    it has none: nothing to leave out)."""
    root = parse_xml(text)  # parsed safely once already: no DTD, no entities
    removed = False
    for link in root.iter("link"):
        for visual in link.findall("visual"):
            mesh = visual.find("geometry/mesh")
            if mesh is not None and mesh.get("filename") == filename:
                link.remove(visual)
                removed = True
    return ET.tostring(root, encoding="unicode") if removed else None


__all__ = ["RobotFile", "merge_declarations", "read_robot_file", "show_passive"]
