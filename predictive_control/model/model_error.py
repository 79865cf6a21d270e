"""Model error: a plant robot that differs from the controller's model.

The closed loop may integrate another robot than the one the controller plans with:

* :class:`ModelScale` and :func:`scaled_robot`: the controller's robot with the passive
  joints' stiffness and damping and some links' masses multiplied by factors
  (``--plant-scale stiffness=0.8 --plant-scale mass:tip=1.2``, :func:`parse_scale`);
* :func:`load_plant_robot`: another robot file with the same joints (``--plant-robot FILE``),
  checked by :func:`check_same_joints`.

Mass scaling convention: a link's mass and its rotational inertia about its own centre of
mass are multiplied by the same factor s and the centre of mass stays where it is (the
same shape of a uniformly denser material). Its spatial inertia becomes ``s Y_link``;
spatial inertias add, so the body of the joint the link is attached to changes by
``(s - 1) Y_link`` expressed in that joint's frame. ``Y_link`` is read from the link's
``<inertial>`` in the robot file (Pinocchio keeps only the sum per joint;
:func:`~predictive_control.model.physical_parameters.link_inertia`).
"""

from __future__ import annotations

import math
import re
from collections.abc import Iterable, Mapping
from dataclasses import dataclass, replace

import numpy as np
import pinocchio as pin

from ..errors import ModelError, PassiveJointError, SettingsError
from .physical_parameters import link_inertia
from .robot import Robot, load_robot
from .spring_damper import spring_damper_arrays

Factors = tuple[tuple[str, float], ...]
"""(name, factor) pairs, sorted by name."""

_SCALE_SPEC = re.compile(r"^\s*(stiffness|damping|mass)\s*(?::\s*([^=\s]+)\s*)?=\s*(\S+)\s*$")


@dataclass(frozen=True)
class ModelScale:
    """Factors by which the plant differs from the controller's robot.

    Attributes:
        stiffness: Factor on every passive joint's stiffness k.
        damping: Factor on every passive joint's damping c.
        joint_stiffness: Further factors on single joints' k, (joint, factor).
        joint_damping: Further factors on single joints' c, (joint, factor).
        link_mass: Factors on single links' mass and rotational inertia, (link, factor)
            (convention in the module docstring).
    """

    stiffness: float = 1.0
    damping: float = 1.0
    joint_stiffness: Factors = ()
    joint_damping: Factors = ()
    link_mass: Factors = ()

    def __post_init__(self) -> None:
        for name, value in (("stiffness", self.stiffness), ("damping", self.damping)):
            _check_factor(name, value, allow_zero=True)
        for label, pairs, zero in (
            ("stiffness", self.joint_stiffness, True),
            ("damping", self.joint_damping, True),
            ("mass", self.link_mass, False),
        ):
            names = [n for n, _ in pairs]
            if len(set(names)) != len(names):
                raise SettingsError(f"plant-scale {label}", names, "a name is given twice")
            for name, value in pairs:
                _check_factor(f"{label}:{name}", value, allow_zero=zero)
            object.__setattr__(self, _field(label), tuple(sorted(pairs)))

    @property
    def is_identity(self) -> bool:
        """True when every factor is 1 (the plant is the controller's robot)."""
        factors = [self.stiffness, self.damping]
        factors += [f for _, f in (*self.joint_stiffness, *self.joint_damping, *self.link_mass)]
        return all(f == 1.0 for f in factors)

    def describe(self) -> str:
        """The factors in the command-line form, e.g. ``stiffness=0.8 mass:tip=1.2``."""
        whole = (("stiffness", self.stiffness), ("damping", self.damping))
        parts = [f"{k}={v:g}" for k, v in whole if v != 1.0]
        for label, pairs in (
            ("stiffness", self.joint_stiffness),
            ("damping", self.joint_damping),
            ("mass", self.link_mass),
        ):
            parts += [f"{label}:{n}={f:g}" for n, f in pairs]
        return " ".join(parts) or "nominal"


