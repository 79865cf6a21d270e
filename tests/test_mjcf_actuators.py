"""MJCF actuators as MuJoCo means them: the torque limits of Cassie's leg and a geared arm
shown with their source and never exceeded, each limit equal to the joint force MuJoCo's
own actuators saturate at, and what the toolkit cannot model refused with the reason."""

from __future__ import annotations

import json
import math
import warnings
from pathlib import Path

import numpy as np
import pytest

from predictive_control.cli import main
from predictive_control.control.torque_limits import TorqueLimits
from predictive_control.errors import ModelError, ModelWarning, UnsupportedModelError, URDFError
from predictive_control.experiments.scenario import TrackingProblem
from predictive_control.model.dynamics import PartitionedDynamics
from predictive_control.model.robot import load_robot
from predictive_control.sim.result import SimulationResult

mujoco = pytest.importorskip("mujoco", reason="the [mujoco] extra is not installed")

FIXTURES = Path(__file__).parent / "fixtures"
CASSIE = FIXTURES / "mjcf_cassie_leg.xml"
ARM = FIXTURES / "mjcf_two_link_arm.xml"
LIMIT_TOL = 1e-12
"""Relative rounding of gear x range products and of the clip [N m / N m]."""
SATURATING_CONTROL = 1e4
"""An actuator input far beyond every range of the files below."""
ARM_PATH = ["--plane", "xz", "--radius", "0.2", "--q0", "0.6,-1.2"]
"""A 20 cm half circle in the arm's plane from a bent start."""


def _load(path, **options):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", ModelWarning)
        return load_robot(path, load_visuals=False, **options)


def mujoco_joint_force_limits(path: Path) -> dict[str, tuple[float, float]]:
    """Joint -> (most negative, most positive) joint force MuJoCo's own actuators apply
    (``qfrc_actuator`` under an input of -/+ SATURATING_CONTROL) [N m]."""
    m = mujoco.MjModel.from_xml_path(str(path))
    d = mujoco.MjData(m)
    out = {}
    for sign in (-1.0, 1.0):
        d.ctrl[:] = sign * SATURATING_CONTROL
        mujoco.mj_forward(m, d)
        for a in range(m.nu):
            j = int(m.actuator_trnid[a, 0])
            name = m.joint(j).name
            low, high = out.get(name, (0.0, 0.0))
            value = float(d.qfrc_actuator[m.jnt_dofadr[j]])
            out[name] = (min(low, value), max(high, value))
    return out


# -- the floors: Cassie's leg and the geared arm -----------------------------------------------
def test_cassie_leg_summary_shows_the_files_torque_limits():
    """Cassie's hip pitch and knee are limited to 16 x 12.2 = 195.2 N m, the foot to 50 x 0.9
    = 45 N m, each with its source, in the robot summary that ``track`` prints."""
    robot = _load(CASSIE)
    limits = {m.joint: m for m in robot.motor_limits}
    assert sorted(limits) == ["left-foot", "left-hip-pitch", "left-knee"]
    for joint, value, source in (
        ("left-hip-pitch", 195.2, "gear 16 x ctrlrange 12.2 of <motor name='left-hip-pitch'>"),
        ("left-knee", 195.2, "gear 16 x ctrlrange 12.2 of <motor name='left-knee'>"),
        ("left-foot", 45.0, "gear 50 x ctrlrange 0.9 of <motor name='left-foot'>"),
    ):
        assert limits[joint].joint_torque == pytest.approx(value, rel=LIMIT_TOL)
        assert source in limits[joint].source and str(CASSIE) in limits[joint].source
    summary = TrackingProblem.from_source(robot).describe()
    assert "left-hip-pitch 195.2 N m (gear 16 x ctrlrange 12.2" in summary
    assert "left-foot 45 N m (gear 50 x ctrlrange 0.9" in summary
    box = TorqueLimits.of(robot)
    np.testing.assert_allclose(box.upper, [12.2, 12.2, 0.9], rtol=LIMIT_TOL)
    np.testing.assert_allclose(box.joint_torque, [195.2, 195.2, 45.0], rtol=LIMIT_TOL)


