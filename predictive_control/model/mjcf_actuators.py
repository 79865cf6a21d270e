"""MJCF actuators read as MuJoCo means them: which joint, its entry of H, the torque limit
and the rotor inertia.

A ``<motor>``, or a ``<general>`` with no activation dynamics, a fixed gain and no bias,
on one hinge or slide joint, makes the joint torque ``gear * gain * u`` from its input u
(MuJoCo's ``ctrl``): ``gear * gain`` is the joint's entry of H. MuJoCo clamps u to
``ctrlrange`` when the control is limited (``ctrllimited="true"``, or ``"auto"`` with a
range), the force ``gain * u`` to ``forcerange`` when force-limited, and the joint's total
actuator force to the joint's ``actuatorfrcrange``; the tightest of them is the joint's
:class:`~predictive_control.model.motor_limits.MotorLimit`. The toolkit's box is
symmetric: an asymmetric range counts as its narrower side (noted); a range that excludes
one sign of the torque is refused. The actuator's ``armature`` (rotor inertia) reaches the
joint multiplied by gear squared, as in MuJoCo.

Everything else an actuator can be is refused with the reason (servos, activation
dynamics, tendon / site / slider-crank / body transmissions) or noted
(:mod:`.mjcf_attributes`).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from xml.etree.ElementTree import Element

from ..errors import UnsupportedModelError, URDFError
from .mjcf_attributes import (
    ATTRIBUTES,
    NOTED,
    REFUSED,
    REFUSED_ACTUATORS,
    differs,
    unknown_attributes,
)
from .mjcf_classes import SERVO_KEY, Classes, Compiler, actuator_attributes, is_limited, numbers
from .motor_limits import MotorLimit

TRANSMISSIONS = ("tendon", "site", "refsite", "cranksite", "slidersite", "cranklength", "body")
"""Transmission attributes other than a joint (all refused)."""
MOVING_JOINTS = ("hinge", "slide")


@dataclass(frozen=True)
class MJCFMotor:
    """One actuator on one joint, as the toolkit models it.

    Attributes:
        label: e.g. ``<motor name='knee'>``, for messages.
        joint: The driven joint.
        h_entry: Joint torque per unit input, gear x gain: the joint's entry of H.
        limit: The joint-torque limit, or None (unlimited).
        armature: Rotor inertia reflected to the joint, armature x gear^2 [kg m^2 or kg].
    """

    label: str
    joint: str
    h_entry: float
    limit: MotorLimit | None
    armature: float


@dataclass
class MJCFActuation:
    """The actuators of a file by driven joint, and what they do that is not modelled."""

    motors: dict[str, MJCFMotor] = field(default_factory=dict)
    notes: list[str] = field(default_factory=list)


def read_actuators(
    root: Element,
    classes: Classes,
    joints: dict[str, tuple[str, dict[str, str]]],
    compiler: Compiler,
    clamp_ctrl: bool,
    file: str,
) -> MJCFActuation:
    """Every actuator of a parsed MJCF file (see the module docstring).

    Args:
        root: The ``<mujoco>`` element.
        classes: Its default classes (:func:`~.mjcf_classes.default_classes`).
        joints: Its joints (:func:`~.mjcf_classes.joints`).
        compiler: Its compiler settings.
        clamp_ctrl: Whether MuJoCo clamps controls (``<flag clampctrl>`` not disabled).
        file: The file, for messages.

    Raises:
        UnsupportedModelError: A servo or other refused actuator, a refused attribute or
            transmission, an actuator on a ball or free joint, a range that excludes one
            sign of the torque.
        URDFError: A bad value, an unknown joint or class, two actuators on one joint.
    """
    out = MJCFActuation()
    noted: dict[str, list[str]] = {}
    for section in root.findall("actuator"):
        for element in section:
            if not isinstance(element.tag, str):
                continue  # a comment
            attrs = actuator_attributes(element, classes, file)
            label = f"<{element.tag} name='{attrs.get('name', '')}'>"
            if element.tag in REFUSED_ACTUATORS:
                written = " ".join(f'{k}="{v}"' for k, v in element.attrib.items())
                raise UnsupportedModelError(
                    f"<{element.tag} {written}> is not supported: {REFUSED_ACTUATORS[element.tag]}",
                    file=file,
                    hint="replace it by a <motor> on the joint (the toolkit computes the "
                    "joint torque itself)",
                )
            if element.tag not in ATTRIBUTES:
                raise UnsupportedModelError(
                    f"<{element.tag}> in <actuator> is not an actuator the toolkit knows",
                    file=file,
                )
            motor = _motor(element.tag, attrs, label, joints, compiler, clamp_ctrl, file, noted)
            if motor.joint in out.motors:
                raise URDFError(
                    f"two actuators drive joint '{motor.joint}'",
                    file=file,
                    hint="keep one actuator per joint",
                )
            out.motors[motor.joint] = motor
    out.notes = [f"{what} on {', '.join(names)}" for what, names in noted.items()]
    return out


def _motor(tag, attrs, label, joints, compiler, clamp_ctrl, file, noted) -> MJCFMotor:
    table = ATTRIBUTES[tag]
    if SERVO_KEY in attrs:
        raise UnsupportedModelError(
            f"{label} inherits a <{attrs[SERVO_KEY]}> servo from its class "
            f"'{attrs.get('__class__')}': {REFUSED_ACTUATORS[attrs[SERVO_KEY]]}",
            file=file,
        )
    unknown = unknown_attributes(tag, attrs)
    if unknown:
        raise UnsupportedModelError(
            f"{label} has attribute(s) {', '.join(unknown)}, which the toolkit does not know",
            file=file,
            hint="see predictive_control/model/mjcf_attributes.py for what is read",
        )
    for name, treatment in table.items():
        if treatment.kind != REFUSED or not differs(attrs.get(name), treatment.default):
            continue
        if name.endswith("limited") and attrs[name] == "false":
            continue
        raise UnsupportedModelError(
            f"{label}: {name}={attrs[name]!r} is not supported ({treatment.how})",
            file=file,
            hint="the toolkit's motors act on one hinge or slide joint: give joint='...'"
            if name in TRANSMISSIONS
            else "use a <motor>, or a <general> with a fixed gain and no dynamics or bias",
        )
    joint = attrs.get("joint", attrs.get("jointinparent"))
    if joint is None or ("joint" in attrs and "jointinparent" in attrs):
        raise UnsupportedModelError(
            f"{label} needs exactly one joint (joint= or jointinparent=)", file=file
        )
    if joint not in joints:
        names = [name for name, (_body, attrs) in joints.items() if attrs["type"] != "free"]
        listed = ", ".join(names[:12]) + (", ..." if len(names) > 12 else "")
        raise URDFError(
            f"{label} names no joint '{joint}'",
            file=file,
            hint=f"name one of the file's joints: {listed}",
        )
    kind = joints[joint][1]["type"]
    if kind not in MOVING_JOINTS:
        raise UnsupportedModelError(
            f"{label} drives the {kind} joint '{joint}'",
            file=file,
            hint="the toolkit's motors act on hinge and slide joints",
        )
    gear = numbers(attrs, "gear", "1", label, file)[0]
    gain = numbers(attrs, "gainprm", "1", label, file)[0] if tag == "general" else 1.0
    if gear == 0 or gain == 0:
        raise URDFError(
            f"{label} has gear x gain = 0: it applies no torque",
            file=file,
            hint="give a nonzero gear (and gainprm)",
        )
    for name, treatment in table.items():
        if treatment.kind == NOTED and differs(attrs.get(name), treatment.default):
            noted.setdefault(f"actuator {name} ({treatment.how})", []).append(label)
    limit = _limit(
        attrs, joints[joint][1], joint, gear, gain, label, compiler, clamp_ctrl, file, noted
    )
    armature = numbers(attrs, "armature", "0", label, file)[0]
    if armature < 0:
        raise URDFError(f"{label} has a negative armature {armature:g}", file=file)
    return MJCFMotor(label, joint, gear * gain, limit, armature * gear**2)


def _limit(attrs, joint_attrs, joint, gear, gain, label, compiler, clamp_ctrl, file, noted):
    """The tightest joint-torque bound of the control, force and joint ranges, or None."""
    bounds: list[tuple[float, str]] = []
    ctrl_limited, ctrl = is_limited(attrs, "ctrllimited", "ctrlrange", compiler, label, file)
    if ctrl_limited and clamp_ctrl:
        scale = gear * gain
        what = f"gear {gear:g}" + (f" x gain {gain:g}" if gain != 1 else "") + " x ctrlrange"
        bounds.append(_symmetric([scale * x for x in ctrl], ctrl, what, label, file, noted))
    force_limited, force = is_limited(attrs, "forcelimited", "forcerange", compiler, label, file)
    if force_limited:
        torque = [gear * x for x in force]
        bounds.append(_symmetric(torque, force, f"gear {gear:g} x forcerange", label, file, noted))
    owner = f"joint '{joint}'"
    frc_limited, frc = is_limited(
        joint_attrs, "actuatorfrclimited", "actuatorfrcrange", compiler, owner, file
    )
    if frc_limited:
        bounds.append(_symmetric(frc, frc, "actuatorfrcrange", owner, file, noted))
    if not bounds:
        return None
    value, what = min(bounds)
    unit = "N" if joint_attrs.get("type") == "slide" else "N m"
    return MotorLimit(joint, value, f"{what} in {file}", unit)


def _symmetric(torque, written, what, owner, file, noted) -> tuple[float, str]:
    """The symmetric bound |tau| <= b inside a joint-torque interval [N m] and its source.

    Args:
        torque: The interval at the joint, two numbers.
        written: The range as the file writes it.
        what: How the range scales to the joint (e.g. ``gear 16 x ctrlrange``).
        owner: The element it belongs to, for messages.
    """
    low, high = sorted(torque)
    key = what.split(" x ")[-1]
    if not (low < 0 < high):
        raise UnsupportedModelError(
            f'{key}="{written[0]:g} {written[1]:g}" allows a torque of one sign only',
            file=file,
            element=owner,
            hint="the toolkit's torque limits are symmetric: give a range around 0",
        )
    if written[1] == -written[0]:
        shown = f"{written[1]:g}"
    else:
        shown = f"[{written[0]:g}, {written[1]:g}]"
        noted.setdefault("asymmetric ranges (taken as their narrower side)", []).append(
            f"{key} of {owner}"
        )
    return min(-low, high), f"{what} {shown} of {owner}"


__all__ = ["MJCFActuation", "MJCFMotor", "read_actuators"]
