"""A robot's physical parameters read one by one and replaced: link inertias and springs.

Pinocchio keeps one spatial inertia per joint, the sum of the links fixed to that joint's
body. A single link's inertia (a payload, the benchmark arms' ``tip``) is therefore read
from its ``<inertial>`` in the URDF (:func:`link_inertia`), expressed in the joint frame
by the link's placement; spatial inertias add, so replacing the link changes the joint's
body by the difference (:func:`with_parameters`). The same function gives a robot other
values of its passive joints' k, c and q_rest (identified ones,
:mod:`predictive_control.identification`), without touching anything else.
"""

from __future__ import annotations

from collections.abc import Iterable, Mapping
from dataclasses import dataclass, replace

import numpy as np
import pinocchio as pin

from ..errors import ModelError, PassiveJointError
from .passive_joints import PassiveJoint, parse_xml, read_urdf_text
from .robot import Robot

_INERTIA_KEYS = ("ixx", "ixy", "ixz", "iyy", "iyz", "izz")


@dataclass(frozen=True)
class LinkInertia:
    """One link's inertia as the robot file gives it.

    Attributes:
        link: The link's name.
        joint_id: The Pinocchio joint whose body the link is part of.
        placement: The link frame in that joint's frame.
        inertia: The link's inertia in its own frame (mass [kg], centre of mass [m],
            rotational inertia about the centre of mass [kg m^2]).
    """

    link: str
    joint_id: int
    placement: pin.SE3
    inertia: pin.Inertia

    def in_joint_frame(self) -> np.ndarray:
        """The 10 dynamic parameters ``[m, m c, I]`` in the joint frame, shape (10,)
        (Pinocchio's order: m, m c_x, m c_y, m c_z, I_xx, I_xy, I_yy, I_xz, I_yz, I_zz,
        the rotational inertia about the joint frame's origin)."""
        return self.placement.act(self.inertia).toDynamicParameters()

    def from_joint_frame(self, parameters: np.ndarray) -> pin.Inertia:
        """The link inertia (in the link frame) whose joint-frame parameters are these."""
        return self.placement.actInv(pin.Inertia.FromDynamicParameters(np.asarray(parameters)))


def link_inertia(robot: Robot, link: str, purpose: str) -> LinkInertia:
    """The inertia of ``link`` read from the robot's URDF.

    Args:
        robot: The robot (loaded from a URDF).
        link: The link's name.
        purpose: The option that asks for it, for error messages (``--plant-scale mass:tip``).

    Raises:
        ModelError: The robot file is not a URDF, the link is unknown, fixed to the world
            or has no ``<inertial>`` with ``<mass>`` and ``<inertia>``.
    """
    model = robot.model
    frames = [f for f in model.frames if f.name == link and f.type == pin.FrameType.BODY]
    root = parse_xml(read_urdf_text(robot.source), robot.source)
    if root.tag != "robot":
        raise ModelError(
            f"{purpose}: link masses can be scaled in URDF robots only",
            file=robot.source,
            hint="write the plant's masses into a copy of the file and pass it as --plant-robot",
        )
    links = [e.get("name", "") for e in root.findall("link")]
    element = next((e for e in root.findall("link") if e.get("name") == link), None)
    if not frames or element is None:
        raise ModelError(
            f"{purpose}: no such link", file=robot.source, hint=f"links: {', '.join(links)}"
        )
    frame = frames[0]
    if frame.parentJoint == 0:
        raise ModelError(
            f"{purpose}: the link is fixed to the world, its mass does not enter the dynamics",
            file=robot.source,
            hint="choose a link that moves",
        )
    inertial = element.find("inertial")
    mass_el = inertial.find("mass") if inertial is not None else None
    inertia_el = inertial.find("inertia") if inertial is not None else None
    if mass_el is None or inertia_el is None:
        raise ModelError(
            f"{purpose}: the link has no <inertial> with <mass> and <inertia>",
            file=robot.source,
            element=f"link '{link}'",
            hint="choose a link that carries mass, or give it an <inertial>",
        )
    origin = inertial.find("origin")
    xyz = _floats(origin.get("xyz", "0 0 0") if origin is not None else "0 0 0", 3, link)
    rpy = _floats(origin.get("rpy", "0 0 0") if origin is not None else "0 0 0", 3, link)
    i = {k: _floats(inertia_el.get(k, "0"), 1, link)[0] for k in _INERTIA_KEYS}
    tensor = np.array(
        [
            [i["ixx"], i["ixy"], i["ixz"]],
            [i["ixy"], i["iyy"], i["iyz"]],
            [i["ixz"], i["iyz"], i["izz"]],
        ]
    )
    R = pin.rpy.rpyToMatrix(*rpy)
    mass = _floats(mass_el.get("value", "0"), 1, link)[0]
    local = pin.Inertia(mass, xyz, R @ tensor @ R.T)
    return LinkInertia(link, frame.parentJoint, pin.SE3(frame.placement), local)


def _floats(text: str, n: int, link: str) -> np.ndarray:
    try:
        values = np.array([float(x) for x in text.split()])
    except ValueError:
        values = np.zeros(0)
    if values.size != n or not np.all(np.isfinite(values)):
        raise ModelError(f"link '{link}': cannot read {text!r} as {n} number(s)")
    return values


def with_parameters(
    robot: Robot,
    passive: Iterable[PassiveJoint] = (),
    links: Mapping[str, pin.Inertia] | None = None,
) -> Robot:
    """The robot with other values of some passive joints and link inertias.

    Args:
        robot: The robot.
        passive: New k, c, q_rest of passive joints of ``robot`` (by name); the others keep
            theirs.
        links: New inertias (in the link frame) of links of the robot's URDF, by name.

    Raises:
        PassiveJointError: A joint is not passive in ``robot``.
        ModelError: A link cannot be read (:func:`link_inertia`).
    """
    joints = {pj.name: pj for pj in robot.passive_joints}
    model = robot.model.copy()
    new = dict(joints)
    for pj in passive:
        if pj.name not in joints:
            raise PassiveJointError(
                "is not a passive joint of the robot",
                joint=pj.name,
                file=robot.source,
                hint=f"passive joints: {', '.join(joints) or 'none'}",
            )
        new[pj.name] = pj
    stiffness, damping = np.zeros(model.nv), np.zeros(model.nv)
    q_rest = robot.neutral()
    for pj in new.values():
        joint = model.joints[model.getJointId(pj.name)]
        stiffness[joint.idx_v], damping[joint.idx_v] = pj.stiffness, pj.damping
        if joint.nq == 1:
            q_rest[joint.idx_q] = pj.rest_position
        else:  # continuous joint stored as (cos, sin)
            q_rest[joint.idx_q : joint.idx_q + 2] = (
                np.cos(pj.rest_position),
                np.sin(pj.rest_position),
            )
    for name, inertia in (links or {}).items():
        old = link_inertia(robot, name, f"link '{name}'")
        delta = old.placement.act(inertia).toDynamicParameters() - old.in_joint_frame()
        body = model.inertias[old.joint_id].toDynamicParameters() + delta
        model.inertias[old.joint_id] = pin.Inertia.FromDynamicParameters(body)
    q_rest.setflags(write=False)
    return replace(
        robot,
        model=model,
        passive_joints=tuple(new[n] for n in sorted(new)),
        _stiffness=stiffness,
        _damping=damping,
        _q_rest=q_rest,
    )