@pytest.mark.parametrize("path", [CASSIE, ARM], ids=["cassie_leg", "two_link_arm"])
def test_limits_equal_the_joint_force_mujocos_actuators_saturate_at(path):
    """Each motor's limit times its gear is the joint force MuJoCo's own actuators apply
    under a saturating input, on both sides; H's entries are MuJoCo's gears."""
    robot = _load(path)
    saturated = mujoco_joint_force_limits(path)
    limits = TorqueLimits.of(robot)
    m = mujoco.MjModel.from_xml_path(str(path))
    assert sorted(j for j in limits.joints) == sorted(saturated)
    for col, joint in enumerate(limits.joints):
        low, high = saturated[joint]
        assert limits.joint_torque[col] == pytest.approx(high, rel=LIMIT_TOL)
        assert limits.joint_torque[col] == pytest.approx(-low, rel=LIMIT_TOL)
        row = robot.joint_names.index(joint)
        gear = m.actuator_gear[list(m.actuator_trnid[:, 0]).index(m.joint(joint).id), 0]
        assert robot.H[row, col] == gear


def test_the_two_link_arms_limits_and_rotor_inertia_are_mujocos():
    """The arm's 10 x 3 = 30 N m limits are in the summary; the joint armature (J1) and the
    motor's armature x gear^2 (J2) are in the mass matrix as in MuJoCo's."""
    robot = _load(ARM)
    assert robot.describe_limits().startswith("J1 30 N m (gear 10 x ctrlrange 3 of <motor")
    np.testing.assert_allclose(robot.model.armature, [0.05, 0.05], rtol=LIMIT_TOL)
    m = mujoco.MjModel.from_xml_path(str(ARM))
    d = mujoco.MjData(m)
    d.qpos[:] = [0.4, -0.9]
    mujoco.mj_forward(m, d)
    M = np.zeros((2, 2))
    mujoco.mj_fullM(m, d, M)
    np.testing.assert_allclose(
        PartitionedDynamics(robot).mass_matrix(np.array([0.4, -0.9])), M, rtol=0, atol=1e-12
    )


def _track(robot: Path, out: Path, *options: str) -> SimulationResult:
    code = main(["track", str(robot), "--out", str(out), "--no-plots", "--quiet", *options])
    assert code in (0, 11), f"exit code {code}"  # ok, or poor (a path beyond the limits)
    return SimulationResult.load(out)


def test_applied_torque_never_exceeds_the_arms_limits_on_a_path_that_needs_more(tmp_path, capsys):
    """A half circle in 0.5 s needs more than 30 N m: the applied joint torque H tau reaches
    the file's 30 N m and never exceeds it, at any step."""
    result = _track(ARM, tmp_path / "arm", *ARM_PATH, "--path-duration", "0.5", "--hold", "0.2")
    printed = capsys.readouterr().out
    assert "J1 30 N m (gear 10 x ctrlrange 3 of <motor name='shoulder'>" in printed
    joint_torque = np.abs(result.tau * 10.0)
    assert joint_torque.max() <= 30.0 * (1 + LIMIT_TOL)
    assert joint_torque.max() >= 30.0 * (1 - LIMIT_TOL)  # the limit is reached: it acts


