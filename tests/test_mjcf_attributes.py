"""Every attribute of MJCF's <joint>, <motor>, <general>, <position> and <velocity> is read,
noted, refused or inert, as predictive_control/model/mjcf_attributes.py says: each one is set
to a value other than MuJoCo's default in a small arm and the toolkit's reading is checked
against MuJoCo's compiler of the same file."""

from __future__ import annotations

import re
import warnings
from pathlib import Path

import numpy as np
import pytest

from predictive_control.control.torque_limits import TorqueLimits
from predictive_control.errors import ModelError, ModelWarning
from predictive_control.model.dynamics import PartitionedDynamics
from predictive_control.model.mjcf_attributes import (
    ATTRIBUTES,
    INERT,
    NOTED,
    READ,
    REFUSED,
)
from predictive_control.model.robot import load_robot

mujoco = pytest.importorskip("mujoco", reason="the [mujoco] extra is not installed")

SCHEMA = Path(mujoco.__file__).parent / "doc" / "XMLschema.rst"
SCHEMA_ELEMENTS = {
    "joint": "body-joint",
    "motor": "actuator-motor",
    "general": "actuator-general",
    "position": "actuator-position",
    "velocity": "actuator-velocity",
}
AGREEMENT_TOL = 1e-9
"""Toolkit (Pinocchio) and MuJoCo accelerations of one file under the same saturating
command [rad/s^2]: two engines' rounding on a mass matrix of condition ~1e2."""
INERT_TOL = 1e-12
"""MuJoCo's own response with and without an inert attribute (the same arithmetic)."""
COMMAND = np.array([50.0, -50.0])
"""Actuator inputs far beyond the ranges, so that every limit clamps."""

BASE = """<mujoco model="attribute_arm">
  <compiler angle="radian" autolimits="true"/>
  <default>
    <joint type="hinge" axis="0 1 0"/>
    <default class="heavy"><joint armature="0.2"/><motor gear="4"/><general gear="4"/></default>
  </default>
  <worldbody>
    <body name="l1">
      <joint name="J1"/>
      <inertial pos="0.2 0 0" mass="2" diaginertia="0.01 0.03 0.03"/>
      <site name="s1" pos="0.1 0 0"/>
      <body name="l2" pos="0.4 0 0">
        <joint name="J2"/>
        <inertial pos="0.2 0 0" mass="1.5" diaginertia="0.01 0.02 0.02"/>
        <site name="s2" pos="0.1 0 0"/>
        <body name="l3" pos="0.4 0 0">
          <joint name="J3" stiffness="20" damping="0.5" springref="0.1"/>
          <inertial pos="0.15 0 0" mass="1" diaginertia="0.005 0.01 0.01"/>
          <body name="l4" pos="0.3 0 0">
            <joint name="J4"/>
            <inertial pos="0.1 0 0" mass="0.5" diaginertia="0.002 0.004 0.004"/>
            <site name="tcp" pos="0.2 0 0"/>
          </body>
        </body>
      </body>
    </body>
  </worldbody>
  <tendon><fixed name="t1"><joint joint="J1" coef="1"/></fixed></tendon>
  <actuator>
    <motor name="m1" joint="J1" gear="10" ctrlrange="-3 3"/>
    <ACTUATOR name="m2" joint="J2" gear="10" ctrlrange="-3 3" EXTRA/>
  </actuator>
</mujoco>
"""
"""The arm: J1, J2 motor-driven (gear 10, |u| <= 3), J3 a spring, J4 a free joint.
``ACTUATOR`` and ``EXTRA`` are the second actuator's tag and the attributes under test."""

