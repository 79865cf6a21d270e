"""Springs in every form (pc:passive, Gazebo, MJCF, --passive) and everything else in a robot
file read or refused: one fixture file per case in tests/fixtures, each with its outcome."""

from __future__ import annotations

import dataclasses
import math
import warnings
from pathlib import Path

import numpy as np
import pinocchio as pin
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from predictive_control.errors import (
    ModelWarning,
    PassiveJointError,
    PredictiveControlError,
    UnsupportedModelError,
    URDFError,
)
from predictive_control.model.dynamics import PartitionedDynamics
from predictive_control.model.gazebo_springs import read_gazebo_springs
from predictive_control.model.mjcf import read_mjcf
from predictive_control.model.passive_joints import PassiveJoint, parse_urdf_xml, parse_xml
from predictive_control.model.planar_chain import PLANAR_3DOF, planar_chain_mjcf
from predictive_control.model.robot import load_robot
from predictive_control.model.sources import bundled_robots

FIXTURES = Path(__file__).parent / "fixtures"
SEED = 14
DYNAMICS_TOL = 1e-9
"""Two descriptions of one arm built by Pinocchio agree to rounding [kg m^2, N m]."""
MUJOCO_TOL = 1e-9
"""Pinocchio's and MuJoCo's mass matrices of one MJCF file agree to rounding [kg m^2]."""

# (fixture, error class, fragment of the message)
REFUSED = [
    ("gazebo_and_pc_disagree.urdf", PassiveJointError, "<pc:passive> in"),
    ("gazebo_reference_only.urdf", PassiveJointError, "no <springStiffness>"),
    ("gazebo_spring_on_link.urdf", PassiveJointError, "'link3' is a link"),
    ("wrong_namespace.urdf", URDFError, "urn:predictive-control:urdf:2"),
    ("typo_attribute.urdf", PassiveJointError, "unknown attribute(s) stifness"),
    ("missing_stiffness.urdf", PassiveJointError, "without stiffness"),
    ("unknown_pc_element.urdf", URDFError, "<pc:spring>"),
    ("unprefixed_passive.urdf", URDFError, "<passive> without the pc namespace"),
    ("foreign_namespace_passive.urdf", URDFError, "namespace 'urn:example:springs'"),
    ("two_pc_passive.urdf", PassiveJointError, "2 <pc:passive> elements"),
    ("floating_joint.urdf", UnsupportedModelError, "--fixed-base"),
    ("mjcf_free_joint.xml", UnsupportedModelError, "free joint"),
    ("mjcf_spring_on_motor.xml", UnsupportedModelError, "spring (stiffness=5) and an actuator"),
    ("mjcf_include.xml", URDFError, "<include file='other.xml'> in mjcf_include.xml: no such"),
    ("mjcf_equality.xml", UnsupportedModelError, "equality constraints"),
]


@pytest.mark.parametrize(("name", "error", "fragment"), REFUSED)
def test_fixture_is_refused_with_the_file_and_the_reason(name, error, fragment):
    """Each refused fixture raises its toolkit error, naming the file and what is wrong."""
    with pytest.raises(error) as info:
        load_robot(FIXTURES / name, load_visuals=False)
    assert fragment in str(info.value)
    assert name in str(info.value)


def test_disagreeing_declarations_name_both():
    """pc:passive k=10 and Gazebo k=12 on A3: the error names both sources and values."""
    with pytest.raises(PassiveJointError) as info:
        load_robot(FIXTURES / "gazebo_and_pc_disagree.urdf", load_visuals=False)
    assert "k=10" in str(info.value) and "k=12" in str(info.value)
    assert "Gazebo <springStiffness>" in str(info.value)