def parse_scale(specs: Iterable[str]) -> ModelScale:
    """Read ``--plant-scale`` items: ``stiffness=0.8``, ``damping:A3=1.5``, ``mass:tip=1.2``.

    ``stiffness`` / ``damping`` without a joint scale every passive joint; ``mass`` needs
    a link name. Repeated whole-arm factors multiply.

    Raises:
        SettingsError: Malformed item, unknown quantity or a factor out of range.
    """
    values: dict[str, float] = {"stiffness": 1.0, "damping": 1.0}
    per_name: dict[str, dict[str, float]] = {"stiffness": {}, "damping": {}, "mass": {}}
    for spec in specs:
        match = _SCALE_SPEC.match(spec)
        if match is None:
            raise SettingsError(
                "plant-scale",
                spec,
                "write stiffness=F, damping=F, stiffness:JOINT=F, damping:JOINT=F or "
                "mass:LINK=F (F a factor, e.g. 0.8)",
            )
        quantity, name, raw = match.groups()
        try:
            factor = float(raw)
        except ValueError:
            raise SettingsError("plant-scale", spec, f"{raw!r} is not a number") from None
        label = quantity if name is None else f"{quantity}:{name}"
        _check_factor(label, factor, allow_zero=quantity != "mass")
        if name is None:
            if quantity == "mass":
                raise SettingsError("plant-scale", spec, "mass needs a link: mass:LINK=F")
            values[quantity] *= factor
        else:
            if name in per_name[quantity]:
                raise SettingsError("plant-scale", spec, f"{quantity}:{name} is given twice")
            per_name[quantity][name] = factor
    return ModelScale(
        stiffness=values["stiffness"],
        damping=values["damping"],
        joint_stiffness=tuple(per_name["stiffness"].items()),
        joint_damping=tuple(per_name["damping"].items()),
        link_mass=tuple(per_name["mass"].items()),
    )


def as_scale(scale: ModelScale | Mapping[str, float] | Iterable[str] | None) -> ModelScale:
    """A :class:`ModelScale` from itself, None (identity), a mapping
    (``{"stiffness": 0.8, "mass:tip": 1.2}``) or command-line items (``["damping=1.5"]``).

    Raises:
        SettingsError: Anything else, or a malformed item.
    """
    if scale is None:
        return ModelScale()
    if isinstance(scale, ModelScale):
        return scale
    if isinstance(scale, Mapping):
        return parse_scale(f"{name}={factor}" for name, factor in scale.items())
    if isinstance(scale, str):
        raise SettingsError("plant_scale", scale, "give a list of items, e.g. ['stiffness=0.8']")
    return parse_scale(scale)


def scaled_robot(robot: Robot, scale: ModelScale) -> Robot:
    """The robot with the factors of ``scale`` applied (``robot`` itself for identity).

    Raises:
        PassiveJointError: A per-joint factor names a joint that is not passive.
        ModelError: A link is unknown, fixed to the world or has no ``<inertial>``.
    """
    if scale.is_identity:
        return robot
    by_name = {pj.name: pj for pj in robot.passive_joints}
    for label, pairs in (("stiffness", scale.joint_stiffness), ("damping", scale.joint_damping)):
        for name, _ in pairs:
            if name not in by_name:
                raise PassiveJointError(
                    f"--plant-scale {label}:{name}: not a passive joint",
                    joint=name,
                    file=robot.source,
                    hint=f"passive joints: {', '.join(by_name) or 'none'}",
                )
    k_factor, c_factor = dict(scale.joint_stiffness), dict(scale.joint_damping)
    passive = tuple(
        replace(
            pj,
            stiffness=pj.stiffness * scale.stiffness * k_factor.get(pj.name, 1.0),
            damping=pj.damping * scale.damping * c_factor.get(pj.name, 1.0),
        )
        for pj in robot.passive_joints
    )
    model = robot.model.copy()
    stiffness, damping, _ = spring_damper_arrays(model, passive, robot.source)
    for link, factor in scale.link_mass:
        inertia = link_inertia(robot, link, f"--plant-scale mass:{link}")
        joint_id, delta = inertia.joint_id, inertia.in_joint_frame()
        scaled = model.inertias[joint_id].toDynamicParameters() + (factor - 1.0) * delta
        model.inertias[joint_id] = pin.Inertia.FromDynamicParameters(scaled)
    return replace(
        robot,
        model=model,
        passive_joints=passive,
        _stiffness=stiffness,
        _damping=damping,
    )