# (element, attribute) -> (value, companion attributes on the same element, target)
# target: the joint that carries a joint attribute (J3, the spring, unless noted).
JOINT_CASES = {
    "name": ("J3b", {}, "J3"),
    "class": ("heavy", {}, "J3"),
    "type": ("slide", {}, "J3"),
    "group": ("2", {}, "J3"),
    "pos": ("0.05 0 0.02", {}, "J3"),
    "axis": ("0 0.6 0.8", {}, "J3"),
    "springdamper": ("0.1 1", {}, "J4"),
    "limited": ("true", {"range": "-1 1"}, "J3"),
    "range": ("-1 1", {}, "J3"),
    "actuatorfrclimited": ("true", {"actuatorfrcrange": "-5 5"}, "J2"),
    "actuatorfrcrange": ("-5 5", {}, "J2"),
    "actuatorgravcomp": ("true", {}, "J2"),
    "solreflimit": ("0.05 1", {}, "J3"),
    "solimplimit": ("0.8 0.9 0.01 0.5 2", {}, "J3"),
    "solreffriction": ("0.05 1", {}, "J3"),
    "solimpfriction": ("0.8 0.9 0.01 0.5 2", {}, "J3"),
    "stiffness": ("35", {}, "J3"),
    "margin": ("0.01", {}, "J3"),
    "ref": ("0.4", {}, "J1"),
    "springref": ("-0.3", {}, "J3"),
    "springyield": ("0.5", {}, "J3"),
    "armature": ("0.07", {}, "J2"),
    "damping": ("1.5", {}, "J3"),
    "frictionloss": ("0.2", {}, "J3"),
    "user": ("1.5", {}, "J3"),
}
ACTUATOR_CASES = {
    "name": ("m2b", {}),
    "class": ("heavy", {"gear": None}),
    "group": ("2", {}),
    "nsample": ("3", {}),
    "interp": ("linear", {"nsample": "3"}),
    "delay": ("0.002", {"nsample": "3"}),
    "ctrllimited": ("false", {}),
    "ctrlrange": ("-2 2", {}),
    "forcelimited": ("true", {"forcerange": "-1 1"}),
    "forcerange": ("-1 1", {}),
    "lengthrange": ("0 1", {}),
    "gear": ("5", {}),
    "damping": ("0.1", {}),
    "armature": ("0.001", {}),
    "cranklength": ("0.1", {}),
    "joint": ("J4", {}),
    "jointinparent": ("J2", {"joint": None}),
    "tendon": ("t1", {"joint": None}),
    "cranksite": ("s1", {"joint": None, "slidersite": "s2", "cranklength": "0.1"}),
    "slidersite": ("s2", {"joint": None, "cranksite": "s1", "cranklength": "0.1"}),
    "site": ("s2", {"joint": None}),
    "refsite": ("s1", {"joint": None, "site": "s2"}),
    "user": ("1.5", {}),
}
GENERAL_CASES = {
    **ACTUATOR_CASES,
    "body": ("l2", {"joint": None}),
    "actlimited": ("true", {"actrange": "-1 1", "dyntype": "integrator"}),
    "actrange": ("-1 1", {"dyntype": "integrator"}),
    "actdim": ("1", {"dyntype": "integrator"}),
    "input": ("pos", {}),
    "velrange": ("-1 1", {}),
    "ffrange": ("-1 1", {}),
    "inheritrange": ("1", {}),
    "dyntype": ("integrator", {}),
    "gaintype": ("affine", {}),
    "biastype": ("affine", {}),
    "dynprm": ("0.5", {}),
    "gainprm": ("2", {}),
    "biasprm": ("1 -2 -0.5", {}),
    "actearly": ("true", {}),
}
POSITION_CASES = {
    **ACTUATOR_CASES,
    "kp": ("50", {}),
    "kv": ("2", {}),
    "dampratio": ("1", {}),
    "timeconst": ("0.01", {}),
    "inheritrange": ("1", {}),
}
VELOCITY_CASES = {**ACTUATOR_CASES, "kv": ("2", {})}
CASES = {
    "motor": ACTUATOR_CASES,
    "general": GENERAL_CASES,
    "position": POSITION_CASES,
    "velocity": VELOCITY_CASES,
}


def schema_attributes() -> dict[str, set[str]]:
    """Element -> attribute names, from the installed MuJoCo's XMLschema.rst."""
    text = SCHEMA.read_text(encoding="utf-8")
    found: dict[str, set[str]] = {}
    current = None
    for line in text.splitlines():
        head = re.search(r"dropdown:: :ref:`\w+<([\w-]+)>`", line)
        if head:
            current = head.group(1)
            found[current] = set()
            continue
        item = re.search(r":ref:`(\w+)<([\w-]+)>`", line)
        if item and current and item.group(2) == f"{current}-{item.group(1)}":
            found[current].add(item.group(1))
    return {tag: found[anchor] for tag, anchor in SCHEMA_ELEMENTS.items()}


