"""Joints frozen at a value: the user's locks, mimic groups, a welded floating base.

A seam of :func:`~predictive_control.model.robot.load_robot`: Pinocchio's reduced model
(``buildReducedModel``) with the locked joints fixed at their positions, the visual model
reduced alike.
"""

from __future__ import annotations

import math
import numbers
from collections.abc import Mapping

import numpy as np
import pinocchio as pin

from ..errors import ModelError, URDFError

FLOATING_JOINTS = ("JointModelFreeFlyer", "JointModelPlanar")
"""Pinocchio joint types of a floating base (welded by ``fixed_base``)."""


def check_lock_value(name: str, value: object, file: str) -> float:
    """A lock's position as a float [rad or m].

    Raises:
        ModelError: Not a finite number (naming the joint).
    """
    number = math.nan
    if isinstance(value, numbers.Real) and not isinstance(value, bool):
        number = float(value)
    if not math.isfinite(number):
        raise ModelError(
            f"cannot lock the joint at {value!r}: not a finite number",
            file=file,
            element=f"joint '{name}'",
            hint="give the locked position in rad (or m for a prismatic joint)",
        )
    return number


def lock_joints(
    model: pin.Model,
    visual_model: pin.GeometryModel | None,
    locked: Mapping[str, float | None],
    file: str,
) -> tuple[pin.Model, pin.GeometryModel | None]:
    """The reduced model with ``locked`` joints frozen (None: at the neutral position)."""
    q_ref = pin.neutral(model)
    ids = []
    for name, value in locked.items():
        if not model.existJointName(name):
            names = [model.names[j] for j in range(1, model.njoints)]
            raise URDFError(
                "cannot lock unknown joint",
                file=file,
                element=f"joint '{name}'",
                hint=f"movable joints: {', '.join(names)}",
            )
        if value is None:
            ids.append(model.getJointId(name))
            continue
        value = check_lock_value(name, value, file)
        jid = model.getJointId(name)
        joint = model.joints[jid]
        if joint.nq == 1:
            q_ref[joint.idx_q] = float(value)
        elif joint.nq == 2:
            q_ref[joint.idx_q : joint.idx_q + 2] = np.cos(value), np.sin(value)
        ids.append(jid)
    if visual_model is not None:
        reduced, reduced_geom = pin.buildReducedModel(model, visual_model, ids, q_ref)
        return reduced, reduced_geom
    return pin.buildReducedModel(model, ids, q_ref), None


__all__ = ["FLOATING_JOINTS", "check_lock_value", "lock_joints"]
