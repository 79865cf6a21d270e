"""The equation of motion written linearly in the parameters to identify.

Eq. (1), ``M(q) q'' + C(q, q') q' + g(q) = H tau + tau_p(q, q')``, is linear in every
body's ten inertial parameters (``ID(q, q', q'') = Y(q, q', q'') pi``, Pinocchio's
``computeJointTorqueRegressor``) and, on a passive joint j, in (k_j, c_j, b_j = k_j q_rest_j):
``tau_p,j = -k_j q_j - c_j q'_j + b_j``. With the unknowns x on the left and everything the
model knows on the right, each sample gives the rows

    [q_j, q'_j, -1] (k_j, c_j, b_j) + Y_L pi_L = H tau + tau_p,known - Y pi_known

for the passive joints j and links L identified. Two kinds of link unknown:

* ``mass``: one column, the link's mass with the shape of the file (centre of mass kept,
  rotational inertia scaled with the mass, the convention of ``--plant-scale mass:LINK``):
  ``pi_L = (m / m_file) pi_L,file``;
* ``inertial``: the link's ten parameters in its joint's frame (mass, first moments
  m c, rotational inertia about the joint frame's origin), those the motion does not
  excite held at the file's values (:mod:`~predictive_control.identification.estimation`).

Only the passive joints' rows are used when no link is identified: the motor rows hold no
information on the springs.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pinocchio as pin

from ..errors import ModelError, PassiveJointError, SettingsError
from ..model.passive_joints import UNITS
from ..model.physical_parameters import LinkInertia, link_inertia
from ..model.robot import Robot

INERTIAL_NAMES = ("m", "m_cx", "m_cy", "m_cz", "I_xx", "I_xy", "I_yy", "I_xz", "I_yz", "I_zz")
"""The ten parameters of a body in Pinocchio's order (about the joint frame's origin)."""
INERTIAL_UNITS = ("kg", "kg m", "kg m", "kg m", *("kg m^2",) * 6)


@dataclass(frozen=True)
class Unknown:
    """One parameter to identify.

    Attributes:
        name: ``JOINT.stiffness``, ``JOINT.damping``, ``JOINT.spring_offset`` (k q_rest),
            ``LINK.mass`` or ``LINK.m_cx``, ... (the inertial names).
        owner: The joint or link.
        kind: "passive", "mass" or "inertial".
        unit: Its unit.
        nominal: The model's value.
    """

    name: str
    owner: str
    kind: str
    unit: str
    nominal: float


@dataclass(frozen=True)
class Parameters:
    """What to identify.

    Attributes:
        passive: Passive joints whose k, c and q_rest are identified.
        masses: Links whose mass is identified (the file's shape kept).
        inertials: Links whose ten inertial parameters are identified.
    """

    passive: tuple[str, ...] = ()
    masses: tuple[str, ...] = ()
    inertials: tuple[str, ...] = ()

    def __post_init__(self) -> None:
        for label in ("passive", "masses", "inertials"):
            value = getattr(self, label)
            if isinstance(value, str):
                value = (value,)
            object.__setattr__(self, label, tuple(value))
        both = set(self.masses) & set(self.inertials)
        if both:
            raise SettingsError(
                "links", sorted(both), "a link's mass or its inertial parameters, not both"
            )
        if not (self.passive or self.masses or self.inertials):
            raise SettingsError("parameters", "none", "name a passive joint or a link")


class Regressor:
    """The rows of Eq. (1) linear in the unknowns, for one robot and parameter set.

    Args:
        robot: The model (its passive joints and the file's link inertias are the nominal
            values).
        parameters: What to identify.

    Raises:
        PassiveJointError: A joint is not passive in the robot.
        ModelError: A link cannot be read, or its mass is 0 where its mass is asked for.
    """

    def __init__(self, robot: Robot, parameters: Parameters):
        self.robot = robot
        self.parameters = parameters
        model = robot.model
        self._model, self._data = model, model.createData()
        by_name = {pj.name: pj for pj in robot.passive_joints}
        unknowns: list[Unknown] = []
        self._passive: list[tuple[int, int]] = []  # (column of k, velocity index)
        for name in parameters.passive:
            if name not in by_name:
                raise PassiveJointError(
                    "is not a passive joint of the model",
                    joint=name,
                    file=robot.source,
                    hint=f"passive joints: {', '.join(by_name) or 'none'} (add one with "
                    "--passive JOINT:K:C[:Q_REST], the values as a first guess)",
                )
            pj = by_name[name]
            joint = model.joints[model.getJointId(name)]
            k_unit, c_unit, q_unit = UNITS.get(_urdf_type(joint), UNITS["revolute"])
            self._passive.append((len(unknowns), joint.idx_v))
            unknowns += [
                Unknown(f"{name}.stiffness", name, "passive", k_unit, pj.stiffness),
                Unknown(f"{name}.damping", name, "passive", c_unit, pj.damping),
                Unknown(
                    f"{name}.spring_offset", name, "passive", k_unit.replace(f"/{q_unit}", ""),
                    pj.stiffness * pj.rest_position,
                ),
            ]  # fmt: skip
        self.links: dict[str, LinkInertia] = {}
        self._link_columns: list[tuple[int, LinkInertia, str]] = []
        for name in parameters.masses:
            inertia = self._link(name, "--mass")
            if inertia.inertia.mass <= 0:
                raise ModelError(
                    f"--mass {name}: the file gives the link no mass, so it has no shape to scale",
                    file=robot.source,
                    element=f"link '{name}'",
                    hint=f"identify all its inertial parameters instead (--inertial {name})",
                )
            self._link_columns.append((len(unknowns), inertia, "mass"))
            unknowns.append(Unknown(f"{name}.mass", name, "mass", "kg", inertia.inertia.mass))
        for name in parameters.inertials:
            inertia = self._link(name, "--inertial")
            self._link_columns.append((len(unknowns), inertia, "inertial"))
            nominal = inertia.in_joint_frame()
            unknowns += [
                Unknown(f"{name}.{label}", name, "inertial", unit, float(value))
                for label, unit, value in zip(INERTIAL_NAMES, INERTIAL_UNITS, nominal)
            ]
        self.unknowns = tuple(unknowns)
        known = np.concatenate(
            [model.inertias[j].toDynamicParameters() for j in range(1, model.njoints)]
        )
        for _, inertia, _ in self._link_columns:
            body = slice(10 * (inertia.joint_id - 1), 10 * inertia.joint_id)
            known[body] -= inertia.in_joint_frame()
        self._known = known
        """Every body's parameters less the identified links' file values, (10 (njoints-1),)."""
        identified = {v for _, v in self._passive}
        self._other_passive = [
            pj for pj in robot.passive_joints if pj.name not in set(parameters.passive)
        ]
        self.rows = (
            np.array(sorted(identified), dtype=int)
            if not self._link_columns
            else np.arange(model.nv)
        )
        """The velocity indices of the equations used."""
        self._identified_v = identified

    def _link(self, name: str, option: str) -> LinkInertia:
        if name not in self.links:
            self.links[name] = link_inertia(self.robot, name, f"{option} {name}")
        return self.links[name]

    @property
    def nominal(self) -> np.ndarray:
        """The model's value of every unknown, shape (P,)."""
        return np.array([u.nominal for u in self.unknowns])

    @property
    def names(self) -> list[str]:
        """The unknowns' names."""
        return [u.name for u in self.unknowns]

    def build(
        self, q: np.ndarray, v: np.ndarray, a: np.ndarray, tau: np.ndarray, positions: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray]:
        """The rows at every sample.

        Args:
            q: Configurations, shape (n, nq).
            v, a: Velocities and accelerations, shape (n, f).
            tau: Motor inputs, shape (n, m).
            positions: Joint positions (one per DoF: the angle of a continuous joint),
                shape (n, f): the springs' columns.

        Returns:
            (A of shape (n, R, P), y of shape (n, R)), R = len(:attr:`rows`).
        """
        n, rows, P = q.shape[0], self.rows, len(self.unknowns)
        A = np.zeros((n, rows.size, P))
        y = np.empty((n, rows.size))
        force = tau @ self.robot.H.T  # H tau, (n, f)
        force += self._known_passive(positions, v)
        model, data = self._model, self._data
        with_links = bool(self._link_columns)
        regressor = pin.computeJointTorqueRegressor
        for k in range(n):
            if with_links:
                Y = regressor(model, data, q[k], v[k], a[k])
                y[k] = force[k, rows] - (Y @ self._known)[rows]
                for col, inertia, kind in self._link_columns:
                    body = Y[rows, 10 * (inertia.joint_id - 1) : 10 * inertia.joint_id]
                    if kind == "mass":
                        A[k, :, col] = body @ (inertia.in_joint_frame() / inertia.inertia.mass)
                    else:
                        A[k, :, col : col + 10] = body
            else:
                y[k] = force[k, rows] - pin.rnea(model, data, q[k], v[k], a[k])[rows]
        row_of = {int(r): i for i, r in enumerate(rows)}
        for col, iv in self._passive:
            r = row_of[iv]
            A[:, r, col] = positions[:, iv]
            A[:, r, col + 1] = v[:, iv]
            A[:, r, col + 2] = -1.0
        return A, y

    def _known_passive(self, positions: np.ndarray, v: np.ndarray) -> np.ndarray:
        """The spring-damper torque of the passive joints not identified, (n, f)."""
        out = np.zeros_like(v)
        model = self._model
        for pj in self._other_passive:
            iv = model.joints[model.getJointId(pj.name)].idx_v
            out[:, iv] = (
                -pj.stiffness * (positions[:, iv] - pj.rest_position) - pj.damping * v[:, iv]
            )
        return out

    def passive_torque(self, x: np.ndarray, positions: np.ndarray, v: np.ndarray) -> np.ndarray:
        """The spring-damper torque of every passive joint with the identified values x
        for those identified, (n, f)."""
        out = self._known_passive(positions, v)
        for col, iv in self._passive:
            k, c, b = x[col : col + 3]
            out[:, iv] = -k * positions[:, iv] - c * v[:, iv] + b
        return out

    def body_parameters(self, x: np.ndarray) -> np.ndarray:
        """Every body's ten parameters with the identified links' x, (10 (njoints-1),)."""
        pi = self._known.copy()
        for col, inertia, kind in self._link_columns:
            body = slice(10 * (inertia.joint_id - 1), 10 * inertia.joint_id)
            if kind == "mass":
                pi[body] += x[col] / inertia.inertia.mass * inertia.in_joint_frame()
            else:
                pi[body] += x[col : col + 10]
        return pi

    def link_parameters(self, x: np.ndarray) -> dict[str, np.ndarray]:
        """Each identified link's ten parameters in its joint frame, by link."""
        out = {}
        for col, inertia, kind in self._link_columns:
            if kind == "mass":
                out[inertia.link] = x[col] / inertia.inertia.mass * inertia.in_joint_frame()
            else:
                out[inertia.link] = np.array(x[col : col + 10])
        return out


def _urdf_type(joint) -> str:
    return "prismatic" if "Prismatic" in joint.shortname() else "revolute"