@pytest.mark.slow
def test_applied_torque_never_exceeds_the_cassie_legs_limits(tmp_path):
    """Cassie's leg on a 3 cm half circle in 1 s: every applied joint torque stays within
    the file's 195.2 / 195.2 / 45 N m; with --torque-limit left-foot=0.1 (N m at the joint,
    below the 0.16 N m the path asks of the foot) the foot's is reached and never exceeded."""
    # (The path is placed from the leg's neutral pose, which the file's knee, tarsus and foot
    # ranges exclude: the joint limits are off here, the torque limits are the subject.)
    options = ["--plane", "xz", "--radius", "0.03", "--path-duration", "1.0", "--hold", "0.1",
               "--ignore-joint-limits"]  # fmt: skip
    gears = np.array([16.0, 16.0, 50.0])
    result = _track(CASSIE, tmp_path / "leg", *options)
    assert result.status == "ok"
    joint_torque = np.abs(result.tau) * gears
    assert np.all(joint_torque.max(axis=0) <= np.array([195.2, 195.2, 45.0]) * (1 + LIMIT_TOL))
    limited = _track(CASSIE, tmp_path / "leg2", *options, "--torque-limit", "left-foot=0.1")
    foot = np.abs(limited.tau[:, 2]) * 50.0
    assert foot.max() <= 0.1 * (1 + LIMIT_TOL)
    assert foot.max() >= 0.1 * (1 - LIMIT_TOL)
    summary = json.loads((tmp_path / "leg" / "summary.json").read_text())
    assert summary["status"] == "ok"


def test_torque_limit_override_is_a_joint_torque():
    """--torque-limit J1=12 on the arm (gear 10) limits the joint torque to 12 N m: the
    motor input to 1.2."""
    limits = TorqueLimits.of(_load(ARM), {"J1": 12.0})
    np.testing.assert_allclose(limits.upper, [1.2, 3.0], rtol=LIMIT_TOL)
    assert limits.describe().startswith("J1 12 N m (|u| <= 1.2 x gear 10) (set by --torque")


def test_a_slide_joints_limit_is_a_force_in_newtons(tmp_path):
    """J2 made a slide joint (MJCF) and A1 a prismatic joint (URDF): their limits are
    described in N, the hinges' in N m."""
    path = tmp_path / "slide.xml"
    path.write_text(
        ARM.read_text().replace('<joint name="J2"/>', '<joint name="J2" type="slide"/>')
    )
    robot = _load(path)
    assert robot.describe_limits().startswith("J1 30 N m (gear 10")
    assert ", J2 30 N (gear 10 x ctrlrange 3" in robot.describe_limits()
    assert (
        TorqueLimits.of(robot).describe()
        == "J1 30 N m (|u| <= 3 x gear 10), J2 30 N (|u| <= 3 x gear 10)"
    )
    urdf = (Path(__file__).parent.parent / "robots" / "planar_3dof.urdf").read_text()
    urdf = urdf.replace('<joint name="A1" type="revolute">', '<joint name="A1" type="prismatic">')
    (tmp_path / "prismatic.urdf").write_text(urdf.replace('effort="0"', 'effort="50"', 1))
    assert TorqueLimits.of(_load(tmp_path / "prismatic.urdf")).describe() == "A1 50 N"


# -- the rules of ctrlrange, forcerange, actuatorfrcrange, gain, autolimits --------------------
ARM_TEXT = ARM.read_text(encoding="utf-8")
SHOULDER = '<motor name="shoulder" joint="J1"/>'


def _variant(tmp_path: Path, shoulder: str, joint: str = "", compiler: str = "") -> Path:
    text = ARM_TEXT.replace(SHOULDER, shoulder)
    if joint:
        text = text.replace('<joint name="J1" armature="0.05"/>', f'<joint name="J1" {joint}/>')
    if compiler:
        text = text.replace('<compiler angle="radian" autolimits="true"/>', compiler)
    path = tmp_path / "variant.xml"
    path.write_text(text, encoding="utf-8")
    return path


LIMIT_CASES = {
    "forcerange tighter": ('<motor name="s" joint="J1" forcerange="-2 2"/>', "", "", 20.0),
    "ctrllimited false": ('<motor name="s" joint="J1" ctrllimited="false"/>', "", "", None),
    "forcelimited auto": ('<motor name="s" joint="J1" forcerange="-5 5"/>', "", "", 30.0),
    "actuatorfrcrange": ("", 'actuatorfrcrange="-7 7"', "", 7.0),
    "general gain 2": ('<general name="s" joint="J1" gainprm="2"/>', "", "", 60.0),
    "negative gear": ('<motor name="s" joint="J1" gear="-4"/>', "", "", 12.0),
    "clampctrl off": (
        "",
        "",
        '<compiler angle="radian"/><option><flag clampctrl="disable"/></option>',
        None,
    ),
    "asymmetric": ('<motor name="s" joint="J1" ctrlrange="-1 2"/>', "", "", 10.0),
}
"""Case -> (shoulder actuator or '' for the file's, J1 attributes, compiler/option, expected
J1 limit [N m] or None for unlimited). The file's class gives gear 10 and ctrlrange -3 3."""