def load_plant_robot(source: str, controller_robot: Robot, **load_options: object) -> Robot:
    """Load another robot file as the plant and check it has the controller's joints.

    Args:
        source: Robot file (or name) of the plant.
        controller_robot: The controller's robot.
        load_options: Options of :func:`~predictive_control.model.robot.load_robot`
            (passive overrides, locked joints, gravity); the TCP frame is the controller
            robot's.

    Raises:
        ModelError: The plant's joints or actuation differ (both files and the joint named).
    """
    options = {"tcp_frame": controller_robot.tcp_frame, "load_visuals": False, **load_options}
    plant = load_robot(source, **options)  # type: ignore[arg-type]
    check_same_joints(controller_robot, plant)
    return plant


def check_same_joints(controller_robot: Robot, plant_robot: Robot) -> None:
    """Raise unless both robots have the same joints, passive joints and actuation.

    Raises:
        ModelError: Names both files and the first joint that differs.
    """
    a, b = controller_robot, plant_robot
    where = {"file": b.source}
    hint_tail = f"the controller's robot is {a.source}"
    names_a, names_b = a.joint_names, b.joint_names
    for k in range(max(len(names_a), len(names_b))):
        na = names_a[k] if k < len(names_a) else None
        nb = names_b[k] if k < len(names_b) else None
        if na != nb:
            raise ModelError(
                f"the plant robot's movable joint #{k + 1} is {nb!r}, the controller's {na!r}",
                element=f"joint '{nb or na}'",
                hint=f"the plant file needs the same movable joints in the same order; "
                f"{hint_tail} ({', '.join(names_a)})",
                **where,
            )
        ja, jb = a.model.joints[k + 1], b.model.joints[k + 1]
        if (ja.shortname(), ja.nq, ja.nv) != (jb.shortname(), jb.nq, jb.nv):
            raise ModelError(
                f"joint type {jb.shortname()} differs from the controller's {ja.shortname()}",
                element=f"joint '{na}'",
                hint=hint_tail,
                **where,
            )
    passive_a = {p.name for p in a.passive_joints}
    passive_b = {p.name for p in b.passive_joints}
    if passive_a != passive_b:
        joint = sorted(passive_a ^ passive_b)[0]
        state = "passive" if joint in passive_b else "motor-driven"
        raise ModelError(
            f"the joint is {state} in the plant robot but not in the controller's",
            element=f"joint '{joint}'",
            hint=f"mark the same joints <pc:passive>; {hint_tail}",
            **where,
        )
    if a.H.shape != b.H.shape or not np.array_equal(a.H, b.H):
        raise ModelError(
            "the plant robot's actuation matrix H differs from the controller's",
            hint=hint_tail,
            **where,
        )


def scale_from_mapping(values: Mapping[str, float]) -> ModelScale:
    """A :class:`ModelScale` from sweep parameters ``plant_stiffness``, ``plant_damping``
    and ``plant_mass`` (the latter scales the link ``tip``, the benchmark arms' payload)."""
    return ModelScale(
        stiffness=float(values.get("plant_stiffness", 1.0)),
        damping=float(values.get("plant_damping", 1.0)),
        link_mass=(("tip", float(values["plant_mass"])),) if "plant_mass" in values else (),
    )


def _check_factor(name: str, value: float, allow_zero: bool) -> None:
    ok = isinstance(value, (int, float)) and math.isfinite(value)
    ok = ok and (value >= 0 if allow_zero else value > 0)
    if not ok:
        bound = ">= 0" if allow_zero else "> 0"
        raise SettingsError(f"plant-scale {name}", value, f"a finite factor {bound}")


def _field(label: str) -> str:
    return {"stiffness": "joint_stiffness", "damping": "joint_damping", "mass": "link_mass"}[label]
