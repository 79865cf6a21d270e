"""Simple-shape stand-in for a robot's visual geometry, built from its kinematics alone.

When a robot has no visual model (meshes missing, or a URDF without ``<visual>``), the
viewer still has to show the arm. :func:`primitive_visual_model` draws

* a sphere at the origin of every joint (orange for passive spring-damper joints),
* a cylinder from the origin of every joint's parent to the joint's origin (the link),
* a cylinder from the TCP frame's joint to the TCP and a red sphere at the TCP,

all sized from the arm's reach, as a ``pin.GeometryModel`` that
``pinocchio.visualize.MeshcatVisualizer`` displays like any other visual model.
"""

from __future__ import annotations

import logging

import coal
import numpy as np
import pinocchio as pin

from ..model.robot import Robot

logger = logging.getLogger(__name__)

LINK_RGBA = (0.25, 0.45, 0.85, 1.0)
"""Colour of the links (the bundled arms' ``link`` material)."""
JOINT_RGBA = (0.2, 0.2, 0.2, 1.0)
"""Colour of the actuated joints."""
PASSIVE_RGBA = (0.95, 0.55, 0.1, 1.0)
"""Colour of the passive spring-damper joints."""
TCP_RGBA = (0.85, 0.15, 0.15, 1.0)
"""Colour of the tool centre point."""
LINK_RADIUS_PER_REACH = 0.012
"""Link radius as a fraction of the arm's reach (sum of the link lengths)."""
MIN_SEGMENT_M = 1e-6
"""Segments shorter than this [m] (coincident joint origins) are not drawn."""


def visual_model_for(robot: Robot) -> pin.GeometryModel:
    """The robot's visual model (its note logged where meshes were left out), or
    primitive shapes when it has none (logged).

    Args:
        robot: The robot to draw.

    Returns:
        ``robot.visual_model`` when it holds geometry, else :func:`primitive_visual_model`.
    """
    if robot.visual_model is not None and robot.visual_model.ngeoms > 0:
        if robot.visual_note:  # some meshes were left out
            logger.warning("%s: %s", robot.name, robot.visual_note)
        return robot.visual_model
    why = robot.visual_note or "the robot has no visual geometry"
    logger.warning(
        "%s: drawing simple shapes (spheres at the joints, cylinders along the links): %s",
        robot.name,
        why,
    )
    return primitive_visual_model(robot)


def arm_reach_m(model: pin.Model, tcp_frame_id: int) -> float:
    """Sum of the distances between consecutive joint origins and to the TCP [m]."""
    reach = sum(
        float(np.linalg.norm(model.jointPlacements[j].translation)) for j in range(1, model.njoints)
    )
    return reach + float(np.linalg.norm(model.frames[tcp_frame_id].placement.translation))


def primitive_visual_model(robot: Robot, link_radius_m: float | None = None) -> pin.GeometryModel:
    """Spheres at the joints and cylinders along the links of ``robot.model``.

    Args:
        robot: The robot; its kinematic model, passive joints and TCP frame are used.
        link_radius_m: Link cylinder radius [m]; default ``LINK_RADIUS_PER_REACH`` times
            the reach (at least 5 mm). Joint spheres are 1.8 times as large.

    Returns:
        A visual geometry model attached to the joints of ``robot.model``.
    """
    model = robot.model
    reach = arm_reach_m(model, robot.tcp_frame_id)
    radius = link_radius_m or max(0.005, LINK_RADIUS_PER_REACH * reach)
    passive = {pj.name for pj in robot.passive_joints}
    geom = pin.GeometryModel()
    for j in range(1, model.njoints):
        name = model.names[j]
        colour = PASSIVE_RGBA if name in passive else JOINT_RGBA
        _add(geom, f"joint_{name}", j, pin.SE3.Identity(), coal.Sphere(1.8 * radius), colour)
        offset = model.jointPlacements[j].translation
        _add_segment(geom, f"link_{name}", model.parents[j], offset, radius)
    frame = model.frames[robot.tcp_frame_id]
    tip = frame.placement.translation
    _add_segment(geom, f"link_{frame.name}", frame.parentJoint, tip, radius)
    _add(
        geom,
        f"tcp_{frame.name}",
        frame.parentJoint,
        pin.SE3(np.eye(3), tip),
        coal.Sphere(1.5 * radius),
        TCP_RGBA,
    )
    return geom


def _add_segment(
    geom: pin.GeometryModel, name: str, joint: int, end: np.ndarray, radius: float
) -> None:
    """A cylinder from the origin of ``joint`` to ``end`` (in the joint's frame [m])."""
    length = float(np.linalg.norm(end))
    if length < MIN_SEGMENT_M:
        return
    rotation = pin.Quaternion.FromTwoVectors(np.array([0.0, 0.0, 1.0]), end / length).matrix()
    placement = pin.SE3(rotation, 0.5 * np.asarray(end, dtype=float))
    _add(geom, name, joint, placement, coal.Cylinder(radius, length), LINK_RGBA)


def _add(
    geom: pin.GeometryModel,
    name: str,
    joint: int,
    placement: pin.SE3,
    shape: coal.ShapeBase,
    rgba: tuple[float, float, float, float],
) -> None:
    obj = pin.GeometryObject(name, joint, placement, shape)
    obj.meshColor = np.array(rgba, dtype=float)
    geom.addGeometryObject(obj)