@pytest.mark.parametrize("case", sorted(LIMIT_CASES))
def test_range_rules_give_the_joint_force_mujoco_saturates_at(case, tmp_path):
    """Each range rule (control, force, the joint's actuator force, gain, gear sign,
    clampctrl) gives the J1 limit MuJoCo's actuator saturates at (an asymmetric range: its
    narrower side, noted)."""
    shoulder, joint, compiler, expected = LIMIT_CASES[case]
    path = _variant(tmp_path, shoulder or SHOULDER, joint, compiler)
    if compiler:  # (the option goes after the compiler)
        text = path.read_text().replace('<option gravity="0 0 -9.81"/>', "")
        path.write_text(text.replace("<option>", '<option gravity="0 0 -9.81">'))
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always", ModelWarning)
        robot = load_robot(path, load_visuals=False)
    limits = TorqueLimits.of(robot)
    low, high = mujoco_joint_force_limits(path)["J1"]
    if expected is None:
        assert math.isinf(limits.joint_torque[0])
        assert high == pytest.approx(abs(robot.H[0, 0]) * SATURATING_CONTROL, rel=LIMIT_TOL)
        return
    assert limits.joint_torque[0] == pytest.approx(expected, rel=LIMIT_TOL)
    assert min(-low, high) == pytest.approx(expected, rel=LIMIT_TOL)
    if case == "asymmetric":
        assert max(-low, high) == pytest.approx(20.0, rel=LIMIT_TOL)
        assert any("asymmetric" in str(w.message) for w in caught)


def test_a_range_without_its_limited_flag_is_refused_as_mujoco_refuses_it(tmp_path):
    """With autolimits="false" a ctrlrange needs ctrllimited: MuJoCo's compiler refuses the
    file, and so does the toolkit, saying what to add."""
    path = _variant(tmp_path, SHOULDER, compiler='<compiler angle="radian" autolimits="false"/>')
    with pytest.raises(ValueError, match="ctrllimited"):
        mujoco.MjModel.from_xml_path(str(path))
    with pytest.raises(URDFError, match='ctrllimited="true" or "false"'):
        _load(path)


# -- refused: what the toolkit does not model -------------------------------------------------
SITE = '<site name="tcp" pos="0.5 0 0"/>'
REFUSED = {
    "tendon": ('<motor name="s" tendon="t"/>', "tendon='t'", "one actuator on several joints"),
    "site": ('<motor name="s" site="tcp"/>', "site='tcp'", "site transmission"),
    "slider-crank": (
        '<motor name="s" cranksite="tcp" slidersite="c" cranklength="0.1"/>',
        "crank",
        "slider-crank",
    ),
    "body": ('<general name="s" body="fore"/>', "body='fore'", "adhesion"),
    "position": ('<position name="s" joint="J1" kp="50"/>', "<position", "spring or damper"),
    "velocity": ('<velocity name="s" joint="J1" kv="5"/>', "<velocity", "spring or damper"),
    "general bias": (
        '<general name="s" joint="J1" biastype="affine" biasprm="0 -50 0"/>',
        "biastype='affine'",
        "bias",
    ),
    "general filter": ('<general name="s" joint="J1" dyntype="filter"/>', "dyntype", "activation"),
    "intvelocity": ('<intvelocity name="s" joint="J1" actrange="-1 1"/>', "<intvelocity", "spring"),
    "damper": ('<damper name="s" joint="J1" kv="1" ctrlrange="0 1"/>', "<damper", "damping"),
    "cylinder": ('<cylinder name="s" joint="J1"/>', "<cylinder", "activation"),
    "muscle": ('<muscle name="s" joint="J1"/>', "<muscle", "activation"),
    "adhesion": ('<adhesion name="s" body="fore" ctrlrange="0 1"/>', "<adhesion", "contacts"),
    "one-sided range": ('<motor name="s" joint="J1" ctrlrange="0 1"/>', "ctrlrange", "one sign"),
}
"""Case -> (shoulder actuator, what the message names, the reason it gives)."""


