"""K copies of a robot side by side in one Pinocchio model: one pass for K points.

The multi-segment controller linearises the dynamics at K points per section (one per
segment). Through Pinocchio's Python bindings each point costs ~10 us, most of it call
and conversion overhead rather than arithmetic (~2.5 us for ``computeRNEADerivatives`` of
the 3DoF arm). A model holding several independent copies of the robot, all hanging from
the universe, turns their passes into one: copy k's joints see only copy k's
configuration, so the inverse dynamics, its derivatives and the mass matrix of the
stacked model are block diagonal with the single-robot results as blocks. What a point
costs then is Pinocchio's own arithmetic, and one frame update per copy.

Pinocchio's Data holds second-derivative tensors of size n^3 for n DoF (9 MB for a
48-DoF stack, 455 MB for 192), so :class:`StackedPasses` evaluates the K points in
chunks of at most :data:`STACKED_MAX_DOF` DoF.

The output frame's translational Jacobian comes from the joint Jacobians the RNEA
derivative pass leaves in ``data.J`` (world frame, spatial, at the world origin): the
velocity of the frame origin p is v_O + omega x p, column by column, on the joints that
support the frame.
"""

from __future__ import annotations

import numpy as np
import pinocchio as pin

from ..compiled import jit, register_warm_up

STACKED_MAX_DOF = 48
"""Most DoF in one stacked model (16 copies of a 3DoF arm; memory grows with its cube)."""


def stackable(model: pin.Model) -> bool:
    """Whether ``model`` can be copied joint by joint (mimic joints refer to other joints by
    index, so a model with them is evaluated one point at a time)."""
    return not any("Mimic" in joint.shortname() for joint in model.joints)


class StackedModel:
    """``copies`` copies of ``model`` (with the output frame) in one Pinocchio model.

    Args:
        model: The robot's model.
        frame_id: The output frame.
        copies: How many copies; 1 uses ``model`` itself.
    """

    def __init__(self, model: pin.Model, frame_id: int, copies: int):
        self.copies = copies
        if copies == 1:
            self.model, self.frame_ids = model, [frame_id]
        else:
            self.model, self.frame_ids = _copies(model, frame_id, copies)
        self.data = self.model.createData()

    def evaluate_into(
        self, Q: np.ndarray, V: np.ndarray, A: np.ndarray, out: tuple, start: int, support
    ) -> None:
        """One Pinocchio pass at ``copies`` points; results into rows start... of ``out``.

        Args:
            Q, V, A: The points of this chunk, shapes (copies, nq), (copies, f) x 2.
            out: (d_dq, d_dv, M, ID, r, J) as returned by :meth:`StackedPasses.evaluate`.
            start: Row of ``out`` of the first point.
            support: Velocity indices of one copy that move the output frame.
        """
        model, data = self.model, self.data
        d_dq, d_dv, M = pin.computeRNEADerivatives(
            model, data, Q.reshape(-1), V.reshape(-1), A.reshape(-1)
        )
        place = pin.updateFramePlacement
        out[4][start : start + self.copies] = [
            place(model, data, frame_id).translation for frame_id in self.frame_ids
        ]
        copy_blocks(d_dq, d_dv, M, data.tau, data.J, support, *out, start)


def _copies(model: pin.Model, frame_id: int, copies: int) -> tuple[pin.Model, list[int]]:
    """A model of ``copies`` copies of ``model``, each with its copy of the frame."""
    stacked = pin.Model()
    stacked.name = f"{model.name}x{copies}"
    stacked.gravity = model.gravity
    frame = model.frames[frame_id]
    frame_ids = []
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
        copy = pin.Frame(
            f"copy{k}/{frame.name}", joint_of[frame.parentJoint], frame.placement,
            pin.FrameType.OP_FRAME,
        )  # fmt: skip
        frame_ids.append(stacked.addFrame(copy))
    stacked.armature = np.tile(model.armature, copies)  # rotor inertia (M and RNEA)
    return stacked, frame_ids


