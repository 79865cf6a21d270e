"""Robot description: a Pinocchio model plus its passive joints and actuation.

:func:`load_robot` turns a URDF (a path, a bundled robot name or an ``example-robot-data``
robot name) into an immutable :class:`Robot`. Underactuation lives here and only here: the
actuated and passive velocity indices, the distribution matrix ``H`` of Eq. (1), and the
passive spring-damper torque (:meth:`Robot.passive_torque`, the one place it is computed).
"""

from __future__ import annotations

import os
import warnings
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass, field, replace

import numpy as np
import pinocchio as pin

from ..errors import (
    ModelWarning,
    PassiveJointError,
    SettingsError,
    UnsupportedModelError,
    URDFError,
)
from . import sources as robot_sources
from .actuation import build_actuation, joint_of_coordinate
from .frames import frame_index, tcp_frame_at
from .joint_limits import JointLimitOverride, JointLimits
from .joint_locks import FLOATING_JOINTS, check_lock_value, lock_joints
from .motor_limits import MotorLimit
from .passive_joints import MOVABLE_JOINT_TYPES, PassiveJoint, parse_xml, read_urdf_text
from .robot_file import RobotFile, read_robot_file, show_passive
from .spring_damper import spring_damper_arrays, spring_damper_torque


@dataclass(frozen=True, eq=False)
class Robot:
    """An arm with passive spring-damper joints, ready for the controller.

    Attributes:
        name: Robot name (URDF ``<robot name>`` or the name it was loaded by).
        source: Where it was loaded from (file path).
        model: Pinocchio kinematic/dynamic model (joints in URDF, i.e. relative, angles).
        visual_model: Pinocchio visual geometry, or None when meshes could not be loaded.
        visual_note: Why ``visual_model`` is missing or reduced (empty when complete).
        passive_joints: The passive joints with their k, c and q_rest.
        passive_v: Velocity indices of the passive joints, shape (f - m_joint,).
        actuated_v: Velocity indices of the motor-driven joints.
        H: Distribution matrix of Eq. (1), shape (f, m).
        tcp_frame: Name of the frame whose origin is the tool centre point.
        tcp_frame_id: Its Pinocchio frame index.
        notes: Content of the robot file that is not modelled, or locked (one line each).
        motor_limits: The file's torque limit of each limited motor-driven joint, with its
            source (URDF ``<limit effort>``, MJCF actuator ranges).
        joint_limits: The joints' position and velocity limits
            (:class:`~predictive_control.model.joint_limits.JointLimits`: the file's,
            overridden or switched off at load), or None (a robot built by hand: none).
        tcp_offset: The TCP's offset [m] in the axes of the frame it was given on (a tool
            point fixed on that frame's link; the TCP frame was added at load), or None.
    """

    name: str
    source: str
    model: pin.Model
    visual_model: pin.GeometryModel | None
    visual_note: str
    passive_joints: tuple[PassiveJoint, ...]
    passive_v: np.ndarray
    actuated_v: np.ndarray
    H: np.ndarray
    tcp_frame: str
    tcp_frame_id: int
    notes: tuple[str, ...]
    motor_limits: tuple[MotorLimit, ...]
    _stiffness: np.ndarray = field(repr=False)
    _damping: np.ndarray = field(repr=False)
    _q_rest: np.ndarray = field(repr=False)
    joint_limits: JointLimits | None = None
    tcp_offset: tuple[float, float, float] | None = None

    def __post_init__(self) -> None:
        for array in (self.passive_v, self.actuated_v, self.H, self._stiffness, self._damping):
            array.setflags(write=False)

    @property
    def nq(self) -> int:
        """Configuration dimension."""
        return self.model.nq

    @property
    def nv(self) -> int:
        """Number of degrees of freedom f (velocity dimension)."""
        return self.model.nv

    @property
    def n_actuators(self) -> int:
        """Number of independent inputs m (columns of H)."""
        return self.H.shape[1]

    @property
    def joint_names_by_velocity(self) -> list[str]:
        """The name of the joint of each velocity index (f entries)."""
        names = []
        for j in range(1, self.model.njoints):
            names += [self.model.names[j]] * self.model.joints[j].nv
        return names

    @property
    def joint_names(self) -> list[str]:
        """Names of the movable joints in velocity order (one per DoF for 1-DoF joints)."""
        return [self.model.names[j] for j in range(1, self.model.njoints)]

    def with_rest_positions(self, rest: Mapping[str, float], source: str) -> Robot:
        """This robot with other spring rest positions [rad or m] for some passive joints
        (e.g. those that balance gravity at a start configuration).

        Raises:
            PassiveJointError: A name is not a passive joint with a spring.
        """
        joints = {pj.name: pj for pj in self.passive_joints}
        for name, value in rest.items():
            if name not in joints:
                raise PassiveJointError(
                    "is not a passive joint",
                    joint=name,
                    file=self.source,
                    hint=f"passive joints: {', '.join(joints) or 'none'}",
                )
            joints[name] = replace(joints[name], rest_position=float(value), source=source)
        passive = tuple(joints[n] for n in sorted(joints))
        _, _, q_rest = spring_damper_arrays(self.model, passive, self.source)
        return replace(self, passive_joints=passive, _q_rest=q_rest)

    def neutral(self) -> np.ndarray:
        """Neutral configuration with the springs at their rest positions."""
        return self._q_rest.copy()

    def configuration(self, values: Sequence[float] | np.ndarray, name: str = "q0") -> np.ndarray:
        """Pinocchio's configuration q, shape (nq,), from one value per joint.

        Args:
            values: One position per joint in velocity order [rad or m], shape (nv,); a
                continuous joint's as its angle (stored as cos, sin). A configuration of
                shape (nq,) (e.g. a row of a result's ``q``) is taken as it is, its
                continuous joints' (cos, sin) pairs normalised.
            name: The setting's name for the error message.

        Raises:
            SettingsError: Neither shape, or a value that is not finite; the message names
                the joints in order.
        """
        q = np.asarray(values, dtype=float).ravel()
        model = self.model
        if not np.all(np.isfinite(q)) or q.size not in (model.nv, model.nq):
            continuous = [n for n, j in self._joints() if j.nq == 2 and j.nv == 1]
            also = (
                f" (continuous joints {', '.join(continuous)} as an angle, or {model.nq} "
                "values of Pinocchio's configuration with their cos, sin)"
                if continuous
                else ""
            )
            raise SettingsError(
                name,
                np.asarray(values).tolist(),
                f"needs {model.nv} finite values, one per joint in this order [rad or m]: "
                f"{', '.join(self.joint_names_by_velocity)}{also}",
            )
        if model.nq == model.nv:
            return q
        if q.size == model.nq:
            return pin.normalize(model, q)
        out = pin.neutral(model)
        for _, joint in self._joints():
            part = q[joint.idx_v : joint.idx_v + joint.nv]
            if joint.nq == 2 and joint.nv == 1:
                out[joint.idx_q : joint.idx_q + 2] = np.cos(part[0]), np.sin(part[0])
            else:
                out[joint.idx_q : joint.idx_q + joint.nq] = part
        return out

    def _joints(self) -> list[tuple[str, pin.JointModel]]:
        return [(self.model.names[j], self.model.joints[j]) for j in range(1, self.model.njoints)]

    def passive_torque(self, q: np.ndarray, v: np.ndarray) -> np.ndarray:
        """Spring-damper joint torque ``-k (q - q_rest) - c v`` [N m], shape (f,): the law
        of :mod:`~predictive_control.model.spring_damper` (the one place it is written),
        which enters the equation of motion (1) through ``h``.
        """
        if self._euclidean:
            deflection = q - self._q_rest
        else:
            deflection = pin.difference(self.model, self._q_rest, q)
        return spring_damper_torque(-self._stiffness, deflection, self._damping, v)

    @property
    def _euclidean(self) -> bool:
        return self.model.nq == self.model.nv

    def passive_torque_derivatives(self) -> tuple[np.ndarray, np.ndarray]:
        """Derivatives of :meth:`passive_torque` w.r.t. (q, v): diagonal (f, f) matrices.

        Exact for 1-DoF joints whose configuration is Euclidean (revolute, prismatic);
        the tangent-space derivative for continuous joints.
        """
        return -np.diag(self._stiffness), -np.diag(self._damping)

    def frame_names(self) -> list[str]:
        """All frame names of the model."""
        return [f.name for f in self.model.frames]

    def describe_passive(self) -> str:
        """The passive joints with k, c and where each was declared (for ``describe``)."""
        if not self.passive_joints:
            return "none"
        return ", ".join(
            f"{p.name} (k={p.stiffness:g}, c={p.damping:g}"
            + (f", q_rest={p.rest_position:g}" if p.rest_position else "")
            + (f"; {p.source}" if p.source else "")
            + ")"
            for p in self.passive_joints
        )

    def describe_limits(self) -> str:
        """The file's motor torque limits with their sources (for ``describe``)."""
        return ", ".join(limit.describe() for limit in self.motor_limits) or "none"

    def limits_summary(self) -> list[dict[str, object]]:
        """The file's motor torque limits as JSON-ready rows (for ``summary.json``)."""
        return [
            {"joint": m.joint, "joint_torque": m.joint_torque, "source": m.source}
            for m in self.motor_limits
        ]

    def passive_summary(self) -> list[dict[str, object]]:
        """The passive joints as JSON-ready rows (for ``summary.json``)."""
        return [
            {
                "name": p.name,
                "stiffness": p.stiffness,
                "damping": p.damping,
                "rest_position": p.rest_position,
                "source": p.source,
            }
            for p in self.passive_joints
        ]


