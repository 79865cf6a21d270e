"""How the toolkit treats every attribute of MJCF's ``<joint>`` and actuator elements.

The attribute lists are those of MuJoCo's XML reference (``XMLschema.rst`` of MuJoCo 4.2:
``body/joint``, ``actuator/motor``, ``actuator/general``, ``actuator/position``,
``actuator/velocity``). Each attribute is

* **read**: its value changes the toolkit's model as it changes MuJoCo's (the kinematics,
  the inertia, a spring, the distribution matrix H, a torque limit);
* **noted**: MuJoCo applies it, the toolkit does not model it, and the robot's notes (the
  :class:`~predictive_control.errors.ModelWarning`) name it and the joint or actuator;
* **refused**: the file cannot be modelled with it; loading stops with the reason;
* **inert**: it does not change the dynamics MuJoCo simulates (a tag, a user value, a
  setting that only a refused feature would use).

:data:`ATTRIBUTES` is also the reader's list of known attributes: an attribute that is not
in it (a newer MuJoCo's) is refused rather than passed over. ``tests/test_mjcf_attributes.py``
checks the table against MuJoCo's reference and every entry against the reader.
"""

from __future__ import annotations

from dataclasses import dataclass

READ, NOTED, REFUSED, INERT = "read", "noted", "refused", "inert"
KINDS = (READ, NOTED, REFUSED, INERT)


@dataclass(frozen=True)
class Treatment:
    """What the toolkit does with one attribute.

    Attributes:
        kind: :data:`READ`, :data:`NOTED`, :data:`REFUSED` or :data:`INERT`.
        how: What is read, or why it is noted, refused or inert (one phrase).
        default: MuJoCo's default value (noted and refused attributes act only when the
            value differs from it).
    """

    kind: str
    how: str
    default: str = ""

    def __post_init__(self) -> None:
        if self.kind not in KINDS:
            raise ValueError(f"kind {self.kind!r} is not one of {KINDS}")


def _t(kind: str, how: str, default: str = "") -> Treatment:
    return Treatment(kind, how, default)


_LIMITS = "joint limits, which the plants do not enforce"
JOINT: dict[str, Treatment] = {
    "name": _t(READ, "the joint's name"),
    "class": _t(READ, "its <default> class, resolved as MuJoCo does (with childclass)"),
    "type": _t(
        READ, "hinge / slide joints; a free joint is a floating base; ball joints carry no spring"
    ),
    "group": _t(INERT, "a tag for the viewer"),
    "pos": _t(READ, "kinematics (Pinocchio's MJCF parser)"),
    "axis": _t(READ, "kinematics (Pinocchio's MJCF parser)"),
    "springdamper": _t(REFUSED, "a spring from a time constant: give stiffness and damping", "0 0"),
    "limited": _t(NOTED, _LIMITS, "auto"),
    "range": _t(NOTED, _LIMITS, "0 0"),
    "actuatorfrclimited": _t(READ, "with actuatorfrcrange: a torque limit of the joint's motor"),
    "actuatorfrcrange": _t(READ, "a torque limit of the joint's motor (the tighter one counts)"),
    "actuatorgravcomp": _t(NOTED, "gravity compensation through the actuators", "false"),
    "solreflimit": _t(NOTED, "softness of the joint limits, which are not enforced", "0.02 1"),
    "solimplimit": _t(
        NOTED, "softness of the joint limits, which are not enforced", "0.9 0.95 0.001 0.5 2"
    ),
    "solreffriction": _t(NOTED, "softness of the dry friction, which is not modelled", "0.02 1"),
    "solimpfriction": _t(
        NOTED, "softness of the dry friction, which is not modelled", "0.9 0.95 0.001 0.5 2"
    ),
    "stiffness": _t(READ, "the passive joint's spring k (a polynomial spring is refused)"),
    "margin": _t(NOTED, "distance at which the joint limits act", "0"),
    "ref": _t(READ, "the joint value of the model's pose (Pinocchio reads it as MuJoCo)"),
    "springref": _t(READ, "the spring's rest position (degrees converted)"),
    "springyield": _t(REFUSED, "a plastic spring whose rest position moves", "0"),
    "armature": _t(READ, "rotor inertia added to the joint's diagonal of M"),
    "damping": _t(READ, "the passive joint's damper c (on motor-driven joints: noted)"),
    "frictionloss": _t(NOTED, "dry friction", "0"),
    "user": _t(INERT, "user data"),
}
"""``<joint>`` (and ``<default><joint>``)."""