class StackedPasses:
    """The RNEA derivatives and the output frame's kinematics at K points, in chunks of
    stacked copies of the robot.

    Args:
        model: The robot's model.
        frame_id: The output frame.
    """

    def __init__(self, model: pin.Model, frame_id: int):
        self.model, self.frame_id = model, frame_id
        self.chunk = max(1, STACKED_MAX_DOF // model.nv) if stackable(model) else 1
        """Points per stacked model."""
        self._stacks: dict[int, StackedModel] = {}
        frame = model.frames[frame_id]
        support = np.zeros(model.nv, dtype=np.bool_)
        for j in model.supports[frame.parentJoint]:
            if j > 0:
                start = model.joints[j].idx_v
                support[start : start + model.joints[j].nv] = True
        self.support = support
        """Velocity indices that move the output frame."""

    def _stack(self, copies: int) -> StackedModel:
        stack = self._stacks.get(copies)
        if stack is None:
            stack = self._stacks[copies] = StackedModel(self.model, self.frame_id, copies)
        return stack

    def evaluate(self, Q: np.ndarray, V: np.ndarray, A: np.ndarray) -> tuple[np.ndarray, ...]:
        """Inverse dynamics, its derivatives and the frame kinematics at the K points.

        Args:
            Q, V, A: The points (q, q', q''), shapes (K, nq), (K, f), (K, f).

        Returns:
            (d_dq, d_dv, M, ID, r, J): dID/dq, dID/dq' [N m/rad, N m s/rad] and the
            (symmetric) mass matrix [kg m^2], shapes (K, f, f); ID = M q'' + C q' +
            g_grav [N m], (K, f); frame origin r [m], (K, 3); its translational
            Jacobian in world axes [m/rad], (K, 3, f). Passive joint torques are not
            included.
        """
        K, f = V.shape
        out = (
            np.empty((K, f, f)), np.empty((K, f, f)), np.empty((K, f, f)),
            np.empty((K, f)), np.empty((K, 3)), np.empty((K, 3, f)),
        )  # fmt: skip
        for start in range(0, K, self.chunk):
            stop = min(start + self.chunk, K)
            self._stack(stop - start).evaluate_into(
                Q[start:stop], V[start:stop], A[start:stop], out, start, self.support
            )
        return out


@jit
def copy_blocks(d_dq, d_dv, M, tau, J_world, support, o_dq, o_dv, o_M, o_ID, r, o_J, start):
    """Copy the diagonal blocks of a stacked pass into rows start... of the outputs, and
    form each copy's frame Jacobian.

    Args:
        d_dq, d_dv, M: Stacked matrices, (n f, n f); tau: stacked ID, (n f,).
        J_world: Joint Jacobians in the world frame at its origin, (6, n f).
        support: Velocity indices of one copy that move the output frame, (f,).
        o_dq, o_dv, o_M, o_ID, o_J: Outputs, (K, f, f) x 3, (K, f), (K, 3, f).
        r: Frame origins [m], (K, 3) (rows start... filled already).
        start: First output row.
    """
    f = support.shape[0]
    n = tau.shape[0] // f
    for k in range(n):
        o, row = k * f, start + k
        for i in range(f):
            o_ID[row, i] = tau[o + i]
            for j in range(f):
                o_dq[row, i, j] = d_dq[o + i, o + j]
                o_dv[row, i, j] = d_dv[o + i, o + j]
                # (older Pinocchio versions fill only the upper triangle of M)
                o_M[row, i, j] = M[o + i, o + j] if j >= i else M[o + j, o + i]
        p0, p1, p2 = r[row, 0], r[row, 1], r[row, 2]
        for j in range(f):
            c = o + j
            if support[j]:
                w0, w1, w2 = J_world[3, c], J_world[4, c], J_world[5, c]
                o_J[row, 0, j] = J_world[0, c] + w1 * p2 - w2 * p1  # v_O + omega x p
                o_J[row, 1, j] = J_world[1, c] + w2 * p0 - w0 * p2
                o_J[row, 2, j] = J_world[2, c] + w0 * p1 - w1 * p0
            else:
                o_J[row, 0, j] = o_J[row, 1, j] = o_J[row, 2, j] = 0.0


def warm_up() -> None:
    """Load (the first time on a machine: compile) this module's compiled block copy, by
    a stacked pass of Pinocchio's sample manipulator at two points (the same argument
    types as every run: Pinocchio's own result arrays)."""
    model = pin.buildSampleModelManipulator()
    passes = StackedPasses(model, model.nframes - 1)
    Q = np.tile(pin.neutral(model), (2, 1))
    passes.evaluate(Q, np.zeros((2, model.nv)), np.zeros((2, model.nv)))


register_warm_up(__name__, warm_up)
