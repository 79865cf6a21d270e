"""The passive joints' spring-damper law and its parameters, each written once.

``tau_passive = -k (q - q_rest) - c q'`` [N m] per passive joint (the spring-damper torque
in Eq. (1)'s h; Pinocchio's ``aba`` and ``rnea`` ignore ``model.damping``, so the toolkit
adds it itself). :func:`spring_damper_torque` is the law: numpy calls it on arrays
(:meth:`Robot.passive_torque <predictive_control.model.robot.Robot.passive_torque>`), the
compiled kernels (the plant's RK4 stages, the stacked linearisation) on scalars through
:data:`spring_damper_torque_kernel`, the same source compiled. :func:`spring_damper_arrays`
is the one place the per-coordinate k, c and q_rest are built from the passive joints.
"""

from __future__ import annotations

from collections.abc import Iterable

import numpy as np
import pinocchio as pin

from ..compiled import jit_exact
from ..errors import PassiveJointError
from .passive_joints import PassiveJoint


def spring_damper_torque(neg_stiffness, deflection, damping, velocity):
    """``-k (q - q_rest) - c q'`` [N m], elementwise.

    Args:
        neg_stiffness: -k [N m/rad or N/m] (negated once, so that the product rounds as
            the law's first term).
        deflection: q - q_rest [rad or m] (the tangent-space difference on a continuous
            joint).
        damping: c [N m s/rad or N s/m].
        velocity: q' [rad/s or m/s].
    """
    return neg_stiffness * deflection - damping * velocity


spring_damper_torque_kernel = jit_exact(spring_damper_torque)
"""The law compiled, for the kernels (scalars; the same operations as numpy's)."""


def spring_damper_arrays(
    model: pin.Model, passive: Iterable[PassiveJoint], file: str | None = None
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """k, c per velocity coordinate and the rest configuration q_rest of ``passive``.

    Args:
        model: The robot's model.
        passive: The passive joints (others get k = c = 0 and their neutral position).
        file: The robot file, for messages.

    Returns:
        (stiffness (f,), damping (f,), q_rest (nq,)), read-only; a continuous joint's
        rest position stored as (cos, sin).

    Raises:
        PassiveJointError: A passive joint with more than one degree of freedom.
    """
    stiffness, damping = np.zeros(model.nv), np.zeros(model.nv)
    q_rest = pin.neutral(model)
    for pj in passive:
        joint = model.joints[model.getJointId(pj.name)]
        if joint.nv != 1:
            raise PassiveJointError("only 1-DoF joints can be passive", joint=pj.name, file=file)
        iv, iq = joint.idx_v, joint.idx_q
        stiffness[iv], damping[iv] = pj.stiffness, pj.damping
        if joint.nq == 1:
            q_rest[iq] = pj.rest_position
        else:  # continuous joint stored as (cos, sin)
            q_rest[iq : iq + 2] = np.cos(pj.rest_position), np.sin(pj.rest_position)
    for array in (stiffness, damping, q_rest):
        array.setflags(write=False)
    return stiffness, damping, q_rest


__all__ = ["spring_damper_arrays", "spring_damper_torque", "spring_damper_torque_kernel"]
