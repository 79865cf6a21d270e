"""The robot's equation of motion (1) as a casadi expression, for the acados peer.

A serial (or tree) chain of 1-DoF joints is read from the Pinocchio model, numbers only:
each joint's placement in its parent (``model.jointPlacements``), its motion subspace S
(from ``JointModel.calc``: ``[0; a]`` for a revolute joint about the unit axis a,
``[a; 0]`` for a prismatic one), its body's spatial inertia (``model.inertias``), the
armature (``model.armature``) and the gravity (``model.gravity``). Fixed joints are
merged into their parent body when Pinocchio builds the model, so they need nothing here.
Joints of other kinds (spherical, planar, free-flyer, continuous with nq = 2, helical)
are refused with :class:`~predictive_control.errors.UnsupportedModelError`.

From those numbers the recursions are written out on casadi symbols, in Pinocchio's
conventions (spatial vectors ``[linear; angular]`` in each body's frame, ``a_0 = -g``):

* :meth:`CasadiChain.forward_dynamics`: the articulated-body algorithm (Featherstone,
  *Rigid Body Dynamics Algorithms*, Table 7.1) with the armature on each joint's
  articulated inertia, ``q'' = M^-1 (tau - C q' - g)``: linear in f, so the generated
  code and its derivatives stay small on long chains;
* :meth:`CasadiChain.inverse_dynamics`: the recursive Newton-Euler algorithm
  ``M q'' + C q' + g`` (armature included), from which the gravity torque g(q) of the
  static-effort cost term is taken;
* :meth:`CasadiChain.frame_position`: the forward kinematics of a frame's origin.

The equation of motion of the arm, Eq. (1), ``M q'' + C q' + g = H u + tau_passive(q, q')``,
is then :meth:`CasadiChain.acceleration`; the spring-damper torque is affine in the state
on these joints, and its coefficients come from
:meth:`~predictive_control.model.robot.Robot.passive_torque` itself.

This module imports casadi at import time; import it only through
:func:`~predictive_control.experiments.peers.acados_availability.require_acados`.
"""

from __future__ import annotations

import casadi as ca
import numpy as np

from ...errors import UnsupportedModelError
from ...model.robot import Robot

AXIS_TOL = 1e-12
"""A motion subspace entry counts as zero below this (S is a unit axis: exact zeros in
every Pinocchio 1-DoF joint of these kinds)."""


def _skew(w) -> ca.SX:
    """The cross-product matrix of a 3-vector."""
    return ca.vertcat(
        ca.horzcat(0, -w[2], w[1]),
        ca.horzcat(w[2], 0, -w[0]),
        ca.horzcat(-w[1], w[0], 0),
    )


def _motion_cross(v) -> ca.SX:
    """``v x`` on motion vectors [linear; angular], 6 x 6."""
    lin, ang = v[:3], v[3:]
    zero = ca.SX.zeros(3, 3)
    return ca.vertcat(ca.horzcat(_skew(ang), _skew(lin)), ca.horzcat(zero, _skew(ang)))


def _force_cross(v) -> ca.SX:
    """``v x*`` on force vectors [force; moment], 6 x 6 (= -(v x)^T)."""
    lin, ang = v[:3], v[3:]
    zero = ca.SX.zeros(3, 3)
    return ca.vertcat(ca.horzcat(_skew(ang), zero), ca.horzcat(_skew(lin), _skew(ang)))


def _rotation(axis: np.ndarray, angle) -> ca.SX:
    """Rodrigues' rotation about the unit ``axis`` by ``angle`` [rad]."""
    K = ca.DM(_skew_np(axis))
    return ca.DM.eye(3) + ca.sin(angle) * K + (1 - ca.cos(angle)) * ca.mtimes(K, K)


def _skew_np(w: np.ndarray) -> np.ndarray:
    return np.array([[0.0, -w[2], w[1]], [w[2], 0.0, -w[0]], [-w[1], w[0], 0.0]])


def _motion_transform(R, p) -> ca.SX:
    """The motion transform parent -> child of a child placed at (R, p) in its parent,
    ``X = [[R^T, -R^T [p]x], [0, R^T]]`` (6 x 6)."""
    Rt = R.T
    zero = ca.SX.zeros(3, 3)
    return ca.vertcat(ca.horzcat(Rt, -ca.mtimes(Rt, _skew(p))), ca.horzcat(zero, Rt))