def test_gazebo_spring_gives_the_same_robot_as_pc_passive():
    """A3 declared the Gazebo way gives planar_3dof's PassiveJoint and passive torque."""
    gazebo = load_robot(FIXTURES / "gazebo_spring.urdf", load_visuals=False)
    ours = load_robot("planar_3dof", load_visuals=False)
    assert gazebo.passive_joints == ours.passive_joints == (PassiveJoint("A3", 10.0, 2.0, 0.0),)
    assert gazebo.passive_joints[0].source.startswith("Gazebo <springStiffness>")
    q, v = np.array([0.3, -0.2, 0.5]), np.array([1.0, 2.0, -1.0])
    np.testing.assert_array_equal(gazebo.passive_torque(q, v), ours.passive_torque(q, v))
    np.testing.assert_array_equal(gazebo.H, ours.H)


def test_agreeing_declarations_keep_both_sources():
    """pc:passive and Gazebo saying the same: one PassiveJoint whose source names both."""
    robot = load_robot(FIXTURES / "gazebo_and_pc_agree.urdf", load_visuals=False)
    (pj,) = robot.passive_joints
    assert pj == PassiveJoint("A3", 10.0, 2.0, 0.0)
    assert "<pc:passive>" in pj.source and "Gazebo" in pj.source
    assert "Gazebo" in robot.describe_passive()


def test_mimic_group_is_locked_consistently_with_a_warning():
    """A2 mimics A1 (q_A2 = -q_A1 + 0.2): both locked (A1 at 0, A2 at 0.2), one warning."""
    with pytest.warns(ModelWarning, match=r"A1 at 0 with A2 at 0\.2") as record:
        robot = load_robot(FIXTURES / "mimic.urdf", load_visuals=False)
    assert len(record) == 1
    assert robot.joint_names == ["A3"]
    # the TCP at q_A3 = 0 is the full model's at (0, 0.2, 0)
    full = pin.buildModelFromUrdf(str(FIXTURES / "mimic.urdf"))
    data = full.createData()
    pin.framesForwardKinematics(full, data, np.array([0.0, 0.2, 0.0]))
    expected = data.oMf[full.getFrameId("tcp")].translation
    tcp = PartitionedDynamics(robot).tcp_position(np.zeros(1))
    np.testing.assert_allclose(tcp, expected, atol=1e-12)  # forward kinematics, ~1 m arm


def test_unmodelled_dynamics_are_named_in_one_warning():
    """Friction, damping on a motor joint and a reduction of 50: one ModelWarning, all named."""
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        robot = load_robot(FIXTURES / "friction_transmission.urdf", load_visuals=False)
    messages = [str(w.message) for w in caught if issubclass(w.category, ModelWarning)]
    assert len(messages) == 1
    for fragment in ("friction> on A1", "motor-driven joints A1", "A1_trans: 50"):
        assert fragment in messages[0]
    assert robot.notes and "friction" in robot.notes[0]


def test_elements_of_other_namespaces_in_a_joint_are_named():
    """An element of another tool's namespace in a joint (not read) is named in the one
    ModelWarning; the toolkit's own <pc:passive> beside it is read as before."""
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        robot = load_robot(FIXTURES / "foreign_joint_element.urdf", load_visuals=False)
    messages = [str(w.message) for w in caught if issubclass(w.category, ModelWarning)]
    assert len(messages) == 1
    assert "<brake> (urn:example:brakes) on A2" in messages[0]
    assert [joint.name for joint in robot.passive_joints] == ["A3"]


def test_safety_controller_soft_limits_are_named_and_the_limit_range_kept(tmp_path):
    """<safety_controller> soft limits (a ROS controller's margins, here inside <limit>'s
    range) are named in the load's ModelWarning; the joint limits stay <limit>'s."""
    text = (FIXTURES / "foreign_joint_element.urdf").read_text()
    soft = (
        '<safety_controller k_position="100" k_velocity="40" soft_lower_limit="-1.5" '
        'soft_upper_limit="1.5"/>'
    )
    text = text.replace('<ex:brake holding_torque="5"/>', soft)
    path = tmp_path / "soft_limits.urdf"
    path.write_text(text)
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        robot = load_robot(path, load_visuals=False)
    messages = [str(w.message) for w in caught if issubclass(w.category, ModelWarning)]
    assert len(messages) == 1
    assert "<safety_controller> soft limits on A2" in messages[0]
    i = robot.joint_limits.names.index("A2")
    assert (robot.joint_limits.lower[i], robot.joint_limits.upper[i]) == (-3.1416, 3.1416)