def test_the_table_lists_exactly_the_attributes_of_mujocos_reference():
    """ATTRIBUTES has one entry per attribute of <joint>, <motor>, <general>, <position>
    and <velocity> in the installed MuJoCo's XML schema, no more, no fewer."""
    if not SCHEMA.exists():
        pytest.skip("this MuJoCo wheel ships no doc/XMLschema.rst")
    schema = schema_attributes()
    for tag, attributes in schema.items():
        assert attributes, f"no attributes of <{tag}> found in {SCHEMA.name}"
        assert set(ATTRIBUTES[tag]) == attributes, tag


def test_every_attribute_has_a_case():
    """The cases below set every attribute of the table (so none goes untested)."""
    assert set(JOINT_CASES) == set(ATTRIBUTES["joint"])
    for tag, cases in CASES.items():
        assert set(cases) == set(ATTRIBUTES[tag]), tag


# -- building the files ----------------------------------------------------------------------
def _attributes(values: dict[str, str | None]) -> str:
    return " ".join(f'{k}="{v}"' for k, v in values.items() if v is not None)


def joint_file(attribute: str) -> str:
    value, companions, target = JOINT_CASES[attribute]
    text = BASE.replace("ACTUATOR", "motor").replace("EXTRA", "")
    element = re.search(rf'<joint name="{target}"[^>]*/>', text).group(0)
    given = dict(re.findall(r'(\w+)="([^"]*)"', element))
    given.update({attribute: value, **companions})
    return text.replace(element, f"<joint {_attributes(given)}/>")


def actuator_file(tag: str, attribute: str | None) -> str:
    given: dict[str, str | None] = {"name": "m2", "joint": "J2", "gear": "10", "ctrlrange": "-3 3"}
    if attribute is not None:
        value, companions = CASES[tag][attribute]
        given.update({attribute: value, **companions})
    line = f"<{tag} {_attributes(given)}/>"
    return BASE.replace('<ACTUATOR name="m2" joint="J2" gear="10" ctrlrange="-3 3" EXTRA/>', line)


def _write(tmp_path: Path, text: str, name: str) -> Path:
    path = tmp_path / f"{name}.xml"
    path.write_text(text, encoding="utf-8")
    return path


def _load(path: Path):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", ModelWarning)
        return load_robot(path, load_visuals=False)


# -- what the toolkit makes of a file, and what MuJoCo does -----------------------------------
STATE_SEED = 27


def _state(robot):
    rng = np.random.default_rng(STATE_SEED)
    return rng.uniform(-0.8, 0.8, robot.nq), rng.uniform(-1.0, 1.0, robot.nv)


def toolkit_response(robot) -> dict[str, object]:
    """The robot as the toolkit reads it: names, H, limits, springs, M and the
    acceleration under COMMAND (clipped by the limits) at a fixed state."""
    dynamics = PartitionedDynamics(robot)
    limits = TorqueLimits.of(robot)
    q, v = _state(robot)
    u = COMMAND[: robot.n_actuators]

    def unfiled(text: str) -> str:  # (the files of two cases differ by name only)
        return text.replace(robot.source, "FILE")

    return {
        "joints": robot.joint_names,
        "H": robot.H.copy(),
        "limits": [(m.joint, m.joint_torque, unfiled(m.source)) for m in robot.motor_limits],
        "passive": [
            (p.name, p.stiffness, p.damping, p.rest_position, unfiled(p.source))
            for p in robot.passive_joints
        ],
        "M": dynamics.mass_matrix(q),
        "qacc": dynamics.forward_dynamics(q, v, limits.clip(u)),
        "notes": tuple(unfiled(n) for n in robot.notes),
    }


def mujoco_response(path: Path, robot) -> np.ndarray:
    """MuJoCo's acceleration at the same state under the same command (its own actuators,
    constraints off: the plants do not simulate joint limits or contacts), in the robot's
    joint order."""
    m = mujoco.MjModel.from_xml_path(str(path))
    m.opt.disableflags |= int(mujoco.mjtDisableBit.mjDSBL_CONSTRAINT)
    d = mujoco.MjData(m)
    q, v = _state(robot)
    for i, name in enumerate(robot.joint_names):
        j = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_JOINT, name)
        d.qpos[m.jnt_qposadr[j]], d.qvel[m.jnt_dofadr[j]] = q[i], v[i]
    limits = TorqueLimits.of(robot)
    for col, joint in enumerate(limits.joints):
        j = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_JOINT, joint)
        actuator = int(np.flatnonzero(m.actuator_trnid[:, 0] == j)[0])
        d.ctrl[actuator] = COMMAND[col]
    mujoco.mj_forward(m, d)
    order = [
        m.jnt_dofadr[mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_JOINT, n)] for n in robot.joint_names
    ]
    return d.qacc[order].copy()