class CasadiChain:
    """The kinematic tree of a robot's 1-DoF joints as numbers, with its recursions on
    casadi symbols.

    Args:
        robot: The robot; every joint must be revolute or prismatic (nq = nv).

    Raises:
        UnsupportedModelError: A joint of another kind, named with the fix.
    """

    def __init__(self, robot: Robot):
        model = robot.model
        self.robot = robot
        self.nv = model.nv
        self._parents: list[int] = []
        self._placements: list[tuple[np.ndarray, np.ndarray]] = []
        self._subspaces: list[np.ndarray] = []
        self._kinds: list[str] = []
        self._axes: list[np.ndarray] = []
        self._inertias: list[np.ndarray] = []
        self._index_v: list[int] = []
        for j in range(1, model.njoints):
            joint = model.joints[j]
            name = model.names[j]
            kind, axis, S = _joint_kind(joint, name, robot.source)
            placement = model.jointPlacements[j]
            self._parents.append(model.parents[j] - 1)  # -1: the universe
            self._placements.append((np.array(placement.rotation), np.array(placement.translation)))
            self._subspaces.append(S)
            self._kinds.append(kind)
            self._axes.append(axis)
            self._inertias.append(np.array(model.inertias[j].matrix()))
            self._index_v.append(joint.idx_v)
        self._armature = np.array(model.armature, dtype=float)
        gravity = model.gravity
        self._base_acceleration = -np.concatenate([gravity.linear, gravity.angular])
        dK, dC = robot.passive_torque_derivatives()
        self._dK, self._dC = dK, dC
        self._passive_offset = robot.passive_torque(np.zeros(model.nq), np.zeros(model.nv))
        self._H = np.array(robot.H, dtype=float)

    # -- kinematics ------------------------------------------------------------------------
    def _joint_transform(self, i: int, qi) -> tuple[ca.SX, ca.SX]:
        """(R, p) of joint i's body in its parent body at joint coordinate qi."""
        R0, p0 = self._placements[i]
        if self._kinds[i] == "revolute":
            return ca.mtimes(ca.DM(R0), _rotation(self._axes[i], qi)), ca.DM(p0)
        return ca.DM(R0), ca.DM(p0) + ca.mtimes(ca.DM(R0), ca.DM(self._axes[i])) * qi

    def _transforms(self, q) -> list[ca.SX]:
        """The motion transform parent -> child of every joint at q."""
        return [
            _motion_transform(*self._joint_transform(i, q[self._index_v[i]]))
            for i in range(len(self._parents))
        ]

    def frame_position(self, q, frame_id: int) -> ca.SX:
        """World position of a frame's origin [m], shape (3, 1) (forward kinematics).

        Args:
            q: Joint coordinates, casadi (nq, 1).
            frame_id: Pinocchio frame index.
        """
        model = self.robot.model
        frame = model.frames[frame_id]
        joint = getattr(frame, "parentJoint", None)
        joint = frame.parent if joint is None else joint
        chain = []
        while joint > 0:
            chain.append(joint - 1)
            joint = model.parents[joint]
        R, p = ca.DM.eye(3), ca.DM.zeros(3, 1)
        for i in reversed(chain):  # from the root outwards
            Ri, pi = self._joint_transform(i, q[self._index_v[i]])
            p = p + ca.mtimes(R, pi)
            R = ca.mtimes(R, Ri)
        return p + ca.mtimes(R, ca.DM(np.array(frame.placement.translation)))

    # -- dynamics --------------------------------------------------------------------------
    def forward_dynamics(self, q, v, tau) -> ca.SX:
        """q'' = M^-1 (tau - C q' - g) by the articulated-body algorithm, shape (f, 1).

        Args:
            q, v: Joint positions and velocities, casadi (f, 1).
            tau: Generalised joint force [N m], casadi (f, 1).
        """
        n = len(self._parents)
        X = self._transforms(q)
        S = [ca.DM(s) for s in self._subspaces]
        vel, bias, IA, pA = [None] * n, [None] * n, [None] * n, [None] * n
        for i in range(n):  # pass 1: velocities, velocity-product terms, rigid inertias
            parent = self._parents[i]
            vJ = S[i] * v[self._index_v[i]]
            vel[i] = vJ if parent < 0 else ca.mtimes(X[i], vel[parent]) + vJ
            bias[i] = ca.mtimes(_motion_cross(vel[i]), vJ)
            IA[i] = ca.SX(ca.DM(self._inertias[i]))
            pA[i] = ca.mtimes(_force_cross(vel[i]), ca.mtimes(IA[i], vel[i]))
        U, D, u = [None] * n, [None] * n, [None] * n
        for i in reversed(range(n)):  # pass 2: articulated inertias and bias forces
            iv = self._index_v[i]
            U[i] = ca.mtimes(IA[i], S[i])
            D[i] = ca.mtimes(S[i].T, U[i]) + self._armature[iv]
            u[i] = tau[iv] - ca.mtimes(S[i].T, pA[i])
            parent = self._parents[i]
            if parent >= 0:
                Ia = IA[i] - ca.mtimes(U[i], U[i].T) / D[i]
                pa = pA[i] + ca.mtimes(Ia, bias[i]) + U[i] * (u[i] / D[i])
                IA[parent] = IA[parent] + ca.mtimes([X[i].T, Ia, X[i]])
                pA[parent] = pA[parent] + ca.mtimes(X[i].T, pa)
        base = ca.DM(self._base_acceleration)
        acc, qdd = [None] * n, [None] * self.nv
        for i in range(n):  # pass 3: accelerations
            parent = self._parents[i]
            a_parent = base if parent < 0 else acc[parent]
            a = ca.mtimes(X[i], a_parent) + bias[i]
            qdd[self._index_v[i]] = (u[i] - ca.mtimes(U[i].T, a)) / D[i]
            acc[i] = a + S[i] * qdd[self._index_v[i]]
        return ca.vertcat(*qdd)

    def inverse_dynamics(self, q, v, a) -> ca.SX:
        """M q'' + C q' + g by the recursive Newton-Euler algorithm [N m], shape (f, 1)."""
        n = len(self._parents)
        X = self._transforms(q)
        S = [ca.DM(s) for s in self._subspaces]
        base = ca.DM(self._base_acceleration)
        vel, acc, force = [None] * n, [None] * n, [None] * n
        for i in range(n):
            parent = self._parents[i]
            iv = self._index_v[i]
            vJ = S[i] * v[iv]
            vel[i] = vJ if parent < 0 else ca.mtimes(X[i], vel[parent]) + vJ
            a_parent = base if parent < 0 else acc[parent]
            acc[i] = ca.mtimes(X[i], a_parent) + S[i] * a[iv] + ca.mtimes(_motion_cross(vel[i]), vJ)
            inertia = ca.DM(self._inertias[i])
            force[i] = ca.mtimes(inertia, acc[i]) + ca.mtimes(
                _force_cross(vel[i]), ca.mtimes(inertia, vel[i])
            )
        tau = [None] * self.nv
        for i in reversed(range(n)):
            iv = self._index_v[i]
            tau[iv] = ca.mtimes(S[i].T, force[i]) + self._armature[iv] * a[iv]
            parent = self._parents[i]
            if parent >= 0:
                force[parent] = force[parent] + ca.mtimes(X[i].T, force[i])
        return ca.vertcat(*tau)

    def passive_torque(self, q, v) -> ca.SX:
        """``-k (q - q_rest) - c q'`` [N m], shape (f, 1): the affine map of
        :meth:`Robot.passive_torque` (exact on revolute and prismatic joints)."""
        return (
            ca.DM(self._passive_offset)
            + ca.mtimes(ca.DM(self._dK), q)
            + ca.mtimes(ca.DM(self._dC), v)
        )

    def acceleration(self, q, v, u) -> ca.SX:
        """q'' of Eq. (1): ``M^-1 (H u + tau_passive(q, q') - C q' - g)``, shape (f, 1).

        Args:
            q, v: Joint positions and velocities, casadi (f, 1).
            u: Motor torques [N m], casadi (m, 1).
        """
        return self.forward_dynamics(q, v, ca.mtimes(ca.DM(self._H), u) + self.passive_torque(q, v))

    def gravity_torque(self, q) -> ca.SX:
        """g(q), the generalised gravity force [N m], shape (f, 1)."""
        zero = ca.SX.zeros(self.nv, 1)
        return self.inverse_dynamics(q, zero, zero)