@pytest.mark.filterwarnings("ignore::predictive_control.errors.ModelWarning")
def test_floating_base_robot_is_refused_unless_welded():
    """anymal (a free-flyer in example-robot-data's loaders) is refused; fixed_base welds it."""
    with pytest.raises(UnsupportedModelError, match="floating-base"):
        load_robot("anymal", load_visuals=False)
    robot = load_robot("anymal", fixed_base=True, load_visuals=False)
    assert robot.nv == 12 and robot.nq == 12
    assert any("welded" in note for note in robot.notes)


def test_floating_joint_is_locked_with_fixed_base():
    """A floating joint in the file is locked at the identity by fixed_base: 2 DoF left."""
    with pytest.warns(ModelWarning, match="welded"):
        robot = load_robot(FIXTURES / "floating_joint.urdf", fixed_base=True, load_visuals=False)
    assert robot.joint_names == ["A2", "A3"]


# -- MJCF -------------------------------------------------------------------------------------
def test_mjcf_classes_match_mujoco():
    """Stiffness, damping, springref (degrees), gear and armature read from mjcf_classes.xml
    with its default classes equal what MuJoCo's own compiler makes of the file; so do the
    mass matrix and the passive force on the passive joints."""
    mujoco = pytest.importorskip("mujoco")
    file = FIXTURES / "mjcf_classes.xml"
    with pytest.warns(ModelWarning, match="motor-driven joints J1"):
        robot = load_robot(file, load_visuals=False)
    mj = mujoco.MjModel.from_xml_path(str(file))
    names = [mj.joint(i).name for i in range(mj.njnt)]
    assert names == robot.joint_names
    by_name = {p.name: p for p in robot.passive_joints}
    assert sorted(by_name) == ["J2", "J3", "J4"]
    for i, name in enumerate(names):
        if name in by_name:
            p = by_name[name]
            # the numbers of the file as both parsers read them: equal up to the
            # decimal-to-binary conversion (1 ulp of values ~10)
            assert p.stiffness == pytest.approx(mj.jnt_stiffness[i], abs=1e-12)
            assert p.damping == pytest.approx(mj.dof_damping[i], abs=1e-12)
            if p.stiffness:
                assert p.rest_position == pytest.approx(mj.qpos_spring[i], abs=1e-12)
    assert robot.H[:, 0].tolist() == [mj.actuator_gear[0, 0], 0.0, 0.0, 0.0]
    np.testing.assert_allclose(robot.model.armature, mj.dof_armature, atol=1e-12)
    data = mujoco.MjData(mj)
    rng = np.random.default_rng(SEED)
    q, v = rng.uniform(-1, 1, 4), rng.uniform(-1, 1, 4)
    data.qpos[:], data.qvel[:] = q, v
    mujoco.mj_forward(mj, data)
    M = np.zeros((4, 4))
    mujoco.mj_fullM(mj, data, M)
    np.testing.assert_allclose(PartitionedDynamics(robot).mass_matrix(q), M, atol=MUJOCO_TOL)
    passive = robot.passive_v
    np.testing.assert_allclose(
        robot.passive_torque(q, v)[passive], data.qfrc_passive[passive], atol=MUJOCO_TOL
    )


def test_bundled_mjcf_arm_is_what_planar_chain_generates():
    """robots/planar_3dof_mjcf.xml is byte-identical to planar_chain_mjcf(PLANAR_3DOF)."""
    actual = bundled_robots()["planar_3dof_mjcf"].read_text(encoding="utf-8")
    assert actual == planar_chain_mjcf(PLANAR_3DOF), (
        'regenerate: python -c "from predictive_control.model.planar_chain import PLANAR_3DOF, '
        "planar_chain_mjcf; open('robots/planar_3dof_mjcf.xml', 'w')"
        '.write(planar_chain_mjcf(PLANAR_3DOF))"'
    )


