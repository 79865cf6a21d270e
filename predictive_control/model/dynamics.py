"""Partitioned dynamics of an underactuated arm (paper Eqs. (1)-(5)).

The equation of motion (1) is ``M(q) q'' + h(q, q') = H tau`` with
``h = C(q, q') q' + g_grav(q) - tau_passive(q, q')``. A constant nonsingular ``T`` with
``T H = [H_a; 0]`` (Eq. (4)) splits it into

* ``f = M_a q'' + h_a - H_a tau = 0`` (Eq. (2), the rows that carry the motors) and
* ``g = M_u q'' + h_u = 0`` (Eq. (3), the unactuated rows: a second-order constraint),

and the torque that realises a motion is ``tau = H_a^+ (M_a q'' + h_a)`` (Eq. (5)). With
one motor per actuated joint, ``T`` is a permutation (actuated rows first) and ``H_a = I``.
For a general constant ``H`` of rank r, ``T`` is orthogonal (from the SVD of ``H``), ``H_a``
has r rows, and the pseudo-inverse gives the least-norm torque (redundant actuation).

Mass matrix by CRBA, ``h`` by RNEA, their derivatives by Pinocchio's analytical
``computeRNEADerivatives``; the TCP position, Jacobian and the classical acceleration
drift ``Jdot q'`` by forward kinematics.

This module is long because the compiled kernels of its own methods (Eq. (1)'s right-hand
side for ABA, the spring-damper law out of the stacked pass, the point blocks) live beside
them: they are called only here, and numba keys a kernel's cache by its file.
"""

from __future__ import annotations

import copy
from dataclasses import dataclass

import numpy as np
import pinocchio as pin

from ..compiled import jit_exact, register_warm_up
from .robot import Robot
from .spring_damper import spring_damper_torque_kernel as spring_damper
from .stacked_model import (
    STACKED_MAX_DOF,
    StackedModel,
    StackedPasses,
    copy_blocks,
    stackable,
)

_aba = pin.aba

RANK_TOL = 1e-10
"""Relative singular-value threshold for the rank of H."""


@dataclass(frozen=True)
class Linearisation:
    """Inverse dynamics ``ID(x) = M q'' + h`` and its Jacobians at one state.

    Attributes:
        id_value: ``M q'' + h`` at the state [N m], shape (f,).
        d_dq: d ID / d q (tangent space), shape (f, f).
        d_dv: d ID / d q', shape (f, f).
        mass: d ID / d q'' = M(q), shape (f, f).
    """

    id_value: np.ndarray
    d_dq: np.ndarray
    d_dv: np.ndarray
    mass: np.ndarray