def _joint_kind(joint, name: str, source: str) -> tuple[str, np.ndarray, np.ndarray]:
    """("revolute" | "prismatic", unit axis, motion subspace S (6,)) of a 1-DoF joint.

    Raises:
        UnsupportedModelError: Any other joint.
    """
    kind_name = joint.shortname()
    if joint.nq != 1 or joint.nv != 1:
        raise UnsupportedModelError(
            f"the acados peer models revolute and prismatic joints only; this joint is "
            f"{kind_name} (nq = {joint.nq}, nv = {joint.nv})",
            file=source,
            element=f"joint '{name}'",
            hint="lock it (--lock NAME=VALUE) or give it limits (a continuous joint becomes "
            "revolute)",
        )
    data = joint.createData()
    joint.calc(data, np.zeros(1))
    S = np.asarray(getattr(data.S, "matrix", lambda: data.S)(), dtype=float).reshape(6)
    lin, ang = S[:3], S[3:]
    if np.all(np.abs(lin) < AXIS_TOL) and abs(np.linalg.norm(ang) - 1.0) < AXIS_TOL:
        kind, axis = "revolute", ang
    elif np.all(np.abs(ang) < AXIS_TOL) and abs(np.linalg.norm(lin) - 1.0) < AXIS_TOL:
        kind, axis = "prismatic", lin
    else:
        raise UnsupportedModelError(
            f"the acados peer models revolute and prismatic joints only; this joint is "
            f"{kind_name} with motion subspace {S.round(6).tolist()}",
            file=source,
            element=f"joint '{name}'",
            hint="lock it (--lock NAME=VALUE)",
        )
    return kind, axis, S