def mujoco_raw(path: Path) -> tuple[np.ndarray, np.ndarray]:
    """MuJoCo's mass matrix and acceleration at the fixed state and command, in its own
    order (for files that differ only by an attribute that does not rename anything)."""
    m = mujoco.MjModel.from_xml_path(str(path))
    m.opt.disableflags |= int(mujoco.mjtDisableBit.mjDSBL_CONSTRAINT)
    d = mujoco.MjData(m)
    rng = np.random.default_rng(STATE_SEED)
    d.qpos[:], d.qvel[:] = rng.uniform(-0.8, 0.8, m.nq), rng.uniform(-1.0, 1.0, m.nv)
    d.ctrl[:] = COMMAND[: m.nu]
    mujoco.mj_forward(m, d)
    M = np.zeros((m.nv, m.nv))
    mujoco.mj_fullM(m, d, M)
    return M, d.qacc.copy()


def _same(a: dict, b: dict, keys) -> bool:
    for key in keys:
        x, y = a[key], b[key]
        if isinstance(x, np.ndarray):
            if x.shape != y.shape or not np.allclose(x, y, rtol=0, atol=INERT_TOL):
                return False
        elif x != y:
            return False
    return True


MODEL_KEYS = ("joints", "H", "limits", "passive", "M", "qacc")


def _check(path: Path, base_path: Path, kind: str, attribute: str, element: str) -> None:
    if kind == REFUSED:
        with pytest.raises(ModelError) as info:
            _load(path)
        message = str(info.value)
        assert attribute in message and str(path) in message, message
        return
    robot, base = _load(path), _load(base_path)
    got, before = toolkit_response(robot), toolkit_response(base)
    if kind == READ:
        np.testing.assert_allclose(
            got["qacc"], mujoco_response(path, robot), rtol=0, atol=AGREEMENT_TOL
        )
        if attribute != "jointinparent":  # (read as joint=: the same robot by design)
            assert not _same(got, before, MODEL_KEYS), f"{attribute} changed nothing"
    elif kind == NOTED:
        notes = " ".join(robot.notes)
        assert attribute in notes and element in notes, notes
        assert _same(got, before, MODEL_KEYS)
    else:
        assert kind == INERT
        assert _same(got, before, (*MODEL_KEYS, "notes"))
        for ours, theirs in zip(mujoco_raw(path), mujoco_raw(base_path)):
            np.testing.assert_allclose(ours, theirs, rtol=0, atol=INERT_TOL)


@pytest.mark.parametrize("attribute", sorted(JOINT_CASES))
def test_joint_attribute_is_treated_as_the_table_says(attribute, tmp_path):
    """<joint ATTRIBUTE=...> with a non-default value is read (the toolkit's dynamics change
    and equal MuJoCo's), noted (named with the joint in the notes), refused (an error naming
    it and the file) or inert (neither the toolkit's nor MuJoCo's dynamics change)."""
    kind = ATTRIBUTES["joint"][attribute].kind
    base = _write(tmp_path, joint_file("group").replace(' group="2"', ""), "base")
    path = _write(tmp_path, joint_file(attribute), attribute)
    _check(path, base, kind, attribute, JOINT_CASES[attribute][2])


ACTUATOR_PARAMS = [(tag, a) for tag, cases in CASES.items() for a in sorted(cases)]


@pytest.mark.parametrize(("tag", "attribute"), ACTUATOR_PARAMS)
def test_actuator_attribute_is_treated_as_the_table_says(tag, attribute, tmp_path):
    """<motor|general|position|velocity ATTRIBUTE=...> with a non-default value is read,
    noted, refused or inert as the table says (as for joints; the servos refused whole)."""
    kind = ATTRIBUTES[tag][attribute].kind
    base = _write(
        tmp_path, actuator_file("motor" if tag in ("position", "velocity") else tag, None), "base"
    )
    path = _write(tmp_path, actuator_file(tag, attribute), attribute)
    _check(path, base, kind, attribute, "m2")