_SERVO = "a servo adds a spring or damper through the actuator; use a <motor>"
ACTUATOR: dict[str, Treatment] = {
    "name": _t(READ, "names the motor in messages and the summary"),
    "class": _t(READ, "its <default> class, resolved as MuJoCo does"),
    "group": _t(INERT, "a tag for the viewer"),
    "nsample": _t(INERT, "a history buffer of the controls, used only by delay"),
    "interp": _t(INERT, "how delay reads the history buffer"),
    "delay": _t(NOTED, "a delay of the control: the plants apply the torque at once", "0"),
    "ctrllimited": _t(READ, "with ctrlrange: the motor's torque limit gear x gain x ctrlrange"),
    "ctrlrange": _t(READ, "the motor's torque limit gear x gain x ctrlrange"),
    "forcelimited": _t(READ, "with forcerange: the motor's torque limit gear x forcerange"),
    "forcerange": _t(READ, "the motor's torque limit gear x forcerange"),
    "lengthrange": _t(INERT, "transmission lengths, used by muscles only"),
    "gear": _t(READ, "the joint's entry of H (its first element; hinge and slide joints)"),
    "damping": _t(NOTED, "damping of the motor-driven joint through the actuator", "0 0 0"),
    "armature": _t(READ, "rotor inertia x gear^2 added to the joint's armature"),
    "cranklength": _t(REFUSED, "a slider-crank transmission's rod", "0"),
    "joint": _t(READ, "the driven joint (a hinge or slide joint)"),
    "jointinparent": _t(READ, "the driven joint (as joint for hinge and slide joints)"),
    "tendon": _t(REFUSED, "a tendon transmission (one actuator on several joints)"),
    "cranksite": _t(REFUSED, "a slider-crank transmission"),
    "slidersite": _t(REFUSED, "a slider-crank transmission"),
    "site": _t(REFUSED, "a site transmission"),
    "refsite": _t(REFUSED, "a site transmission"),
    "user": _t(INERT, "user data"),
}
"""The attributes every actuator shortcut shares (``<motor>`` has only these)."""

GENERAL: dict[str, Treatment] = {
    **ACTUATOR,
    "body": _t(REFUSED, "a body (adhesion) transmission"),
    "actlimited": _t(
        REFUSED, "an activation state, which the toolkit's motors do not have", "auto"
    ),
    "actrange": _t(REFUSED, "an activation state, which the toolkit's motors do not have", "0 0"),
    "actdim": _t(REFUSED, "an activation state, which the toolkit's motors do not have", "-1"),
    "input": _t(INERT, "declares what the control is; no effect on the simulation"),
    "velrange": _t(INERT, "an input range of pid actuators only"),
    "ffrange": _t(INERT, "an input range of pid actuators only"),
    "inheritrange": _t(INERT, "acts only on servos (refused)"),
    "dyntype": _t(REFUSED, "activation dynamics (only dyntype none is modelled)", "none"),
    "gaintype": _t(REFUSED, "a gain that varies (only gaintype fixed is modelled)", "fixed"),
    "biastype": _t(
        REFUSED, "a bias, e.g. a servo's spring or damper (only biastype none is modelled)", "none"
    ),
    "dynprm": _t(INERT, "used only by activation dynamics (refused)"),
    "gainprm": _t(READ, "its first element, the fixed gain, scales the input into H"),
    "biasprm": _t(INERT, "used only with a bias (refused)"),
    "actearly": _t(INERT, "used only with an activation state (refused)"),
}
"""``<general>``."""

SERVO_TAGS = ("position", "velocity")
POSITION: dict[str, Treatment] = {
    name: _t(REFUSED, f"<position>: {_SERVO}")
    for name in (*ACTUATOR, "kp", "kv", "dampratio", "timeconst", "inheritrange")
}
"""``<position>``: a servo, refused as a whole."""
VELOCITY: dict[str, Treatment] = {
    name: _t(REFUSED, f"<velocity>: {_SERVO}") for name in (*ACTUATOR, "kv")
}
"""``<velocity>``: a servo, refused as a whole."""

ATTRIBUTES: dict[str, dict[str, Treatment]] = {
    "joint": JOINT,
    "motor": ACTUATOR,
    "general": GENERAL,
    "position": POSITION,
    "velocity": VELOCITY,
}
"""Element tag -> attribute -> :class:`Treatment`."""

REFUSED_ACTUATORS: dict[str, str] = {
    "position": _SERVO,
    "velocity": _SERVO,
    "intvelocity": "an integrating velocity servo adds a spring through the actuator",
    "damper": "a damper actuator adds damping through the actuator",
    "cylinder": "a pneumatic cylinder has activation dynamics",
    "muscle": "a muscle has activation dynamics and a length-dependent force",
    "adhesion": "an adhesion actuator pulls at contacts",
    "pid": "a PID servo adds a spring and damper through the actuator",
    "dcmotor": "a DC motor has electrical dynamics and back-EMF damping",
    "orientation": "an orientation servo acts on a ball joint or site",
    "plugin": "a plugin actuator's force is unknown to the toolkit",
}
"""Actuator elements the toolkit refuses, with the reason."""
ACTUATOR_TAGS = ("motor", "general", *REFUSED_ACTUATORS)
"""Every MJCF actuator element."""


def unknown_attributes(tag: str, attributes: dict[str, str]) -> list[str]:
    """The attributes of a ``<joint>`` / ``<motor>`` / ``<general>`` the table does not
    know (internal keys, which start with ``__``, aside)."""
    known = ATTRIBUTES[tag]
    return sorted(a for a in attributes if a not in known and not a.startswith("__"))


def differs(raw: str | None, default: str) -> bool:
    """Whether an attribute's value differs from MuJoCo's default (numbers compared as
    numbers, missing trailing entries taken as the default's, or 0)."""
    if raw is None:
        return False
    try:
        given = [float(x) for x in raw.split()]
        base = [float(x) for x in default.split()]
    except ValueError:
        return raw.strip() != default
    base += [0.0] * max(0, len(given) - len(base))
    given += base[len(given) :]
    return given != base


__all__ = ["ATTRIBUTES", "Treatment", "differs", "unknown_attributes"]