class PartitionedDynamics:
    """Eqs. (1)-(5) of the paper for one :class:`Robot`: a description and a workspace.

    The description (the robot, T, H_a, the torque map, the spring-damper coefficients)
    is fixed at construction: its attributes cannot be rebound. The workspace (Pinocchio's
    ``data``, scratch vectors, the stacked models' caches) is written by every call, so
    each user owns one: :meth:`create_data` gives another user the same description with
    a workspace of its own (the controller, the plant and the logger each take one, and a
    planning thread cannot race the plant).

    Args:
        robot: The robot; its ``H`` defines the partition.
    """

    _WORKSPACE = frozenset(
        {"data", "_generalised", "_passes", "_point_data", "_rnea_stacks", "_sealed"}
    )
    """Attributes of the workspace: rebound by :meth:`create_data`; all others are the
    description's."""

    def __init__(self, robot: Robot):
        self.robot = robot
        self.model = robot.model
        self.T, self.n_actuated_rows = _transformation(robot.H)
        self.T_a = self.T[: self.n_actuated_rows]
        self.T_u = self.T[self.n_actuated_rows :]
        self.H_a = self.T_a @ robot.H
        self.H_a_pinv = np.linalg.pinv(self.H_a)
        self.torque_map = self.H_a_pinv @ self.T_a
        """``H_a^+ T_a``: maps ``M q'' + h`` to the torque of Eq. (5), shape (m, f)."""
        self._dK, self._dC = robot.passive_torque_derivatives()
        self._euclidean = self.model.nq == self.model.nv
        self._rhs_terms = (
            np.column_stack(
                [robot.H, np.diag(self._dK), robot.neutral(), -np.diag(self._dC)]
            ).astype(float)
            if self._euclidean
            else None
        )
        """[H, -k, q_rest, c], shape (f, m + 3): Eq. (1)'s right-hand side by
        :func:`_generalised_force` (Euclidean configurations only)."""
        self._no_force = np.zeros(self.model.nv)
        self._tcp = robot.tcp_frame_id
        self._stackable = stackable(self.model)
        self._new_workspace()
        M0 = pin.crba(self.model, self.data, pin.neutral(self.model))
        self._symmetrise = not np.allclose(M0, M0.T)
        """Older Pinocchio versions fill only the upper triangle of M."""
        self.static_force_varies = _static_torque_varies(self)
        """Whether the motors' static torque tau_s(q) (gravity and springs on the actuated
        rows) is not identically zero; False e.g. for a planar arm in a horizontal plane
        whose springs sit on passive joints only."""
        self._sealed = True

    def _new_workspace(self) -> None:
        self.data = self.model.createData()
        self._generalised = np.empty(self.model.nv)
        """Scratch of :meth:`forward_dynamics`: the right-hand side of Eq. (1)."""
        self._passes: dict[int, StackedPasses] = {}
        self._point_data = self.model.createData()
        """Pinocchio data of :meth:`_linearise_point` (as a one-copy stacked pass has)."""
        self._rnea_stacks: dict[int, StackedModel] = {}
        self._value_stacks: dict[tuple[int, int], StackedModel] = {}

    def create_data(self) -> PartitionedDynamics:
        """The same description with a workspace of its own, for another user (the same
        numbers as this one's, bit for bit; nothing is recomputed)."""
        other = copy.copy(self)
        object.__setattr__(other, "_sealed", False)
        other._new_workspace()
        other._sealed = True
        return other

    def __setattr__(self, name: str, value) -> None:
        if getattr(self, "_sealed", False) and name not in self._WORKSPACE:
            raise AttributeError(
                f"PartitionedDynamics.{name} is part of the description, fixed at "
                "construction: build a new PartitionedDynamics(robot) for another robot"
            )
        object.__setattr__(self, name, value)

    # -- sizes -------------------------------------------------------------------------
    @property
    def nv(self) -> int:
        """Degrees of freedom f."""
        return self.model.nv

    @property
    def n_inputs(self) -> int:
        """Number of inputs m (columns of H)."""
        return self.robot.H.shape[1]

    @property
    def n_constraints(self) -> int:
        """Number of unactuated rows f - rank(H) (size of g and of mu)."""
        return self.T_u.shape[0]

    @property
    def force_terms(self) -> np.ndarray | None:
        """[H, -k, q_rest, c], shape (f, m + 3): the coefficients of Eq. (1)'s right-hand
        side ``H tau + tau_passive(q, q')`` that :meth:`forward_dynamics` hands to ABA, for
        compiled callers that build it themselves (None where q is not Euclidean)."""
        return self._rhs_terms

    # -- Eq. (1) -------------------------------------------------------------------------
    def mass_matrix(self, q: np.ndarray) -> np.ndarray:
        """M(q) by CRBA [kg m^2], shape (f, f), symmetric."""
        M = pin.crba(self.model, self.data, q)
        return np.triu(M) + np.triu(M, 1).T if self._symmetrise else M.copy()

    def nonlinear_terms(self, q: np.ndarray, v: np.ndarray) -> np.ndarray:
        """h(q, q') = C q' + g_grav - tau_passive [N m], shape (f,)."""
        return pin.nonLinearEffects(self.model, self.data, q, v) - self.robot.passive_torque(q, v)

    def inverse_dynamics(self, q: np.ndarray, v: np.ndarray, a: np.ndarray) -> np.ndarray:
        """M q'' + h, the generalised force the actuators must supply: H tau [N m]."""
        return pin.rnea(self.model, self.data, q, v, a) - self.robot.passive_torque(q, v)

    def forward_dynamics(
        self, q: np.ndarray, v: np.ndarray, tau: np.ndarray, force: np.ndarray | None = None
    ) -> np.ndarray:
        """q'' from Eq. (1) by ABA with the passive torque [rad/s^2], shape (f,); ``force``
        is a further generalised force on the right-hand side [N m]."""
        if self._euclidean:
            # (ABA reads the force and returns a new array: one buffer serves every call)
            generalised = self._generalised
            _generalised_force(
                self._rhs_terms, tau, q, v, self._no_force if force is None else force, generalised
            )
            return _aba(self.model, self.data, q, v, generalised)
        generalised = self.robot.H @ tau + self.robot.passive_torque(q, v)
        if force is not None:
            generalised = generalised + force
        return pin.aba(self.model, self.data, q, v, generalised)

    # -- Eqs. (2)-(5) ----------------------------------------------------------------------
    def blocks(self, q: np.ndarray, v: np.ndarray) -> dict[str, np.ndarray]:
        """The partitioned blocks ``M_a, M_u, h_a, h_u, H_a`` of Eqs. (2)-(3)."""
        M = self.mass_matrix(q)
        h = self.nonlinear_terms(q, v)
        return {
            "M_a": self.T_a @ M,
            "M_u": self.T_u @ M,
            "h_a": self.T_a @ h,
            "h_u": self.T_u @ h,
            "H_a": self.H_a,
        }

    def torque(self, q: np.ndarray, v: np.ndarray, a: np.ndarray) -> np.ndarray:
        """Actuator torque realising (q, q', q''), Eq. (5) [N m], shape (m,)."""
        return self.torque_map @ self.inverse_dynamics(q, v, a)

    def torque_many(
        self, Q: np.ndarray, V: np.ndarray, A: np.ndarray, force: np.ndarray | None = None
    ) -> np.ndarray:
        """:meth:`torque` at K points, ``H_a^+ T_a (M q'' + h - force)`` (Eq. (5) with a
        further generalised force ``force`` on the right of Eq. (1)) [N m], shape (K, m).

        Args:
            Q, V, A: The points (q, q', q''), shapes (K, nq), (K, f), (K, f).
            force: Generalised force the motors need not supply [N m], shape (f,), or None.
        """
        ID = self._rnea_many(Q, V, A)
        if self._euclidean:
            force = self._no_force if force is None else force
            return _motor_torques(ID, Q, V, self._rhs_terms, force, self.torque_map)
        ID -= np.array([self.robot.passive_torque(q, v) for q, v in zip(Q, V)])
        if force is not None:
            ID -= force
        return ID @ self.torque_map.T

    def _rnea_many(self, Q: np.ndarray, V: np.ndarray, A: np.ndarray) -> np.ndarray:
        """Pinocchio's RNEA at K points, through stacked copies of the robot (one pass per
        :data:`~predictive_control.model.stacked_model.STACKED_MAX_DOF` DoF; the same
        numbers as one point at a time), shape (K, f)."""
        K, f = V.shape
        chunk = max(1, STACKED_MAX_DOF // f) if self._stackable else 1
        if chunk == 1:
            return np.array([pin.rnea(self.model, self.data, Q[k], V[k], A[k]) for k in range(K)])
        if K <= chunk:
            stack = self._rnea_stacks.get(K)
            if stack is None:
                stack = self._rnea_stacks[K] = StackedModel(self.model, self._tcp, K)
            tau = pin.rnea(stack.model, stack.data, Q.ravel(), V.ravel(), A.ravel())
            return tau.reshape(K, f)
        out = np.empty((K, f))
        for start in range(0, K, chunk):
            n = min(chunk, K - start)
            stack = self._rnea_stacks.get(n)
            if stack is None:
                stack = self._rnea_stacks[n] = StackedModel(self.model, self._tcp, n)
            rows = slice(start, start + n)
            tau = pin.rnea(
                stack.model, stack.data, Q[rows].ravel(), V[rows].ravel(), A[rows].ravel()
            )
            out[rows] = tau.reshape(n, f)
        return out

    def values_many(
        self, Q: np.ndarray, V: np.ndarray, A: np.ndarray, frame_id: int
    ) -> tuple[np.ndarray, np.ndarray]:
        """M q'' + h (passive torques included, as :meth:`inverse_dynamics`) and a frame's
        position at K points, without derivatives: one RNEA pass over stacked copies of
        the robot per :data:`~predictive_control.model.stacked_model.STACKED_MAX_DOF` DoF.

        Args:
            Q, V, A: The points (q, q', q''), shapes (K, nq), (K, f), (K, f).
            frame_id: The frame.

        Returns:
            (ID, R): shapes (K, f) [N m], (K, 3) [m].
        """
        K, f = V.shape
        ID, R = np.empty((K, f)), np.empty((K, 3))
        chunk = max(1, STACKED_MAX_DOF // f) if self._stackable else 1
        for start in range(0, K, chunk):
            n = min(chunk, K - start)
            stack = self._value_stacks.get((frame_id, n))
            if stack is None:
                stack = self._value_stacks[frame_id, n] = StackedModel(self.model, frame_id, n)
            rows = slice(start, start + n)
            q = Q[rows].ravel()
            ID[rows] = pin.rnea(stack.model, stack.data, q, V[rows].ravel(),
                                A[rows].ravel()).reshape(n, f)  # fmt: skip
            pin.forwardKinematics(stack.model, stack.data, q)  # (RNEA leaves oMi as it was)
            place = pin.updateFramePlacement
            R[rows] = [place(stack.model, stack.data, i).translation for i in stack.frame_ids]
        if self._euclidean:
            ID -= self.robot.passive_torque(Q, V)
        else:
            ID -= np.array([self.robot.passive_torque(q, v) for q, v in zip(Q, V)])
        return ID, R

    def constraint(self, q: np.ndarray, v: np.ndarray, a: np.ndarray) -> np.ndarray:
        """g = M_u q'' + h_u, Eq. (3) [N m], shape (f - m,); zero on realisable motions."""
        return self.T_u @ self.inverse_dynamics(q, v, a)

    def linearise(self, q: np.ndarray, v: np.ndarray, a: np.ndarray) -> Linearisation:
        """ID(x) = M q'' + h and its analytical Jacobians (for Eqs. (20)-(21)).

        Uses ``computeRNEADerivatives`` plus the spring-damper derivatives (one point of
        :meth:`linearise_many`).
        """
        Dq, Dv, M, ID, _, _ = self.linearise_many(q[None], v[None], a[None], self._tcp)
        return Linearisation(ID[0], Dq[0], Dv[0], M[0])

    def linearise_many(
        self, Q: np.ndarray, V: np.ndarray, A: np.ndarray, frame_id: int
    ) -> tuple[np.ndarray, ...]:
        """:meth:`linearise` and the frame kinematics at K points in one Pinocchio pass.

        The K points go through stacked copies of the robot
        (:class:`~predictive_control.stacked_model.StackedPasses`).

        Args:
            Q, V, A: The points (q, q', q''), shapes (K, nq), (K, f), (K, f).
            frame_id: Output frame.

        Returns:
            (d_dq, d_dv, M, ID, r, J): shapes (K, f, f) x 3, (K, f), (K, 3),
            (K, 3, f) [m/rad].
        """
        passes = self._passes.get(frame_id)
        if passes is None:
            passes = self._passes[frame_id] = StackedPasses(self.model, frame_id)
        if self._euclidean and Q.shape[0] == 1:  # (one point: the same numbers, fewer calls)
            return self._linearise_point(Q, V, A, frame_id, passes.support)
        Dq, Dv, M, ID, R, J = passes.evaluate(Q, V, A)
        if self._euclidean:
            _remove_passive(ID, Dq, Dv, Q, V, self._rhs_terms, self._dK, self._dC)
            return Dq, Dv, M, ID, R, J
        for k in range(V.shape[0]):
            ID[k] -= self.robot.passive_torque(Q[k], V[k])
        Dq -= self._dK
        Dv -= self._dC
        return Dq, Dv, M, ID, R, J

    def _linearise_point(self, Q, V, A, frame_id, support) -> tuple[np.ndarray, ...]:
        """:meth:`linearise_many` at one point on a Euclidean configuration: the pass
        :class:`~predictive_control.model.stacked_model.StackedPasses` makes with one copy
        (the robot's own model, a data of its own), its blocks and the spring-damper law
        in one compiled call (:func:`_point_blocks`); the same numbers."""
        model, data = self.model, self._point_data
        d_dq, d_dv, M = pin.computeRNEADerivatives(model, data, Q[0], V[0], A[0])
        r = pin.updateFramePlacement(model, data, frame_id).translation
        return _point_blocks(d_dq, d_dv, M, data.tau, data.J, support, r, Q, V,
                             self._rhs_terms, self._dK, self._dC)  # fmt: skip

    # -- Static equilibrium ----------------------------------------------------------------
    def static_force(self, q: np.ndarray) -> np.ndarray:
        """g(q) - tau_passive(q, 0): the generalised force [N m] that holds the arm at rest
        at q (gravity and springs), shape (f,)."""
        g = pin.computeGeneralizedGravity(self.model, self.data, q)
        return g - self.robot.passive_torque(q, np.zeros(self.model.nv))

    def static_torque(self, q: np.ndarray) -> np.ndarray:
        """tau_s(q): least-squares motor torque of static equilibrium, the solution of
        ``H tau_s = g(q) - tau_passive(q, 0)`` on the actuated rows, i.e.
        ``H_a^+ T_a (g - tau_passive)`` (Eq. (5) at q' = q'' = 0) [N m], shape (m,)."""
        return self.torque_map @ self.static_force(q)

    def static_imbalance(self, q: np.ndarray) -> np.ndarray:
        """T_u (g(q) - tau_passive(q, 0)): the unactuated rows of the static equations,
        zero when the springs hold the arm at q [N m], shape (f - rank H,)."""
        return self.T_u @ self.static_force(q)

    def static_force_many(self, Q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """:meth:`static_force` and its derivative d/dq (tangent space) at K points.

        Returns:
            (G, dG): shapes (K, f) [N m], (K, f, f) [N m/rad].
        """
        K, f = Q.shape[0], self.model.nv
        G, dG = np.empty((K, f)), np.empty((K, f, f))
        for k in range(K):
            dG[k] = pin.computeGeneralizedGravityDerivatives(self.model, self.data, Q[k])
            G[k] = self.data.g
        zero = np.zeros(f)
        if self.model.nq == f:
            G -= self.robot.passive_torque(Q, zero[None, :])
        else:
            G -= np.array([self.robot.passive_torque(q, zero) for q in Q])
        dG -= self._dK
        return G, dG

    # -- TCP ----------------------------------------------------------------------------
    def tcp_position(self, q: np.ndarray) -> np.ndarray:
        """r(q): TCP position in the world frame [m], shape (3,)."""
        pin.forwardKinematics(self.model, self.data, q)
        return pin.updateFramePlacement(self.model, self.data, self._tcp).translation.copy()

    def tcp_jacobian(self, q: np.ndarray) -> np.ndarray:
        """dr/dq: translational TCP Jacobian in world axes [m/rad], shape (3, f)."""
        J = pin.computeFrameJacobian(
            self.model, self.data, q, self._tcp, pin.ReferenceFrame.LOCAL_WORLD_ALIGNED
        )
        return J[:3].copy()

    def tcp_kinematics(self, q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(r(q), dr/dq) with one kinematics pass."""
        J = self.tcp_jacobian(q)
        return self.data.oMf[self._tcp].translation.copy(), J

    def tcp_acceleration_drift(self, q: np.ndarray, v: np.ndarray) -> np.ndarray:
        """Jdot(q, q') q', the classical TCP acceleration at q'' = 0 [m/s^2], shape (3,)."""
        pin.forwardKinematics(self.model, self.data, q, v, np.zeros(self.model.nv))
        acc = pin.getFrameClassicalAcceleration(
            self.model, self.data, self._tcp, pin.ReferenceFrame.LOCAL_WORLD_ALIGNED
        )
        return acc.linear.copy()

    def frame_position(self, q: np.ndarray, frame_id: int) -> np.ndarray:
        """Origin of any frame in the world [m], shape (3,)."""
        pin.forwardKinematics(self.model, self.data, q)
        return pin.updateFramePlacement(self.model, self.data, frame_id).translation.copy()

    def frame_kinematics(
        self, q: np.ndarray, v: np.ndarray, frame_id: int
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(position, translational Jacobian, classical drift Jdot q') of a frame."""
        pin.forwardKinematics(self.model, self.data, q, v, np.zeros(self.model.nv))
        pin.updateFramePlacements(self.model, self.data)
        acc = pin.getFrameClassicalAcceleration(
            self.model, self.data, frame_id, pin.ReferenceFrame.LOCAL_WORLD_ALIGNED
        ).linear.copy()
        pin.computeJointJacobians(self.model, self.data, q)
        J = pin.getFrameJacobian(
            self.model, self.data, frame_id, pin.ReferenceFrame.LOCAL_WORLD_ALIGNED
        )[:3].copy()
        return self.data.oMf[frame_id].translation.copy(), J, acc

    def kinetic_energy(self, q: np.ndarray, v: np.ndarray) -> float:
        """Kinetic energy [J]."""
        return float(0.5 * v @ self.mass_matrix(q) @ v)

    def potential_energy(self, q: np.ndarray) -> float:
        """Gravity plus spring potential energy [J]."""
        gravity = float(pin.computePotentialEnergy(self.model, self.data, q))
        deflection = pin.difference(self.model, self.robot.neutral(), q)
        return gravity + float(0.5 * deflection @ (-self._dK) @ deflection)


@jit_exact
def _generalised_force(terms, tau, q, v, force, out):
    """H tau + tau_passive(q, v) + force, the right-hand side of Eq. (1) for ABA [N m],
    written into ``out``, shape (f,), on a Euclidean configuration, with
    ``terms = [H, -k, q_rest, c]`` of shape (f, m + 3): :meth:`Robot.passive_torque
    <predictive_control.model.robot.Robot.passive_torque>`'s spring-damper law
    -k (q - q_rest) - c q' from its parameters, in one compiled call that rounds as the
    numpy expression ``H @ tau + passive_torque(q, v) + force`` does."""
    known_torque_force(terms, tau, q, v, out)
    for i in range(out.shape[0]):
        out[i] += force[i]


@jit_exact
def known_torque_force(terms, tau, q, v, out):
    """H tau + tau_passive(q, v) = H tau - k (q - q_rest) - c q' [N m] into ``out``,
    shape (f,) (``terms`` as in :func:`_generalised_force`): the part of Eq. (1)'s
    right-hand side that a known motor torque and the springs give, rounded once (the
    plant's RK4 stages use it where an open-loop plan gives the torque in advance)."""
    f, m = terms.shape[0], terms.shape[1] - 3
    for i in range(f):
        acc = 0.0
        for j in range(m):
            acc += terms[i, j] * tau[j]
        passive = spring_damper(terms[i, m], q[i] - terms[i, m + 1], terms[i, m + 2], v[i])
        out[i] = acc + passive


@jit_exact
def _remove_passive(ID, d_dq, d_dv, Q, V, terms, dK, dC):
    """The spring-damper law out of Pinocchio's pass at K points, in place:
    ``ID -= tau_passive(Q, V)``, ``d_dq -= dK``, ``d_dv -= dC`` (shapes (K, f),
    (K, f, f) x 2; ``terms`` as in :func:`_generalised_force`; dK, dC the (f, f)
    derivatives of the passive torque), rounding as those numpy statements."""
    K, f = ID.shape
    n_in = terms.shape[1] - 3
    for k in range(K):
        for r in range(f):
            deflection = Q[k, r] - terms[r, n_in + 1]
            passive = spring_damper(terms[r, n_in], deflection, terms[r, n_in + 2], V[k, r])
            ID[k, r] -= passive
            for c in range(f):
                d_dq[k, r, c] -= dK[r, c]
                d_dv[k, r, c] -= dC[r, c]


@jit_exact
def _point_blocks(d_dq, d_dv, M, tau, J_world, support, r, Q, V, terms, dK, dC):
    """One point's (d_dq, d_dv, M, ID, r, J) of :meth:`PartitionedDynamics.linearise_many`
    from Pinocchio's pass at it (``computeRNEADerivatives``' results, ``data.tau``, the
    joint Jacobians ``data.J`` and the frame origin ``r`` (3,)): the blocks as
    :func:`~predictive_control.model.stacked_model.copy_blocks` forms them, then
    :func:`_remove_passive`, in one call (the same compiled arithmetic); shapes (1, f, f)
    x 3, (1, f), (1, 3), (1, 3, f)."""
    f = support.shape[0]
    o_dq, o_dv, o_M = np.empty((1, f, f)), np.empty((1, f, f)), np.empty((1, f, f))
    o_ID, o_r, o_J = np.empty((1, f)), np.empty((1, 3)), np.empty((1, 3, f))
    for i in range(3):
        o_r[0, i] = r[i]
    copy_blocks(d_dq, d_dv, M, tau, J_world, support, o_dq, o_dv, o_M, o_ID, o_r, o_J, 0)
    _remove_passive(o_ID, o_dq, o_dv, Q, V, terms, dK, dC)
    return o_dq, o_dv, o_M, o_ID, o_r, o_J


@jit_exact
def _motor_torques(ID, Q, V, terms, force, torque_map):
    """H_a^+ T_a (ID - tau_passive(q, q') - force) at K points (Eq. (5) from Pinocchio's
    RNEA ``ID``), shapes (K, f) in, (K, m) out; ``terms`` as in
    :func:`_generalised_force`; rounds as the numpy expression with ``torque_map @``."""
    K, f = ID.shape
    m, n_in = torque_map.shape[0], terms.shape[1] - 3
    out = np.empty((K, m))
    generalised = np.empty(f)
    for k in range(K):
        for r in range(f):
            deflection = Q[k, r] - terms[r, n_in + 1]
            passive = spring_damper(terms[r, n_in], deflection, terms[r, n_in + 2], V[k, r])
            generalised[r] = (ID[k, r] - passive) - force[r]
        for i in range(m):
            acc = 0.0
            for r in range(f):
                acc += torque_map[i, r] * generalised[r]
            out[k, i] = acc
    return out


def warm_up() -> None:
    """Load (the first time on a machine: compile) :func:`_generalised_force`,
    :func:`_remove_passive`, :func:`_motor_torques` and :func:`_point_blocks` with a run's
    argument types
    (C-contiguous float64 arrays; the torque also read-only, the velocities also a
    strided view)."""
    terms, x = np.zeros((2, 4)), np.zeros(2)
    locked = np.zeros(1)
    locked.setflags(write=False)
    for tau in (np.zeros(1), locked):
        _generalised_force(terms, tau, x, x, x, np.empty(2))
    Y, Y3 = np.zeros((1, 2)), np.zeros((1, 2, 2))
    _remove_passive(Y, Y3, Y3, Y, Y, terms, np.zeros((2, 2)), np.zeros((2, 2)))
    X, Z = np.zeros((3, 2)), np.zeros((3, 5))
    for V in (X, Z[:, 1:3]):  # velocities as an array or as columns of plan states
        _motor_torques(X, X, V, terms, x, np.zeros((1, 2)))
    # (one point's blocks: Pinocchio's own result arrays, of its sample manipulator)
    model = pin.buildSampleModelManipulator()
    data, f = model.createData(), model.nv
    Q, V = pin.neutral(model).reshape(1, -1), np.zeros((1, f))
    d_dq, d_dv, M = pin.computeRNEADerivatives(model, data, Q[0], V[0], V[0])
    r = pin.updateFramePlacement(model, data, model.nframes - 1).translation
    terms, dK = np.zeros((f, f + 3)), np.zeros((f, f))
    _point_blocks(d_dq, d_dv, M, data.tau, data.J, np.ones(f, dtype=np.bool_), r, Q, V, terms,
                  dK, dK)  # fmt: skip


def _static_torque_varies(dynamics: PartitionedDynamics, samples: int = 4) -> bool:
    """Whether tau_s(q) differs from zero at some of a few random configurations."""
    model = dynamics.model
    lower = np.where(np.isfinite(model.lowerPositionLimit), model.lowerPositionLimit, -np.pi)
    upper = np.where(np.isfinite(model.upperPositionLimit), model.upperPositionLimit, np.pi)
    for _ in range(samples):
        q = pin.randomConfiguration(model, np.maximum(lower, -np.pi), np.minimum(upper, np.pi))
        force = dynamics.static_force(q)
        if np.max(np.abs(dynamics.torque_map @ force), initial=0.0) > 1e-9 * (
            1.0 + np.max(np.abs(force), initial=0.0)
        ):
            return True
    return False


def _transformation(H: np.ndarray) -> tuple[np.ndarray, int]:
    """T of Eq. (4) and the rank of H.

    Selection matrices (each column a unit vector) give a permutation; otherwise the left
    singular vectors of H give an orthogonal T.
    """
    f, m = H.shape
    is_unit = np.isclose(np.abs(H), 1.0) | (H == 0)
    columns_are_units = bool(np.all(is_unit) and np.all(np.count_nonzero(H, axis=0) == 1))
    rows = np.flatnonzero(np.any(H != 0, axis=1))
    if columns_are_units and rows.size == m:
        others = np.setdiff1d(np.arange(f), rows)
        return np.eye(f)[np.concatenate([rows, others])], m
    U, s, _ = np.linalg.svd(H)
    rank = int(np.sum(s > RANK_TOL * max(s[0], 1.0)))
    return U.T, rank


register_warm_up(__name__, warm_up)