def test_mjcf_arm_has_the_dynamics_of_the_urdf_arm():
    """planar_3dof_mjcf and planar_3dof: same passive joint, H, M, h and TCP at random states."""
    mjcf = load_robot("planar_3dof_mjcf", load_visuals=False)
    urdf = load_robot("planar_3dof", load_visuals=False)
    assert mjcf.passive_joints == urdf.passive_joints
    np.testing.assert_array_equal(mjcf.H, urdf.H)
    a, b = PartitionedDynamics(mjcf), PartitionedDynamics(urdf)
    rng = np.random.default_rng(SEED)
    for _ in range(5):
        q, v = rng.uniform(-np.pi, np.pi, 3), rng.uniform(-2, 2, 3)
        np.testing.assert_allclose(a.mass_matrix(q), b.mass_matrix(q), atol=DYNAMICS_TOL)
        np.testing.assert_allclose(
            a.nonlinear_terms(q, v), b.nonlinear_terms(q, v), atol=DYNAMICS_TOL
        )
        np.testing.assert_allclose(a.tcp_position(q), b.tcp_position(q), atol=DYNAMICS_TOL)


# -- property-based: random declarations round-trip, random mutations raise toolkit errors ----
finite = st.floats(-10.0, 10.0, allow_nan=False, allow_infinity=False)
non_negative = st.floats(0.0, 100.0, allow_nan=False, allow_infinity=False)
JOINTS = ("A1", "A2", "A3")
BASE = (FIXTURES / "gazebo_spring.urdf").read_text(encoding="utf-8")


@st.composite
def gazebo_springs(draw):
    """A subset of A1..A3 with random k, c, q_rest, written as Gazebo blocks and dynamics."""
    names = draw(st.lists(st.sampled_from(JOINTS), unique=True, max_size=2))
    return {n: PassiveJoint(n, draw(non_negative), draw(non_negative), draw(finite)) for n in names}


def gazebo_text(passive: dict[str, PassiveJoint]) -> str:
    text = BASE.replace('    <dynamics damping="2" friction="0.0"/>\n', "")
    text = text[: text.index('  <gazebo reference="A3">')] + "</robot>\n"
    for name, pj in passive.items():
        marker = f'<joint name="{name}" type="revolute">\n'
        text = text.replace(marker, f'{marker}    <dynamics damping="{pj.damping!r}"/>\n')
    blocks = "".join(
        f'  <gazebo reference="{n}"><springStiffness>{p.stiffness!r}</springStiffness>'
        f"<springReference>{p.rest_position!r}</springReference></gazebo>\n"
        for n, p in passive.items()
    )
    return text.replace("</robot>", blocks + "</robot>")