def load_robot(
    source: str | os.PathLike[str],
    *,
    tcp_frame: str | None = None,
    passive: Iterable[PassiveJoint] = (),
    locked_joints: Mapping[str, float] | None = None,
    actuation_matrix: np.ndarray | None = None,
    package_dirs: Sequence[str] = (),
    gravity: Sequence[float] | None = None,
    load_visuals: bool = True,
    fixed_base: bool = False,
    joint_limits: bool = True,
    joint_limit_overrides: Sequence[JointLimitOverride] = (),
    tcp_offset: Sequence[float] | None = None,
) -> Robot:
    """Load a robot with passive spring-damper joints from a URDF or MJCF file.

    Springs are read in every form the ecosystem uses, each ending in the same
    :class:`PassiveJoint` (whose ``source`` says where it came from): ``<pc:passive>`` and
    Gazebo's ``<springStiffness>`` in a URDF, joint ``stiffness``/``damping``/``springref``
    in MJCF (where ``<motor>`` elements say which joints are actuated), and ``passive``.
    Two declarations of one joint in the file that disagree are an error. Content that
    changes the dynamics and is not modelled is named in one :class:`ModelWarning` (and
    in ``Robot.notes``); mimic joints are locked consistently, with a note.

    Args:
        source: A URDF or MJCF path, a bundled robot name (``planar_3dof``, ...) or an
            ``example-robot-data`` robot name (``ur5``, ``panda``, ...).
        tcp_frame: Frame whose origin is the TCP; default ``tcp`` if present, else the
            model's last frame.
        passive: Passive joints given as arguments; they override or add to the file's.
        locked_joints: Joints frozen at a value [rad or m] (Pinocchio reduced model). A
            joint the file marks passive may be locked (it is then no longer passive); a
            joint given in ``passive`` may not.
        actuation_matrix: Custom constant distribution matrix H of shape (f, m) with
            rank >= 1; default: one motor per non-passive DoF (with MJCF, the motors'
            gears).
        package_dirs: Extra directories for ``package://`` mesh URIs.
        gravity: Gravity vector [m/s^2] in the world frame; default the model's.
        load_visuals: Load the visual geometry (meshes) for the viewer.
        fixed_base: Weld the base of a floating-base robot to the world (a free joint in
            the file is locked at the identity); without it such a robot is refused.
        joint_limits: Read the file's joint position and velocity limits
            (:mod:`.joint_limits`); False: the robot has none.
        joint_limit_overrides: Limits that replace the file's for some joints (applied
            also when ``joint_limits`` is False).
        tcp_offset: A tool point [m] fixed on the TCP frame's link, in that frame's axes:
            a frame ``<tcp_frame>_offset`` is added to the model there and is the TCP.

    Returns:
        The immutable :class:`Robot`.

    Raises:
        URDFError, PassiveJointError, FrameNotFoundError, ActuationError, ModelError,
        UnsupportedModelError: with the file, the element and the fix in the message.
        SettingsError: ``gravity`` is not a finite 3-vector.
    """
    gravity_vec = _gravity_vector(gravity)
    path, extra_dirs = robot_sources.resolve(source)
    file = str(path)
    text = read_urdf_text(path)
    content = read_robot_file(path, text, parse_xml(text, file), file)
    model = content.model
    if model.nv == 0:
        raise URDFError("the robot has no movable joint", file=file)
    if content.floating is not None and not fixed_base:
        raise UnsupportedModelError(
            f"'{content.name}' is a floating-base robot ({content.floating}); the toolkit "
            "tracks paths with fixed-base arms",
            file=file,
            hint="pass --fixed-base (fixed_base=True) to weld its base to the world, or "
            "pick a fixed-base model",
        )
    notes: list[str] = list(content.checks)
    passive_by_name, given = _passive_joints(content, passive, file)
    locks = _locks(content, locked_joints, given, passive_by_name, fixed_base, notes, file)

    inferred = robot_sources.package_dirs_for(path, text)
    dirs = [*package_dirs, *extra_dirs, *inferred, str(path.parent)]
    visual_model, visual_note = (None, "visuals not loaded")
    if load_visuals:
        visual_model, visual_note = content.visuals(model, dirs)
    if locks:
        model, visual_model = lock_joints(model, visual_model, locks, file)
    if gravity_vec is not None:
        model.gravity.linear = gravity_vec
    _check_passive_names(model, content, passive_by_name, locks, file)

    stiffness, damping, q_rest = spring_damper_arrays(model, passive_by_name.values(), file)
    H, passive_v, actuated_v = build_actuation(
        model, content.gear, passive_by_name, actuation_matrix, file
    )
    motor_limits = content.motor_limits(
        model, [joint_of_coordinate(model, iv) for iv in actuated_v]
    )

    frame, offset = tcp_frame_at(model, tcp_frame, tcp_offset, file)
    limits = JointLimits.from_model(model, passive_v, file, content.ranges)
    if not joint_limits:
        limits = limits.without()
    if joint_limit_overrides:
        limits = limits.overridden(tuple(joint_limit_overrides))

    if notes:
        warnings.warn(
            ModelWarning(f"{content.name or path.stem}: {' | '.join(notes)}"), stacklevel=2
        )
    return Robot(
        name=content.name or path.stem,
        source=file,
        model=model,
        visual_model=visual_model,
        visual_note=visual_note,
        passive_joints=tuple(passive_by_name[n] for n in sorted(passive_by_name)),
        passive_v=passive_v,
        actuated_v=actuated_v,
        H=H,
        tcp_frame=frame,
        tcp_frame_id=frame_index(model, frame),
        notes=tuple(notes),
        motor_limits=motor_limits,
        _stiffness=stiffness,
        _damping=damping,
        _q_rest=q_rest,
        joint_limits=limits,
        tcp_offset=offset,
    )


