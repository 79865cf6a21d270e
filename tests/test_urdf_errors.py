"""Bad robot descriptions: each raises the toolkit's own error, saying where and how to fix.

The bad URDFs are made from ``robots/planar_3dof.urdf`` (joints A1, A2 actuated, A3 passive
with k = 10 N m/rad, c = 2 N m s/rad) by string edits and written into ``tmp_path``.
"""

from __future__ import annotations

import re
from pathlib import Path

import numpy as np
import pytest

from predictive_control.errors import (
    ActuationError,
    FrameNotFoundError,
    ModelError,
    ModelWarning,
    PassiveJointError,
    UnsupportedModelError,
    URDFError,
)
from predictive_control.model import robot as robot_module
from predictive_control.model.passive_joints import (
    PassiveJoint,
    parse_passive_spec,
    parse_urdf_xml,
    read_passive_joints,
)
from predictive_control.model.robot import load_robot

PLANAR_3DOF = Path(__file__).resolve().parent.parent / "robots" / "planar_3dof.urdf"
BASE = PLANAR_3DOF.read_text(encoding="utf-8")
A3_PASSIVE = '<pc:passive stiffness="10" rest_position="0.0"/>'
A3_DYNAMICS = '<dynamics damping="2" friction="0.0"/>'
MOVABLE = "A1, A2, A3"


def _edit(text: str, old: str, new: str) -> str:
    """Replace the one occurrence of ``old`` (fails loudly if the template changed)."""
    assert text.count(old) == 1, f"template edit target not unique: {old!r}"
    return text.replace(old, new)


def _joint_block(text: str, joint: str) -> str:
    match = re.search(rf'<joint name="{joint}".*?</joint>', text, re.S)
    assert match is not None, f"joint {joint} not in template"
    return match.group(0)


def _add_to_joint(text: str, joint: str, xml: str) -> str:
    """Insert ``xml`` as the last child of joint ``joint``."""
    block = _joint_block(text, joint)
    return _edit(text, block, block.replace("</joint>", f"  {xml}\n  </joint>"))


def _set_joint_type(text: str, joint: str, joint_type: str) -> str:
    block = _joint_block(text, joint)
    return _edit(text, block, re.sub(r'type="\w+"', f'type="{joint_type}"', block, count=1))


def _write(tmp_path: Path, text: str, name: str = "robot.urdf") -> Path:
    file = tmp_path / name
    file.write_text(text, encoding="utf-8")
    return file


def _load_error(tmp_path: Path, text: str, error: type[Exception], **kwargs) -> Exception:
    file = _write(tmp_path, text)
    with pytest.raises(error) as info:
        load_robot(file, **kwargs)
    assert str(file) in str(info.value), "the message must name the file"
    return info.value


# --- the file --------------------------------------------------------------------------


def test_missing_file_is_urdf_error(tmp_path):
    """A URDF path that does not exist raises URDFError naming it and saying 'not found'."""
    file = tmp_path / "absent.urdf"
    with pytest.raises(URDFError, match="file not found") as info:
        load_robot(file)
    assert str(file) in str(info.value)


def test_not_xml_is_urdf_error(tmp_path):
    """Text that is not XML raises URDFError saying it is not well-formed."""
    err = _load_error(tmp_path, "robot: planar\njoints: [A1, A2]\n<robot", URDFError)
    assert "not well-formed XML" in str(err)


