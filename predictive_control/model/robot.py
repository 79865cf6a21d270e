"""Robot description: a Pinocchio model plus its passive joints and actuation.

:func:`load_robot` turns a URDF (a path, a bundled robot name or an ``example-robot-data``
robot name) into an immutable :class:`Robot`. Underactuation lives here and only here: the
actuated and passive velocity indices, the distribution matrix ``H`` of Eq. (1), and the
passive spring-damper torque (:meth:`Robot.passive_torque`, the one place it is computed).
"""

from __future__ import annotations

import contextlib
import io
import math
import numbers
import os
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass, field

import numpy as np
import pinocchio as pin

from ..errors import (
    ActuationError,
    FrameNotFoundError,
    ModelError,
    PassiveJointError,
    SettingsError,
    URDFError,
)
from . import sources as robot_sources
from .passive_joints import (
    MOVABLE_JOINT_TYPES,
    PassiveJoint,
    parse_urdf_xml,
    read_passive_joints,
    read_urdf_text,
    urdf_joints_checked,
)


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
    _stiffness: np.ndarray = field(repr=False)
    _damping: np.ndarray = field(repr=False)
    _q_rest: np.ndarray = field(repr=False)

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
    def joint_names(self) -> list[str]:
        """Names of the movable joints in velocity order (one per DoF for 1-DoF joints)."""
        return [self.model.names[j] for j in range(1, self.model.njoints)]

    def neutral(self) -> np.ndarray:
        """Neutral configuration with the springs at their rest positions."""
        return self._q_rest.copy()

    def passive_torque(self, q: np.ndarray, v: np.ndarray) -> np.ndarray:
        """Spring-damper joint torque ``-k (q - q_rest) - c v`` [N m], shape (f,).

        This is the only place the passive torque is computed; it enters the equation of
        motion (1) through ``h`` (see :mod:`predictive_control.dynamics`).
        """
        if self._euclidean:
            deflection = q - self._q_rest
        else:
            deflection = pin.difference(self.model, self._q_rest, q)
        return -self._stiffness * deflection - self._damping * v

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
) -> Robot:
    """Load a robot with passive spring-damper joints.

    Args:
        source: A URDF path, a bundled robot name (``planar_3dof``, ``planar_4dof``) or an
            ``example-robot-data`` robot name (``ur5``, ``panda``, ...).
        tcp_frame: Frame whose origin is the TCP; default ``tcp`` if present, else the
            model's last frame.
        passive: Passive joints given as arguments; they override or add to the file's.
        locked_joints: Joints frozen at a value [rad or m] (Pinocchio reduced model). A
            joint the file marks passive may be locked (it is then no longer passive); a
            joint given in ``passive`` may not.
        actuation_matrix: Custom constant distribution matrix H of shape (f, m) with
            rank >= 1; default: one motor per non-passive DoF.
        package_dirs: Extra directories for ``package://`` mesh URIs.
        gravity: Gravity vector [m/s^2] in the world frame; default the model's.
        load_visuals: Load the visual geometry (meshes) for the viewer.

    Returns:
        The immutable :class:`Robot`.

    Raises:
        URDFError, PassiveJointError, FrameNotFoundError, ActuationError, ModelError: with
        the file, the element and the fix in the message.
        SettingsError: ``gravity`` is not a finite 3-vector.
    """
    gravity_vec = _gravity_vector(gravity)
    path, extra_dirs = robot_sources.resolve(source)
    file = str(path)
    text = read_urdf_text(path)
    root = parse_urdf_xml(text, file)
    passive_by_name = read_passive_joints(root, file)
    given = {pj.name for pj in passive}
    for pj in passive:
        passive_by_name[pj.name] = pj
    for name in locked_joints or {}:
        if name not in given:  # locked wins over the file's <pc:passive>
            passive_by_name.pop(name, None)

    try:
        model = pin.buildModelFromXML(text)
    except Exception as exc:  # Pinocchio raises plain RuntimeError/ValueError
        raise URDFError(f"Pinocchio cannot build a model: {exc}", file=file) from None
    if model.nv == 0:
        raise URDFError("the robot has no movable joint", file=file)

    dirs = [*package_dirs, *extra_dirs, str(path.parent)]
    visual_model, visual_note = (None, "visuals not loaded")
    if load_visuals:
        visual_model, visual_note = _load_visuals(model, text, dirs)

    if locked_joints:
        model, visual_model = _lock_joints(model, visual_model, locked_joints, file)
    if gravity_vec is not None:
        model.gravity.linear = gravity_vec

    joint_names = [model.names[j] for j in range(1, model.njoints)]
    urdf_types = {n: j.type for n, j in urdf_joints_checked(root, file).items()}
    for name in passive_by_name:
        if name in joint_names:
            continue
        if locked_joints and name in locked_joints:
            reason = "is locked, it cannot also be passive"
            hint = "give the joint either as passive or as locked, not both"
        elif urdf_types.get(name) not in (None, *MOVABLE_JOINT_TYPES):
            reason = f"is a {urdf_types[name]} joint, it cannot be passive"
            hint = "only revolute, continuous and prismatic joints can carry a spring; "
            hint += f"movable joints: {', '.join(joint_names)}"
        else:
            reason, hint = "no such movable joint", f"movable joints: {', '.join(joint_names)}"
        raise PassiveJointError(reason, joint=name, file=file, hint=hint)

    nv = model.nv
    stiffness, damping = np.zeros(nv), np.zeros(nv)
    q_rest = pin.neutral(model)
    passive_v = []
    for name, pj in passive_by_name.items():
        jid = model.getJointId(name)
        joint = model.joints[jid]
        if joint.nv != 1:
            raise PassiveJointError("only 1-DoF joints can be passive", joint=name, file=file)
        iv, iq = joint.idx_v, joint.idx_q
        stiffness[iv], damping[iv] = pj.stiffness, pj.damping
        if joint.nq == 1:
            q_rest[iq] = pj.rest_position
        else:  # continuous joint stored as (cos, sin)
            q_rest[iq : iq + 2] = np.cos(pj.rest_position), np.sin(pj.rest_position)
        passive_v.append(iv)
    passive_v_arr = np.array(sorted(passive_v), dtype=int)
    actuated_v_arr = np.array([i for i in range(nv) if i not in set(passive_v)], dtype=int)

    if actuation_matrix is None:
        H = np.zeros((nv, actuated_v_arr.size))
        H[actuated_v_arr, np.arange(actuated_v_arr.size)] = 1.0
        if H.shape[1] == 0:
            raise ActuationError(
                "every joint is passive: there is nothing to control",
                file=file,
                hint="leave at least one joint without <pc:passive> (or --passive)",
            )
    else:
        H = _actuation_matrix(actuation_matrix, nv, file)

    frame = tcp_frame or ("tcp" if model.existFrame("tcp") else model.frames[-1].name)
    if not model.existFrame(frame):
        raise FrameNotFoundError(frame, [f.name for f in model.frames], file=file)

    return Robot(
        name=root.get("name", path.stem),
        source=file,
        model=model,
        visual_model=visual_model,
        visual_note=visual_note,
        passive_joints=tuple(passive_by_name[n] for n in sorted(passive_by_name)),
        passive_v=passive_v_arr,
        actuated_v=actuated_v_arr,
        H=H,
        tcp_frame=frame,
        tcp_frame_id=frame_index(model, frame),
        _stiffness=stiffness,
        _damping=damping,
        _q_rest=q_rest,
    )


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


