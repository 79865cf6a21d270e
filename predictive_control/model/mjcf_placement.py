"""The placement of an MJCF file's welded root body, which Pinocchio 4.1 drops.

When the first body under ``<worldbody>`` has no joint (a fixed base, e.g. Cassie's pelvis
at ``pos="0 0 1.1"``), Pinocchio's MJCF parser up to 4.1 places it at the world origin
with the identity orientation (pinocchio issue #2782, fixed by pull request #2934): the
whole tree moves, and with a rotated base gravity acts in the wrong direction. Whether the
installed Pinocchio does so is probed once on a two-body file
(:func:`pinocchio_drops_root_placement`); if it does, :func:`restore_root_placement`
puts the placement MuJoCo gives that body (``pos`` and ``quat`` / ``axisangle`` /
``euler`` / ``xyaxes`` / ``zaxis``, in the compiler's angle unit and Euler sequence) in
front of every joint and frame that hangs from the world.
"""

from __future__ import annotations

import functools
import math
import tempfile
from pathlib import Path
from xml.etree.ElementTree import Element

import numpy as np
import pinocchio as pin

from ..errors import URDFError
from .mjcf_include import moving_top_bodies

PROBE = """<mujoco><worldbody><body name="base" pos="0 0 1">
<inertial pos="0 0 0" mass="1" diaginertia="1 1 1"/><body name="link">
<joint name="j" type="hinge"/><inertial pos="0 0 0" mass="1" diaginertia="1 1 1"/>
</body></body></worldbody></mujoco>"""
"""A welded base 1 m above the world origin with one jointed link below it."""


@functools.cache
def pinocchio_drops_root_placement() -> bool:
    """Whether this Pinocchio's MJCF parser ignores a welded root body's placement."""
    with tempfile.TemporaryDirectory() as folder:
        path = Path(folder) / "probe.xml"
        path.write_text(PROBE, encoding="utf-8")
        model = pin.buildModelFromMJCF(str(path))
    return abs(model.jointPlacements[1].translation[2] - 1.0) > 1e-12


def restore_root_placement(model: pin.Model, root: Element, degree: bool, file: str) -> pin.Model:
    """``model`` with its welded root body where the file puts it (a copy; ``model``
    itself when there is nothing to restore)."""
    body = _root_body(root)
    if body is None or body.find("joint") is not None or body.find("freejoint") is not None:
        return model
    placement = body_placement(body, degree, _euler_sequence(root), file)
    if placement.isIdentity() or not pinocchio_drops_root_placement():
        return model
    model = model.copy()
    for jid in range(1, model.njoints):
        if model.parents[jid] == 0:
            model.jointPlacements[jid] = placement * model.jointPlacements[jid]
    for fid in range(1, model.nframes):
        frame = model.frames[fid]
        if frame.parentJoint == 0:
            frame.placement = placement * frame.placement
            model.frames[fid] = frame
    return model


def restore_site_placements(model: pin.Model, root: Element, degree: bool, file: str) -> pin.Model:
    """``model`` with a frame for each named ``<site>`` at its body frame times the site's
    own placement (and those of the ``<frame>`` elements around it): Pinocchio 4.1
    misplaces the sites of a body welded to a welded body and drops those of the root body
    and of ``<frame>`` elements."""
    sequence = _euler_sequence(root)
    model = model.copy()

    def visit(element: Element, body: str, offset: pin.SE3) -> None:
        for child in element:
            if child.tag == "body":
                visit(child, child.get("name", ""), pin.SE3.Identity())
            elif child.tag == "frame":
                visit(child, body, offset * body_placement(child, degree, sequence, file))
            elif child.tag == "site" and child.get("name") and body:
                _place(
                    model,
                    child.get("name"),
                    body,
                    offset * body_placement(child, degree, sequence, file),
                )

    for worldbody in root.findall("worldbody"):
        visit(worldbody, "", pin.SE3.Identity())
    return model