def test_truncated_urdf_is_urdf_error(tmp_path):
    """A URDF cut off in the middle raises URDFError, not a parser exception."""
    err = _load_error(tmp_path, BASE[: len(BASE) // 2], URDFError)
    assert "not well-formed XML" in str(err)


def test_xml_that_is_not_urdf_is_urdf_error(tmp_path):
    """XML whose root is not <robot> raises URDFError naming the root it found."""
    text = '<?xml version="1.0"?>\n<sdf version="1.6"><model name="arm"/></sdf>\n'
    err = _load_error(tmp_path, text, URDFError)
    assert "<sdf>" in str(err) and "<robot" in str(err)
    assert "SDFormat" in str(err) and "URDF or MJCF" in err.hint
    other = _load_error(tmp_path, '<?xml version="1.0"?>\n<scene/>\n', URDFError)
    assert "<scene>" in str(other) and "<mujoco>" in other.hint and "SDFormat" not in str(other)


def test_an_unexpanded_xacro_file_is_refused_with_the_xacro_command(tmp_path):
    """A xacro property left in the file, and a ${...} substitution in a joint's origin
    without any xacro element: each a URDFError naming it, with the command that expands
    the file."""
    xacro = BASE.replace("<robot ", '<robot xmlns:xacro="http://www.ros.org/wiki/xacro" ', 1)
    xacro = xacro.replace(
        '<link name="base">', '<xacro:property name="l1" value="0.8"/>\n  <link name="base">', 1
    )
    err = _load_error(tmp_path, xacro, URDFError)
    assert "<xacro:property name='l1'>" in str(err) and "xacro FILE > robot.urdf" in err.hint
    substituted = _edit(
        BASE, '<origin xyz="0.8 0 0" rpy="0 0 0"/>', '<origin xyz="${l1} 0 0" rpy="0 0 0"/>'
    )
    err = _load_error(tmp_path, substituted, URDFError)
    assert "joint 'A2': <origin>: xyz='${l1} 0 0'" in str(err) and "xacro" in err.hint


def test_robot_without_links_is_urdf_error_before_pinocchio(tmp_path, capfd):
    """A <robot> with no <link> (a xacro macro file's unexpanded output) is refused with
    the xacro hint and the robots beside it, and Pinocchio's parser, which would print its
    own error line, is never called."""
    macro = tmp_path / "arm.urdf"
    macro.write_text('<robot xmlns:xacro="http://wiki.ros.org/xacro"></robot>')
    (tmp_path / "arm_robot.urdf").write_text(BASE)
    with pytest.raises(URDFError, match="has no <link>") as info:
        load_robot(macro)
    assert "xacro" in str(info.value) and "robots beside it: arm_robot" in str(info.value)
    assert str(macro) in str(info.value)
    assert capfd.readouterr().err == ""


def test_robot_without_name_is_urdf_error(tmp_path):
    path = tmp_path / "anon.urdf"
    path.write_text(_edit(BASE, '<robot name="planar_3dof"', "<robot"))
    with pytest.raises(URDFError, match=r"<robot> has no name attribute.*<robot name="):
        load_robot(path)


def test_example_robot_data_macro_file_names_the_robot_files(capfd):
    """example-robot-data's ur3.urdf is an empty xacro output beside ur3_robot.urdf (the
    file the name ``ur3`` loads, as the package's loaders did)."""
    from predictive_control.model.sources import erd_robots

    macro = erd_robots()["ur3"].with_name("ur3.urdf")
    with pytest.raises(URDFError, match=r"robots beside it: .*ur3_robot"):
        load_robot(macro)
    assert "No name given" not in capfd.readouterr().err
    assert load_robot("ur3", load_visuals=False).nv == 6


def test_binary_file_is_urdf_error(tmp_path):
    """A file that is not UTF-8 text raises URDFError asking for text."""
    file = tmp_path / "robot.urdf"
    file.write_bytes(b"\x89PNG\r\n\x1a\n\xff\xfe\x00")
    with pytest.raises(URDFError, match="UTF-8"):
        load_robot(file)


# --- DTDs and entities ----------------------------------------------------------------

BILLION_LAUGHS = (
    '<?xml version="1.0"?>\n<!DOCTYPE robot [\n  <!ENTITY lol "lol">\n'
    + "".join(
        f'  <!ENTITY lol{i} "{("&lol" + (str(i - 1) if i > 1 else "") + ";") * 10}">\n'
        for i in range(1, 10)
    )
    + ']>\n<robot name="&lol9;"><link name="base"/></robot>\n'
)


def _external_entity_urdfs(secret: Path) -> dict[str, str]:
    uri = secret.as_uri()
    head = '<?xml version="1.0"?>\n'
    return {
        "general entity": head
        + f'<!DOCTYPE robot [<!ENTITY x SYSTEM "{uri}">]>\n<robot name="&x;"/>\n',
        "parameter entity": head + f'<!DOCTYPE robot [<!ENTITY % x SYSTEM "{uri}"> %x;]>\n'
        "<robot/>\n",
        "external DTD": head + f'<!DOCTYPE robot SYSTEM "{uri}">\n<robot/>\n',
        "passwd": head
        + '<!DOCTYPE robot [<!ENTITY x SYSTEM "file:///etc/passwd">]>\n<robot name="&x;"/>\n',
    }


def _assert_dtd_refusal(err: Exception) -> None:
    message = str(err).lower()
    assert "dtd" in message and "entit" in message


def test_billion_laughs_is_refused_by_parser():
    """parse_urdf_xml refuses nested entity definitions (billion laughs) as a DTD."""
    with pytest.raises(URDFError) as info:
        parse_urdf_xml(BILLION_LAUGHS, "laughs.urdf")
    _assert_dtd_refusal(info.value)
    assert "laughs.urdf" in str(info.value)


def test_billion_laughs_never_reaches_pinocchio(tmp_path, monkeypatch):
    """load_robot refuses billion laughs before Pinocchio's own XML parser sees the text."""

    def must_not_be_called(*args, **kwargs):
        raise AssertionError("the text reached pin.buildModelFromXML")

    monkeypatch.setattr(robot_module.pin, "buildModelFromXML", must_not_be_called)
    err = _load_error(tmp_path, BILLION_LAUGHS, URDFError)
    _assert_dtd_refusal(err)


@pytest.mark.parametrize("kind", ["general entity", "parameter entity", "external DTD", "passwd"])
def test_external_entity_is_refused_without_reading(tmp_path, monkeypatch, kind):
    """An external entity or DTD raises URDFError; the referenced file's content never shows."""
    secret = tmp_path / "secret.txt"
    secret.write_text("TOP-SECRET-CONTENT-4711", encoding="utf-8")
    text = _external_entity_urdfs(secret)[kind]

    def must_not_be_called(*args, **kwargs):
        raise AssertionError("the text reached pin.buildModelFromXML")

    monkeypatch.setattr(robot_module.pin, "buildModelFromXML", must_not_be_called)
    err = _load_error(tmp_path, text, URDFError)
    _assert_dtd_refusal(err)
    assert "TOP-SECRET" not in str(err)
    assert "root:" not in str(err)
    with pytest.raises(URDFError) as info:
        parse_urdf_xml(text, "x.urdf")
    assert "TOP-SECRET" not in str(info.value)


# --- passive joints in the file --------------------------------------------------------


def test_passive_on_fixed_joint_in_file(tmp_path):
    """<pc:passive> on a fixed joint raises PassiveJointError naming joint and type."""
    text = _add_to_joint(BASE, "tip_joint", '<pc:passive stiffness="1"/>')
    err = _load_error(tmp_path, text, PassiveJointError)
    assert err.joint == "tip_joint"
    assert "'tip_joint'" in str(err) and "'fixed'" in str(err)
    assert "revolute, continuous and prismatic" in str(err)


def test_passive_on_floating_joint_in_file(tmp_path):
    """<pc:passive> on a floating joint raises PassiveJointError naming joint and type."""
    text = _add_to_joint(_set_joint_type(BASE, "A1", "floating"), "A1", "<pc:passive/>")
    err = _load_error(tmp_path, text, PassiveJointError)
    assert err.joint == "A1"
    assert "'floating'" in str(err)


def test_passive_on_continuous_joint_without_axis(tmp_path):
    """<pc:passive> on a continuous joint without <axis> raises PassiveJointError asking for one."""
    text = _set_joint_type(BASE, "A3", "continuous")
    block = _joint_block(text, "A3")
    text = _edit(text, block, _edit(block, '<axis xyz="0 0 1"/>', ""))
    err = _load_error(tmp_path, text, PassiveJointError)
    assert err.joint == "A3"
    assert "continuous joint without <axis>" in str(err)


def test_passive_outside_joint_in_file(tmp_path):
    """<pc:passive> that is not a child of a <joint> raises PassiveJointError saying where."""
    text = _edit(BASE, '<link name="tcp"/>', '<link name="tcp"><pc:passive/></link>')
    err = _load_error(tmp_path, text, PassiveJointError)
    assert "child of a <joint>" in str(err)


@pytest.mark.parametrize(
    ("old", "new", "field"),
    [
        (A3_PASSIVE, '<pc:passive stiffness="-1" rest_position="0.0"/>', "stiffness"),
        (A3_PASSIVE, '<pc:passive stiffness="nan" rest_position="0.0"/>', "stiffness"),
        (A3_PASSIVE, '<pc:passive stiffness="inf" rest_position="0.0"/>', "stiffness"),
        (A3_PASSIVE, '<pc:passive stiffness="ten" rest_position="0.0"/>', "stiffness"),
        (A3_PASSIVE, '<pc:passive stiffness="10" rest_position="nan"/>', "rest_position"),
        (A3_PASSIVE, '<pc:passive stiffness="10" rest_position="-inf"/>', "rest_position"),
        (A3_DYNAMICS, '<dynamics damping="-2" friction="0.0"/>', "damping"),
        (A3_DYNAMICS, '<dynamics damping="nan" friction="0.0"/>', "damping"),
        (A3_DYNAMICS, '<dynamics damping="inf" friction="0.0"/>', "damping"),
        (A3_DYNAMICS, '<dynamics damping="two" friction="0.0"/>', "damping"),
    ],
)
def test_bad_passive_numbers_in_file(tmp_path, old, new, field):
    """Negative, NaN, infinite or non-numeric k, c or q_rest in the file name joint and field."""
    err = _load_error(tmp_path, _edit(BASE, old, new), PassiveJointError)
    assert err.joint == "A3"
    assert "joint 'A3'" in str(err)
    assert field in str(err)


@pytest.mark.parametrize(
    ("old", "new"),
    [
        (A3_PASSIVE, '<pc:passive stiffness="-1" rest_position="0.0"/>'),
        (A3_DYNAMICS, '<dynamics damping="two" friction="0.0"/>'),
    ],
    ids=["negative stiffness", "non-numeric damping"],
)
def test_file_error_names_joint_once(tmp_path, old, new):
    """A bad number in the file names its joint once and no placeholder file '<string>'."""
    err = _load_error(tmp_path, _edit(BASE, old, new), PassiveJointError)
    assert str(err).count("joint 'A3'") == 1
    assert "<string>" not in str(err)


# --- passive joints given as arguments -------------------------------------------------


@pytest.mark.parametrize(
    "source", [PassiveJoint("elbow", 1.0, 1.0), parse_passive_spec("elbow:1:1")]
)
def test_passive_argument_on_unknown_joint(source):
    """A passive joint given for an unknown name raises PassiveJointError listing the joints."""
    with pytest.raises(PassiveJointError) as info:
        load_robot(PLANAR_3DOF, passive=[source])
    assert info.value.joint == "elbow"
    assert "no such movable joint" in str(info.value)
    assert f"movable joints: {MOVABLE}" in str(info.value)


def test_passive_argument_on_fixed_joint():
    """A passive joint given for a fixed joint raises PassiveJointError listing movable ones."""
    with pytest.raises(PassiveJointError) as info:
        load_robot(PLANAR_3DOF, passive=[parse_passive_spec("tip_joint:1:1")])
    assert info.value.joint == "tip_joint"
    assert f"movable joints: {MOVABLE}" in str(info.value)


def test_floating_joint_in_file_is_refused_as_floating_base(tmp_path):
    """A URDF with a floating joint raises UnsupportedModelError naming the joint and the fix."""
    text = _set_joint_type(BASE, "A1", "floating")
    err = _load_error(tmp_path, text, UnsupportedModelError, passive=[PassiveJoint("A1", 1.0)])
    assert "floating-base" in str(err) and "'A1'" in str(err)
    assert "--fixed-base" in str(err)


@pytest.mark.parametrize(
    ("kwargs", "field"),
    [
        ({"stiffness": -1.0}, "stiffness"),
        ({"stiffness": float("nan")}, "stiffness"),
        ({"stiffness": float("inf")}, "stiffness"),
        ({"damping": -0.5}, "damping"),
        ({"damping": float("nan")}, "damping"),
        ({"damping": float("-inf")}, "damping"),
        ({"rest_position": float("nan")}, "rest_position"),
        ({"stiffness": "10"}, "stiffness"),
    ],
)
def test_bad_passive_joint_argument(kwargs, field):
    """PassiveJoint refuses negative or non-finite numbers, naming the joint and the field."""
    with pytest.raises(PassiveJointError) as info:
        PassiveJoint("A3", **kwargs)
    assert info.value.joint == "A3"
    assert field in str(info.value)


@pytest.mark.parametrize(
    ("spec", "needle"),
    [
        ("A3:-1:2", "stiffness"),
        ("A3:nan:2", "stiffness"),
        ("A3:1:inf", "damping"),
        ("A3:1:-2", "damping"),
        ("A3:1:2:nan", "rest_position"),
        ("A3:1e999:2", "stiffness"),
    ],
)
def test_bad_numbers_in_passive_spec(spec, needle):
    """parse_passive_spec refuses negative or non-finite numbers, naming joint and field."""
    with pytest.raises(PassiveJointError) as info:
        parse_passive_spec(spec)
    assert info.value.joint == "A3"
    assert needle in str(info.value)


@pytest.mark.parametrize(
    ("spec", "needle"),
    [
        ("A3", "JOINT:K:C"),
        ("A3:1", "JOINT:K:C"),
        ("A3:1:2:3:4", "JOINT:K:C"),
        (":1:2", "JOINT:K:C"),
        ("", "JOINT:K:C"),
        ("A3:x:2", "'x'"),
        ("A3:1:", "''"),
    ],
)
def test_malformed_passive_spec(spec, needle):
    """A malformed --passive text raises PassiveJointError quoting it and showing the form."""
    with pytest.raises(PassiveJointError) as info:
        parse_passive_spec(spec)
    assert needle in str(info.value)
    assert repr(spec) in str(info.value)


# --- frames, meshes, actuation ---------------------------------------------------------


def test_unknown_tcp_frame_lists_frames():
    """An unknown TCP frame raises FrameNotFoundError listing the frames that exist."""
    with pytest.raises(FrameNotFoundError) as info:
        load_robot(PLANAR_3DOF, tcp_frame="gripper")
    err = info.value
    assert err.frame == "gripper"
    assert {"tcp", "tip", "link3", "A3"} <= set(err.available)
    assert "'gripper'" in str(err) and "tcp" in str(err)
    assert isinstance(err, ModelError)


def test_missing_mesh_keeps_model_and_the_other_visuals_and_says_why(tmp_path):
    """A mesh that cannot be found (the tip's) leaves the model loaded and every other
    visual of the file (7 of 8), and the note names the mesh; a mesh that is there is
    drawn, its path relative to the file."""
    text = _edit(
        BASE,
        '<geometry><sphere radius="0.05"/></geometry>',
        '<geometry><mesh filename="package://nowhere/x.stl"/></geometry>',
    )
    robot = load_robot(_write(tmp_path, text))
    assert robot.nv == 3
    complete = load_robot(PLANAR_3DOF).visual_model
    assert robot.visual_model.ngeoms == complete.ngeoms - 1
    assert "tip_0" not in [g.name for g in robot.visual_model.geometryObjects]
    assert "package://nowhere/x.stl" in robot.visual_note and "left out" in robot.visual_note
    (tmp_path / "meshes").mkdir()
    (tmp_path / "meshes" / "x.stl").write_text(
        "solid t\nfacet normal 0 0 1\nouter loop\nvertex 0 0 0\nvertex 1 0 0\n"
        "vertex 0 1 0\nendloop\nendfacet\nendsolid t\n"
    )
    relative = load_robot(_write(tmp_path, text.replace("package://nowhere/", "meshes/")))
    assert relative.visual_note == "" and relative.visual_model.ngeoms == complete.ngeoms


def test_every_joint_passive_in_file_is_actuation_error(tmp_path):
    """A URDF whose every joint carries <pc:passive> raises ActuationError 'nothing to control'."""
    spring = '<pc:passive stiffness="1"/>'
    text = _add_to_joint(_add_to_joint(BASE, "A1", spring), "A2", spring)
    err = _load_error(tmp_path, text, ActuationError)
    assert "nothing to control" in str(err)


def test_every_joint_passive_by_argument_is_actuation_error():
    """Making the remaining joints passive by argument raises ActuationError."""
    passive = [parse_passive_spec("A1:1:1"), parse_passive_spec("A2:1:1")]
    with pytest.raises(ActuationError, match="nothing to control"):
        load_robot(PLANAR_3DOF, passive=passive)


def test_no_passive_joint_gives_identity_distribution(tmp_path):
    """Without <pc:passive> every joint has a motor: H = I, no passive torque (and the
    damping left on A3, now motor-driven, is named in a ModelWarning)."""
    text = _edit(BASE, A3_PASSIVE, "")
    with pytest.warns(ModelWarning, match="damping> on the motor-driven joints A3"):
        robot = load_robot(_write(tmp_path, text))
    np.testing.assert_array_equal(robot.H, np.eye(3))
    assert robot.passive_v.size == 0
    assert robot.passive_joints == ()
    q, v = np.array([0.3, -0.2, 0.5]), np.array([1.0, 2.0, -1.0])
    np.testing.assert_array_equal(robot.passive_torque(q, v), np.zeros(3))


def test_template_passive_joint_is_read():
    """The unedited template has exactly A3 passive with k = 10, c = 2, q_rest = 0."""
    root = parse_urdf_xml(BASE, str(PLANAR_3DOF))
    assert read_passive_joints(root) == {"A3": PassiveJoint("A3", 10.0, 2.0, 0.0)}