def _actuation_matrix(matrix: object, nv: int, file: str) -> np.ndarray:
    """A user's distribution matrix H as a finite (f, m) float array of rank >= 1."""
    try:
        H = np.array(matrix, dtype=float)
    except (TypeError, ValueError):
        raise ActuationError(
            f"actuation matrix must be a finite ({nv}, m) array of numbers, "
            f"got non-numeric entries",
            file=file,
        ) from None
    if H.ndim != 2 or H.shape[0] != nv or not np.all(np.isfinite(H)):
        raise ActuationError(
            f"actuation matrix must be a finite ({nv}, m) array, got shape {H.shape}",
            file=file,
            hint="one row per degree of freedom, one column per motor",
        )
    if H.shape[1] == 0 or np.linalg.matrix_rank(H) == 0:
        raise ActuationError(
            f"the actuation matrix (shape {H.shape}) has rank 0: no joint is driven",
            file=file,
            hint="give at least one nonzero column (a motor acting on some joint)",
        )
    return H


def _load_visuals(
    model: pin.Model, text: str, package_dirs: list[str]
) -> tuple[pin.GeometryModel | None, str]:
    """Build the visual geometry; on missing meshes keep the model and say why."""
    captured = io.StringIO()
    try:
        with contextlib.redirect_stderr(captured):
            geom = pin.buildGeomFromUrdfString(
                model, text, pin.GeometryType.VISUAL, package_dirs=package_dirs
            )
    except Exception as exc:
        first = str(exc).strip().splitlines()[0] if str(exc).strip() else type(exc).__name__
        return None, f"visual meshes could not be loaded ({first}); the viewer draws frames"
    return geom, ""


def _lock_joints(
    model: pin.Model,
    visual_model: pin.GeometryModel | None,
    locked: Mapping[str, float],
    file: str,
) -> tuple[pin.Model, pin.GeometryModel | None]:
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
        if isinstance(value, bool) or not isinstance(value, numbers.Real):
            value = math.nan
        if not math.isfinite(value):
            raise ModelError(
                f"cannot lock the joint at {locked[name]!r}: not a finite number",
                file=file,
                element=f"joint '{name}'",
                hint="give the locked position in rad (or m for a prismatic joint)",
            )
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


__all__ = ["Robot", "load_robot"]


def frame_index(model: pin.Model, name: str) -> int:
    """Index of the frame called ``name``.

    A URDF may give a joint and a link the same name (Pinocchio then has two frames of it,
    and ``getFrameId`` refuses to choose); the link's frame is taken, which for a fixed
    joint is at the same place.
    """
    matches = [i for i, frame in enumerate(model.frames) if frame.name == name]
    if len(matches) == 1:
        return matches[0]
    bodies = [i for i in matches if model.frames[i].type == pin.FrameType.BODY]
    return (bodies or matches)[0]