@settings(max_examples=60, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(gazebo_springs())
def test_random_gazebo_springs_round_trip(passive):
    """read_gazebo_springs returns exactly the k, c, q_rest written into the file."""
    root = parse_urdf_xml(gazebo_text(passive), "fuzz.urdf")
    assert read_gazebo_springs(root, "fuzz.urdf") == passive


@st.composite
def mjcf_springs(draw):
    """Random springs on A1..A3 of the MJCF arm, each given on the joint, by class or by
    childclass, in degrees or radians; the other joints get motors."""
    names = draw(st.lists(st.sampled_from(JOINTS), unique=True, min_size=1, max_size=2))
    degree = draw(st.booleans())
    springs = {
        n: (draw(non_negative), draw(non_negative), draw(finite), draw(st.sampled_from("jcb")))
        for n in names
    }
    return springs, degree


def mjcf_text(springs, degree: bool) -> str:
    text = planar_chain_mjcf(dataclasses.replace(PLANAR_3DOF, passive={}))
    text = text.replace('angle="radian"', f'angle="{"degree" if degree else "radian"}"')
    defaults = ""
    for name, (k, c, q, how) in springs.items():
        shown = math.degrees(q) if degree else q
        attrs = f'stiffness="{k!r}" damping="{c!r}" springref="{shown!r}"'
        joint = f'<joint name="{name}"/>'
        if how == "j":  # on the element: overrides any class
            text = text.replace(joint, f'<joint name="{name}" {attrs}/>')
            continue
        defaults += f'    <default class="c{name}"><joint {attrs}/></default>\n'
        if how == "c":
            text = text.replace(joint, f'<joint name="{name}" class="c{name}"/>')
        else:  # childclass of the joint's body; deeper joints without a class get "main"
            body = f'<body name="link{name[1]}"'
            text = text.replace(body, f'{body} childclass="c{name}"', 1)
            for deeper in JOINTS[JOINTS.index(name) + 1 :]:
                if deeper not in springs:
                    plain = f'<joint name="{deeper}"/>'
                    text = text.replace(plain, f'<joint name="{deeper}" class="main"/>')
    for name in springs:
        text = text.replace(f'    <motor name="motor_{name}" joint="{name}"/>\n', "")
    return text.replace("  </default>", defaults + "  </default>")


@settings(max_examples=60, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(mjcf_springs())
def test_random_mjcf_springs_round_trip(case):
    """read_mjcf returns the drawn k, c, q_rest [rad] for every spring form and angle unit."""
    springs, degree = case
    root = parse_xml(mjcf_text(springs, degree), "fuzz.xml")
    passive = read_mjcf(root, "fuzz.xml").passive
    assert sorted(passive) == sorted(springs)
    for name, (k, c, q, _) in springs.items():
        pj = passive[name]
        assert (pj.stiffness, pj.damping) == (k, c)
        assert pj.rest_position == pytest.approx(q, abs=1e-9)  # written with %.12g


MUTATIONS = st.sampled_from(
    ["", "-1", "nan", "inf", "abc", "1e400", "<x/>", "&amp;", '"', "1 2", "0x10", " 5 "]
)


@settings(max_examples=120, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(gazebo_springs(), st.data())
def test_mutated_gazebo_text_raises_only_toolkit_errors(passive, data):
    """Replacing a number of a Gazebo declaration by junk raises a PredictiveControlError or
    gives valid PassiveJoints, never another exception."""
    text = gazebo_text(passive)
    targets = [s for s in ("<springStiffness>", "<springReference>", 'damping="') if s in text]
    if targets:
        tag = data.draw(st.sampled_from(targets))
        start = text.index(tag) + len(tag)
        end = start + min(text[start:].index("<") if "<" in text[start:] else 0, 30)
        if tag.endswith('"'):
            end = text.index('"', start)
        text = text[:start] + data.draw(MUTATIONS) + text[end:]
    try:
        root = parse_urdf_xml(text, "fuzz.urdf")
        result = read_gazebo_springs(root, "fuzz.urdf")
    except PredictiveControlError:
        return
    for pj in result.values():
        assert pj.stiffness >= 0 and pj.damping >= 0 and math.isfinite(pj.rest_position)


@settings(max_examples=120, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(mjcf_springs(), st.data())
def test_mutated_mjcf_text_raises_only_toolkit_errors(case, data):
    """Replacing an attribute value of an MJCF spring or motor by junk raises a
    PredictiveControlError or gives valid PassiveJoints, never another exception."""
    text = mjcf_text(*case)
    keys = [
        k for k in ('stiffness="', 'damping="', 'springref="', 'joint="', 'class="') if k in text
    ]
    key = data.draw(st.sampled_from(keys))
    starts = [i for i in range(len(text)) if text.startswith(key, i)]
    start = data.draw(st.sampled_from(starts)) + len(key)
    end = text.index('"', start)
    text = text[:start] + data.draw(MUTATIONS).replace('"', "'") + text[end:]
    try:
        result = read_mjcf(parse_xml(text, "fuzz.xml"), "fuzz.xml").passive
    except PredictiveControlError:
        return
    for pj in result.values():
        assert pj.stiffness >= 0 and pj.damping >= 0 and math.isfinite(pj.rest_position)