@pytest.mark.parametrize("case", sorted(REFUSED))
def test_an_actuator_the_toolkit_cannot_model_is_refused_with_the_reason(case, tmp_path):
    """Tendon, site, slider-crank and body transmissions, servos, biased or filtered
    general actuators, muscles and a range of one sign stop the load with an error naming
    the file, the actuator and the reason, and saying what to do instead."""
    shoulder, named, reason = REFUSED[case]
    text = ARM_TEXT.replace(SHOULDER, shoulder)
    text = text.replace(SITE, SITE + '<site name="c" pos="0.2 0 0"/>')
    text = text.replace("<actuator>", '<tendon><fixed name="t"><joint joint="J1" coef="1"/>'
                        "</fixed></tendon><actuator>")  # fmt: skip
    path = tmp_path / f"{case.replace(' ', '_')}.xml"
    path.write_text(text, encoding="utf-8")
    with pytest.raises(ModelError) as info:
        _load(path)
    message = str(info.value)
    assert str(path) in message and named in message and reason in message, message
    assert info.value.hint, "no fix offered"


def test_a_general_that_inherits_a_servo_from_its_class_is_refused(tmp_path):
    """A <general> of a class whose default is a <position> servo is a servo in MuJoCo
    (its bias comes from the class): refused, naming the class."""
    text = ARM_TEXT.replace(
        '<motor gear="10" ctrlrange="-3 3"/>',
        '<motor gear="10" ctrlrange="-3 3"/><default class="servo"><position kp="30"/></default>',
    ).replace(SHOULDER, '<general name="s" class="servo" joint="J1"/>')
    path = tmp_path / "servo_class.xml"
    path.write_text(text, encoding="utf-8")
    m = mujoco.MjModel.from_xml_path(str(path))
    assert m.actuator_biastype[0] == mujoco.mjtBias.mjBIAS_AFFINE  # MuJoCo: a servo indeed
    with pytest.raises(UnsupportedModelError, match="inherits a <position> servo from its class"):
        _load(path)


def test_actuator_classes_resolve_as_in_mujoco(tmp_path):
    """Gear, gain and ranges of actuators set by nested classes, a default <general> and a
    <motor> over a class's general gain equal MuJoCo's compiled actuators."""
    text = ARM_TEXT.replace(
        '<motor gear="10" ctrlrange="-3 3"/>',
        '<motor gear="10" ctrlrange="-3 3"/>'
        '<default class="strong"><general gear="7" gainprm="3" forcerange="-4 4"/>'
        '<default class="stronger"><general ctrlrange="-0.5 0.5"/></default></default>',
    )
    text = text.replace(SHOULDER, '<general name="s" class="stronger" joint="J1"/>')
    text = text.replace('<motor name="elbow" joint="J2" armature="0.0005"/>',
                        '<motor name="e" class="strong" joint="J2"/>')  # fmt: skip
    path = tmp_path / "classes.xml"
    path.write_text(text, encoding="utf-8")
    robot = _load(path)
    m = mujoco.MjModel.from_xml_path(str(path))
    h = m.actuator_gear[:, 0] * m.actuator_gainprm[:, 0]
    np.testing.assert_allclose(np.diag(robot.H), h, rtol=LIMIT_TOL)  # (motor: gain 1)
    saturated = mujoco_joint_force_limits(path)
    limits = TorqueLimits.of(robot)
    for col, joint in enumerate(limits.joints):
        assert limits.joint_torque[col] == pytest.approx(saturated[joint][1], rel=LIMIT_TOL)