def _place(model: pin.Model, site: str, body: str, local: pin.SE3) -> None:
    """Put the site's frame at its body's frame times ``local`` (adding the frame where
    Pinocchio built none: it drops the sites of a welded root body and of ``<frame>``)."""
    frames = list(enumerate(model.frames))
    sites = [i for i, f in frames if f.name == site and f.type == pin.FrameType.OP_FRAME]
    bodies = [i for i, f in frames if f.name == body and f.type == pin.FrameType.BODY]
    if len(bodies) != 1 or len(sites) > 1 or any(f.name == site for _, f in frames) != bool(sites):
        return  # (a name Pinocchio made unique or gave another frame: left as it is)
    parent = model.frames[bodies[0]]
    placement = parent.placement * local
    if not sites:
        model.addFrame(
            pin.Frame(site, parent.parentJoint, bodies[0], placement, pin.FrameType.OP_FRAME)
        )
        return
    frame = model.frames[sites[0]]
    frame.parentJoint = parent.parentJoint
    frame.placement = placement
    model.frames[sites[0]] = frame


def body_placement(element: Element, degree: bool, sequence: str, file: str) -> pin.SE3:
    """The placement of a body in its parent's frame, as MuJoCo reads ``pos`` and the
    orientation attributes."""
    where = f"body '{element.get('name', '')}'"
    pos = _floats(element.get("pos", "0 0 0"), 3, "pos", where, file)
    unit = math.pi / 180.0 if degree else 1.0
    if element.get("quat") is not None:
        w, x, y, z = _floats(element.get("quat"), 4, "quat", where, file)
        rotation = pin.Quaternion(w, x, y, z).normalized().matrix()
    elif element.get("axisangle") is not None:
        *axis, angle = _floats(element.get("axisangle"), 4, "axisangle", where, file)
        rotation = pin.AngleAxis(angle * unit, _unit(np.array(axis), where, file)).matrix()
    elif element.get("euler") is not None:
        angles = _floats(element.get("euler"), 3, "euler", where, file) * unit
        rotation = np.eye(3)
        for axis, angle in zip(sequence, angles):
            turn = pin.AngleAxis(angle, np.eye(3)["xyz".index(axis.lower())]).matrix()
            rotation = rotation @ turn if axis.islower() else turn @ rotation
    elif element.get("xyaxes") is not None:
        values = _floats(element.get("xyaxes"), 6, "xyaxes", where, file)
        x = _unit(values[:3], where, file)
        y = _unit(values[3:] - (values[3:] @ x) * x, where, file)
        rotation = np.column_stack([x, y, np.cross(x, y)])
    elif element.get("zaxis") is not None:
        z = _unit(_floats(element.get("zaxis"), 3, "zaxis", where, file), where, file)
        rotation = pin.Quaternion.FromTwoVectors(np.array([0.0, 0.0, 1.0]), z).matrix()
    else:
        rotation = np.eye(3)
    return pin.SE3(rotation, pos)


def _root_body(root: Element) -> Element | None:
    """The first top-level body with a joint in its tree (the one Pinocchio builds: the
    toolkit leaves the welded ones out, :func:`~.mjcf_include.expanded_file`), else the
    first top-level body."""
    bodies = [b for w in root.findall("worldbody") for b in w.findall("body")]
    return (moving_top_bodies(root) or bodies or [None])[0]


def _euler_sequence(root: Element) -> str:
    sequence = "xyz"
    for compiler in root.iter("compiler"):
        sequence = compiler.get("eulerseq", sequence)
    return sequence


def _floats(raw: str, count: int, key: str, where: str, file: str) -> np.ndarray:
    try:
        values = np.array([float(x) for x in raw.split()])
    except ValueError:
        values = np.array([math.nan])
    if values.size != count or not np.all(np.isfinite(values)):
        raise URDFError(f"{key}={raw!r} needs {count} finite numbers", file=file, element=where)
    return values


def _unit(vector: np.ndarray, where: str, file: str) -> np.ndarray:
    norm = float(np.linalg.norm(vector))
    if norm < 1e-14:
        raise URDFError("an orientation axis has zero length", file=file, element=where)
    return vector / norm


__all__ = [
    "body_placement",
    "pinocchio_drops_root_placement",
    "restore_root_placement",
    "restore_site_placements",
]