def _passive_joints(
    content: RobotFile, passive: Iterable[PassiveJoint], file: str
) -> tuple[dict[str, PassiveJoint], dict[str, PassiveJoint]]:
    """The file's passive joints with the given ones added or replacing them, and the
    given ones by name.

    Raises:
        PassiveJointError: One joint given twice with different values.
    """
    passive_by_name = dict(content.passive)
    given: dict[str, PassiveJoint] = {}
    for pj in passive:
        pj = pj if pj.source else replace(pj, source="passive= argument")
        if pj.name in given and given[pj.name] != pj:
            raise PassiveJointError(
                f"declared twice with different values ({given[pj.name].source}: "
                f"{show_passive(given[pj.name])}; {pj.source}: {show_passive(pj)})",
                joint=pj.name,
                file=file,
                hint="give each passive joint once",
            )
        given[pj.name] = pj
    for name, pj in given.items():
        old = passive_by_name.get(name)
        if old is not None and old != pj:
            pj = replace(pj, source=f"{pj.source} (replaces {old.source})")
        passive_by_name[name] = pj
    return passive_by_name, given


def _locks(
    content: RobotFile,
    locked_joints: Mapping[str, float] | None,
    given: Mapping[str, PassiveJoint],
    passive_by_name: dict[str, PassiveJoint],
    fixed_base: bool,
    notes: list[str],
    file: str,
) -> dict[str, float | None]:
    """Every joint to lock and its position (None: the neutral one): the user's locks,
    the mimic groups, a welded floating base. A joint the file marks passive and the user
    locks is no longer passive (removed from ``passive_by_name``); notes are added.

    Raises:
        ModelError: A lock that is not a finite number. PassiveJointError: A mimic joint
            declared passive.
    """
    user_locks = dict(locked_joints or {})
    for name, value in user_locks.items():
        check_lock_value(name, value, file)
    for name in user_locks:
        if name not in given:  # locked wins over the file's declaration
            passive_by_name.pop(name, None)
    mimic_positions = content.mimic_locks(user_locks)
    for name in mimic_positions:
        if name in passive_by_name:
            raise PassiveJointError(
                "is a mimic joint (locked with its group): it cannot be passive",
                joint=name,
                file=file,
                hint="remove its spring declaration or its <mimic>",
            )
    if content.mimic_note:
        notes.append(content.mimic_note)
    locks: dict[str, float | None] = {**user_locks, **mimic_positions}
    ignored = content.ignored(set(passive_by_name), set(locks))
    if ignored:
        notes.insert(0, f"not modelled: {'; '.join(ignored)}")
    if fixed_base and content.floating is not None:
        model = content.model
        for jid in range(1, model.njoints):
            if model.joints[jid].shortname() in FLOATING_JOINTS:
                locks[model.names[jid]] = None
        notes.append(f"the floating base is welded to the world (fixed_base): {content.floating}")
    return locks


