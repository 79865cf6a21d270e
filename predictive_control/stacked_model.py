"""K copies of a robot side by side in one Pinocchio model: one pass for K points.

The multi-segment controller linearises the dynamics at K points per section (one per
segment). Through Pinocchio's Python bindings each point costs ~10 us, most of it call
and conversion overhead rather than arithmetic (~2.5 us for ``computeRNEADerivatives`` of
the 3DoF arm). A model holding K independent copies of the robot, all hanging from the
universe, turns the K passes into one: copy k's joints see only copy k's configuration,
so the inverse dynamics, its derivatives and the mass matrix of the stacked model are
block diagonal with the K single-robot results as blocks. What a point costs then is
Pinocchio's own arithmetic, and one frame update per copy.

The output frame's translational Jacobian comes from the joint Jacobians the RNEA
derivative pass leaves in ``data.J`` (world frame, spatial, at the world origin): the
velocity of the frame origin p is v_O + omega x p, column by column, on the joints that
support the frame.
"""

from __future__ import annotations

import numpy as np
import pinocchio as pin

from .segment_kernels import jit

STACKED_MAX_DOF = 256
"""Largest K f evaluated as one stacked model; above it the per-point passes are used
(the stacked model's dense (K f)^2 matrices grow faster than the work)."""


def stackable(model: pin.Model) -> bool:
    """Whether :class:`StackedModel` can copy ``model`` (no mimic joints, which refer to
    other joints by index)."""
    return not any("Mimic" in joint.shortname() for joint in model.joints)


class StackedModel:
    """``copies`` copies of ``model`` in one Pinocchio model, and one pass over them.

    Args:
        model: The robot's model.
        frame_id: The output frame (its copy is added to every copy of the robot).
        copies: K.
    """

    def __init__(self, model: pin.Model, frame_id: int, copies: int):
        self.copies = copies
        self.nv = model.nv
        stacked = pin.Model()
        stacked.name = f"{model.name}x{copies}"
        stacked.gravity = model.gravity
        frame = model.frames[frame_id]
        self.frame_ids: list[int] = []
        for k in range(copies):
            joint_of = {0: 0}
            for j in range(1, model.njoints):
                joint_of[j] = stacked.addJoint(
                    joint_of[model.parents[j]],
                    model.joints[j],
                    model.jointPlacements[j],
                    f"copy{k}/{model.names[j]}",
                )
                stacked.appendBodyToJoint(joint_of[j], model.inertias[j], pin.SE3.Identity())
            self.frame_ids.append(
                stacked.addFrame(
                    pin.Frame(
                        f"copy{k}/{frame.name}",
                        joint_of[frame.parentJoint],
                        frame.placement,
                        pin.FrameType.OP_FRAME,
                    )
                )
            )
        stacked.armature = np.tile(model.armature, copies)
        self.model = stacked
        self.data = stacked.createData()
        support = np.zeros(model.nv, dtype=bool)
        for j in model.supports[frame.parentJoint]:
            if j > 0:
                start = model.joints[j].idx_v
                support[start : start + model.joints[j].nv] = True
        self.support = support
        """Velocity indices of one copy that move the output frame."""

    def evaluate(self, Q: np.ndarray, V: np.ndarray, A: np.ndarray) -> tuple[np.ndarray, ...]:
        """RNEA, its derivatives and the output frame's kinematics at the K points.

        Args:
            Q, V, A: The points (q, q', q''), shapes (K, nq), (K, f), (K, f).

        Returns:
            (d_dq, d_dv, M, ID, r, J): dID/dq, dID/dq' [N m/rad, N m s/rad] and the mass
            matrix [kg m^2] (as Pinocchio fills it: on older versions only the upper
            triangle), shapes (K, f, f); ID = M q'' + C q' + g_grav [N m], (K, f); frame
            origin r [m], (K, 3); its translational Jacobian in world axes [m/rad],
            (K, 3, f). Passive joint torques are not included.
        """
        model, data = self.model, self.data
        d_dq, d_dv, M = pin.computeRNEADerivatives(
            model, data, Q.reshape(-1), V.reshape(-1), A.reshape(-1)
        )
        r = np.array([pin.updateFramePlacement(model, data, i).translation for i in self.frame_ids])
        return copy_blocks(d_dq, d_dv, M, data.tau, data.J, r, self.support)


@jit
def copy_blocks(d_dq, d_dv, M, tau, J_world, r, support):
    """The K copies' blocks of a stacked pass and their output frame Jacobians.

    Args:
        d_dq, d_dv, M: Stacked matrices, (K f, K f); tau: stacked ID, (K f,).
        J_world: Joint Jacobians in the world frame at its origin, (6, K f).
        r: Output frame origin of each copy [m], (K, 3).
        support: Velocity indices of one copy that move the output frame, (f,).

    Returns:
        (d_dq, d_dv, M, ID, r, J) as :meth:`StackedModel.evaluate`.
    """
    K, f = r.shape[0], support.shape[0]
    blocks = np.empty((3, K, f, f))
    ID = np.empty((K, f))
    J = np.zeros((K, 3, f))
    for k in range(K):
        o = k * f
        for i in range(f):
            ID[k, i] = tau[o + i]
            for j in range(f):
                blocks[0, k, i, j] = d_dq[o + i, o + j]
                blocks[1, k, i, j] = d_dv[o + i, o + j]
                blocks[2, k, i, j] = M[o + i, o + j]
        p0, p1, p2 = r[k, 0], r[k, 1], r[k, 2]
        for j in range(f):
            if support[j]:
                c = o + j
                w0, w1, w2 = J_world[3, c], J_world[4, c], J_world[5, c]
                J[k, 0, j] = J_world[0, c] + w1 * p2 - w2 * p1  # v_O + omega x p
                J[k, 1, j] = J_world[1, c] + w2 * p0 - w0 * p2
                J[k, 2, j] = J_world[2, c] + w0 * p1 - w1 * p0
    return blocks[0], blocks[1], blocks[2], ID, r, J