def _check_passive_names(
    model: pin.Model,
    content: RobotFile,
    passive_by_name: Mapping[str, PassiveJoint],
    locks: Mapping[str, float | None],
    file: str,
) -> None:
    """Every passive joint is a movable joint of the (reduced) model.

    Raises:
        PassiveJointError: Naming why (locked, not movable, unknown) and the movable joints.
    """
    joint_names = [model.names[j] for j in range(1, model.njoints)]
    for name in passive_by_name:
        if name in joint_names:
            continue
        if name in locks:
            reason = "is locked, it cannot also be passive"
            hint = "give the joint either as passive or as locked, not both"
        elif content.joint_types.get(name) not in (None, *MOVABLE_JOINT_TYPES):
            reason = f"is a {content.joint_types[name]} joint, it cannot be passive"
            hint = "only revolute, continuous and prismatic joints can carry a spring; "
            hint += f"movable joints: {', '.join(joint_names)}"
        else:
            reason, hint = "no such movable joint", f"movable joints: {', '.join(joint_names)}"
        raise PassiveJointError(reason, joint=name, file=file, hint=hint)


def _gravity_vector(gravity: Sequence[float] | None) -> np.ndarray | None:
    """``gravity`` as a finite float array of shape (3,) [m/s^2], or None."""
    if gravity is None:
        return None
    try:
        g = np.array(gravity, dtype=float)
    except (TypeError, ValueError):
        g = None
    if g is None or g.shape != (3,) or not np.all(np.isfinite(g)):
        raise SettingsError(
            "gravity", gravity, "needs three finite numbers (x, y, z) in m/s^2, world frame"
        )
    return g


__all__ = ["Robot", "frame_index", "load_robot"]
