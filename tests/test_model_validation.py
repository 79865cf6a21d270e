"""Robot files that cannot describe a physical arm are refused at load, before any parser
can replace a value and before any computation; valid files of the ecosystem still load.

Bad files are made from the bundled ``planar_3dof`` URDF and MJCF by replacing one
attribute. The fuzz test's oracle (:func:`_expected_valid`) is written from the rules of
the URDF / MJCF specifications and physics, independently of the validator's code.
"""

from __future__ import annotations

import json
import math
import re
import warnings
from pathlib import Path

import numpy as np
import pytest

from predictive_control.cli import main
from predictive_control.errors import (
    ModelError,
    ModelWarning,
    PassiveJointError,
    SettingsError,
    URDFError,
)
from predictive_control.model.robot import load_robot
from predictive_control.sim.memory import check_result_memory, result_bytes

ROBOTS = Path(__file__).resolve().parent.parent / "robots"
URDF = (ROBOTS / "planar_3dof.urdf").read_text(encoding="utf-8")
MJCF = (ROBOTS / "planar_3dof_mjcf.xml").read_text(encoding="utf-8")
LINK2_INERTIA = '<inertia ixx="0.002" ixy="0" ixz="0" iyy="0.2" iyz="0" izz="0.2"/>'
LINK2_NO_PRODUCTS = LINK2_INERTIA.replace(' ixy="0" ixz="0"', "")
A2_AXIS = (
    '<axis xyz="0 0 1"/>\n    <limit lower="-3.1416" upper="3.1416" effort="0" velocity="20"/>'
)


def _write(tmp_path: Path, text: str, name: str = "robot.urdf") -> Path:
    path = tmp_path / name
    path.write_text(text, encoding="utf-8")
    return path


def _replace_nth(text: str, old: str, new: str, n: int = 0) -> str:
    """``text`` with the n-th occurrence of ``old`` replaced (it must exist)."""
    starts = [m.start() for m in re.finditer(re.escape(old), text)]
    assert len(starts) > n, f"{old!r} occurs {len(starts)} times"
    i = starts[n]
    return text[:i] + new + text[i + len(old) :]


def _load(path: Path):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", ModelWarning)
        return load_robot(path, load_visuals=False)


BAD_URDF = {
    "nan inertia": (LINK2_INERTIA, LINK2_INERTIA.replace('iyy="0.2"', 'iyy="nan"'), "link2", "iyy"),
    "negative mass": ('<mass value="6"/>', '<mass value="-6"/>', "link2", "negative"),
    "inf mass": ('<mass value="6"/>', '<mass value="inf"/>', "link2", "not finite"),
    "text mass": ('<mass value="6"/>', '<mass value="six"/>', "link2", "not a number"),
    "indefinite inertia": (
        LINK2_INERTIA,
        LINK2_INERTIA.replace('ixy="0"', 'ixy="0.1"'),
        "link2",
        "positive semidefinite",
    ),
    "triangle inequality": (
        LINK2_INERTIA,
        LINK2_INERTIA.replace('iyy="0.2"', 'iyy="0.05"'),
        "link2",
        "triangle inequality",
    ),
    "massless link with inertia": ('<mass value="6"/>', '<mass value="0"/>', "link2", "mass 0"),
    "zero axis": ('<axis xyz="0 0 1"/>', '<axis xyz="0 0 0"/>', "A2", "no direction"),
    "nan axis": ('<axis xyz="0 0 1"/>', '<axis xyz="0 nan 1"/>', "A2", "not finite"),
    "short axis": ('<axis xyz="0 0 1"/>', '<axis xyz="0 1"/>', "A2", "3 numbers"),
    "crossed limits": (A2_AXIS, A2_AXIS.replace('lower="-3.1416"', 'lower="4"'), "A2", "above"),
    "negative velocity limit": (
        A2_AXIS,
        A2_AXIS.replace('velocity="20"', 'velocity="-1"'),
        "A2",
        "negative",
    ),
    "nan effort limit": (A2_AXIS, A2_AXIS.replace('effort="0"', 'effort="nan"'), "A2", "effort"),
    "nan joint origin": (
        '<origin xyz="0.8 0 0" rpy="0 0 0"/>',
        '<origin xyz="0.8 0 0" rpy="0 nan 0"/>',
        "A2",
        "rpy",
    ),
    "negative friction": (
        '<dynamics damping="2" friction="0.0"/>',
        '<dynamics damping="2" friction="-0.5"/>',
        "A3",
        "friction",
    ),
    # The tree, which urdfdom (Pinocchio's parser) refuses with only a console line:
    "revolute joint without limit": (A2_AXIS, '<axis xyz="0 0 1"/>', "A2", "without <limit>"),
    "limit without velocity": (
        A2_AXIS,
        A2_AXIS.replace(' velocity="20"', ""),
        "A2",
        "without velocity",
    ),
    "unknown joint type": (
        '<joint name="A2" type="revolute">',
        '<joint name="A2" type="revolve">',
        "A2",
        "not a URDF joint type",
    ),
    "undefined child link": ('<child link="link2"/>', '<child link="link9"/>', "A2", "link9"),
    "two root links": (
        '<link name="base">',
        '<link name="stray"/>\n  <link name="base">',
        "stray",
        "2 root links",
    ),
    "joint name used twice": (
        '<joint name="A3" type="revolute">',
        '<joint name="A2" type="revolute">',
        "A2",
        "used twice",
    ),
    # Link and joint elements urdfdom drops with only a console line (Pinocchio then builds
    # the link as a point mass, or without its visuals):
    "inertial without inertia": (LINK2_INERTIA, "", "link2", "without <inertia>"),
    "inertia without products": (LINK2_INERTIA, LINK2_NO_PRODUCTS, "link2", "without ixy, ixz"),
    "mass without value": ('<mass value="6"/>', "<mass/>", "link2", "without value"),
    "box of two numbers": (
        '<box size="0.6 0.04 0.04"/>',
        '<box size="0.6 0.04"/>',
        "link2",
        "not 3 numbers",
    ),
    "cylinder without length": (
        '<cylinder radius="0.035" length="0.06"/>',
        '<cylinder radius="0.035"/>',
        "link1",
        "without length",
    ),
    "unknown geometry": ('<sphere radius="0.05"/>', '<cone radius="0.05"/>', "tip", "<cone>"),
    "visual without geometry": (
        '<geometry><box size="0.6 0.04 0.04"/></geometry>',
        "",
        "link2",
        "no <geometry>",
    ),
    "safety controller without k_velocity": (
        A2_AXIS,
        A2_AXIS + '\n    <safety_controller soft_lower_limit="-3" soft_upper_limit="3"/>',
        "A2",
        "without k_velocity",
    ),
    "two inertials": (
        LINK2_INERTIA,
        LINK2_INERTIA + '</inertial><inertial><mass value="1"/>' + LINK2_INERTIA,
        "link2",
        "2 <inertial> elements",
    ),
    "two limits": (A2_AXIS, A2_AXIS + '\n    <limit effort="5" velocity="1"/>', "A2", "2 <limit>"),
    "calibration not a number": (
        A2_AXIS,
        A2_AXIS + '\n    <calibration rising="zero"/>',
        "A2",
        "rising='zero' is not a number",
    ),
    "mimic without joint": (A2_AXIS, A2_AXIS + '\n    <mimic multiplier="2"/>', "A2", "no joint"),
}
"""name -> (old, new, the element the message names, a word of the message). The A2 edits
hit A2's elements (the second axis / limit / origin of the file), the link2 edits link2."""


def _bad_urdf(name: str) -> str:
    old, new, element, _ = BAD_URDF[name]
    n = 1 if element == "A2" and URDF.count(old) > 1 else 0  # A1's first; link2's first
    return _replace_nth(URDF, old, new, n)


@pytest.mark.parametrize("name", sorted(BAD_URDF))
def test_invalid_urdf_is_refused_naming_the_file_and_the_element(tmp_path, name):
    """Each invalid value is a ModelError whose message names the file, the link or joint,
    the offending value or rule, and a fix (in parentheses)."""
    _, _, element, word = BAD_URDF[name]
    path = _write(tmp_path, _bad_urdf(name))
    with pytest.raises(ModelError) as info:
        _load(path)
    text = str(info.value)
    assert str(path) in text and f"'{element}'" in text and word in text, text
    assert info.value.hint, text


def test_what_pinocchio_would_build_from_the_refused_link_elements(tmp_path):
    """Why those link elements are refused rather than passed on: Pinocchio builds the file
    without <inertia> with link2 a point mass (its rotational inertia zero, the mass kept),
    and the file with one broken <box> without any of link2's visuals; the intact file has
    both."""
    import pinocchio as pin

    def link2(text):
        model = pin.buildModelFromXML(text)
        visuals = pin.buildGeomFromUrdfString(model, text, pin.VISUAL)
        inertia = model.inertias[model.getJointId("A2")]
        names = [o.name for o in visuals.geometryObjects if o.name.startswith("link2_")]
        return inertia.mass, np.abs(inertia.inertia).max(), names

    assert link2(URDF) == (6.0, 0.2, ["link2_0", "link2_1"])
    assert link2(_bad_urdf("inertial without inertia"))[:2] == (6.0, 0.0)
    assert link2(_bad_urdf("box of two numbers"))[2] == []


@pytest.mark.parametrize("name", ["nan inertia", "negative mass", "crossed limits"])
def test_command_line_refuses_an_invalid_file_before_the_run(tmp_path, capsys, name):
    """From the command line: exit code 3, one line naming the file and the element, no
    traceback, and nothing written to --out."""
    path = _write(tmp_path, _bad_urdf(name))
    out = tmp_path / "run"
    code = main(["track", str(path), "--quiet", "--no-plots", "--out", str(out)])
    err = capsys.readouterr().err
    lines = [line for line in err.splitlines() if line.strip()]
    assert code == 3, err
    assert len(lines) == 1 and "Traceback" not in err
    assert str(path) in lines[0] and f"'{BAD_URDF[name][2]}'" in lines[0]
    assert not out.exists()


def test_nan_inertia_is_not_replaced_by_zero(tmp_path):
    """The value Pinocchio's URDF parser would turn into 0 is refused, not built."""
    path = _write(tmp_path, _bad_urdf("nan inertia"))
    with pytest.raises(ModelError, match="not finite"):
        _load(path)


BAD_MJCF = {
    "nan mass": ('mass="6" diaginertia="0.002 0.2 0.2"', 'mass="nan" diaginertia="0.002 0.2 0.2"',
                 "link2", ModelError),
    "negative mass": ('mass="6" diaginertia="0.002 0.2 0.2"',
                      'mass="-6" diaginertia="0.002 0.2 0.2"', "link2", ModelError),
    "triangle inequality": ('mass="6" diaginertia="0.002 0.2 0.2"',
                            'mass="6" diaginertia="0.002 0.05 0.2"', "link2", ModelError),
    "zero default axis": ('<joint type="hinge" axis="0 0 1"/>',
                          '<joint type="hinge" axis="0 0 0"/>', "main", ModelError),
    "negative stiffness": ('stiffness="10"', 'stiffness="-10"', "spring1", ModelError),
    "nan damping": ('damping="2"', 'damping="nan"', "spring1", ModelError),
    "named joint's stiffness": ('<joint name="A2"/>', '<joint name="A2" stiffness="-1"/>', "A2",
                                PassiveJointError),
    "crossed range": ('<joint name="A2"/>', '<joint name="A2" range="1 -1"/>', "A2", ModelError),
    "unknown joint type": ('<joint name="A3"/>', '<joint name="A3" type="hinje"/>',
                           "not an MJCF joint type", URDFError),
    "joint name used twice": ('<joint name="A2"/>', '<joint name="A1"/>', "used twice", URDFError),
    "actuator on no joint": ('joint="A2"/>', 'joint="A9"/>', "A1, A2, A3", URDFError),
    "inertial without mass": ('mass="6" diaginertia="0.002 0.2 0.2"',
                              'diaginertia="0.002 0.2 0.2"', "without mass", ModelError),
    "two inertials": ('<inertial pos="0.3 0 0" mass="6" diaginertia="0.002 0.2 0.2"/>',
                      '<inertial pos="0.3 0 0" mass="6" diaginertia="0.002 0.2 0.2"/>'
                      '<inertial mass="1" diaginertia="1 1 1"/>', "link2", ModelError),
}  # fmt: skip
"""name -> (old, new, the element (or the fix) the message names, the error class)."""


@pytest.mark.parametrize("name", sorted(BAD_MJCF))
def test_invalid_mjcf_is_refused_naming_the_file_and_the_element(tmp_path, name):
    """MJCF inertials, joints and their defaults are checked like URDF's."""
    old, new, element, error = BAD_MJCF[name]
    path = _write(tmp_path, _replace_nth(MJCF, old, new), "robot.xml")
    with pytest.raises(error) as info:
        _load(path)
    assert str(path) in str(info.value) and element in str(info.value), str(info.value)


def test_an_inconsistent_inertia_on_a_link_welded_to_the_world_is_a_note(tmp_path):
    """The base link does not move: its indefinite inertia cannot enter the dynamics, so
    the file loads and the note names the link (as example-robot-data's TIAGo antenna)."""
    base = '<link name="base">'
    bad = (
        '<link name="base"><inertial><mass value="0.1"/>'
        '<inertia ixx="1e-4" ixy="2e-4" ixz="0" iyy="1e-4" iyz="0" izz="1e-4"/></inertial>'
    )
    path = _write(tmp_path, URDF.replace(base, bad, 1))
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        robot = load_robot(path, load_visuals=False)
    notes = " ".join(robot.notes)
    assert "link 'base'" in notes and "welded to the world" in notes
    assert any("link 'base'" in str(w.message) for w in caught)


def test_equal_limits_are_read_as_no_range_with_a_note(tmp_path):
    """lower == upper (exporters' way of writing no limit) loads, with a note naming the
    joint; the dynamics are those of the file without the limit."""
    text = _replace_nth(URDF, 'lower="-3.1416" upper="3.1416"', 'lower="0" upper="0"', 1)
    robot = _load(_write(tmp_path, text))
    assert any("joint 'A2'" in n and "no position range" in n for n in robot.notes)


ECOSYSTEM_ARMS = [
    "ur3", "ur5", "ur10", "panda", "kinova", "talos_arm", "talos_left_arm", "tiago",
    "finger_edu", "xarm7", "z1", "so101", "double_pendulum", "double_pendulum_continuous",
    "planar_3dof", "planar_3dof_mjcf", "planar_4dof",
]  # fmt: skip
"""Fixed-base robots of example-robot-data (by file stem and by its loaders' names) and the
bundled ones: each loads (the validation refuses none of them)."""


@pytest.mark.parametrize("name", ECOSYSTEM_ARMS)
def test_ecosystem_arms_load_by_name(name):
    """Each loads with a movable joint and finite, positive-definite joint-space inertia."""
    robot = _load(name)
    assert robot.nv > 0
    import pinocchio as pin

    M = pin.crba(robot.model, robot.model.createData(), robot.neutral())
    M = np.triu(M) + np.triu(M, 1).T
    assert np.all(np.isfinite(M)) and np.linalg.eigvalsh(M)[0] > 0


def test_a_misspelt_robot_name_gets_the_nearest_names(capsys, tmp_path):
    """``track pandaa``: exit 3, one line that says 'did you mean panda'."""
    code = main(["track", "pandaa", "--quiet", "--out", str(tmp_path / "run")])
    err = capsys.readouterr().err
    assert code == 3 and "did you mean panda" in err and len(err.strip().splitlines()) == 1


# --- the memory a run keeps ------------------------------------------------------------


def test_a_run_too_long_for_memory_is_refused_with_the_longest_that_fits(capsys, tmp_path):
    """``--hold 1e6`` (1e9 samples at 1 ms) is refused before anything is allocated: exit
    5, one line with the estimate and the longest duration that fits; no --out written."""
    out = tmp_path / "run"
    code = main(["track", "planar_3dof", "--hold", "1e6", "--quiet", "--out", str(out)])
    err = capsys.readouterr().err
    assert code == 5 and "GiB" in err and "longest run that fits" in err, err
    assert len(err.strip().splitlines()) == 1 and not out.exists()


def test_the_longest_duration_given_fits_and_a_longer_one_does_not():
    """The duration the message offers passes the same check; 10 % more does not (a 3-DoF
    arm, 2 outputs, a budget of 1 GiB available)."""
    available = 2**30
    with pytest.raises(SettingsError) as info:
        check_result_memory(1e6, 1e-3, 3, 3, 2, 2, available=available)
    longest = float(re.search(r"about (\d+) s", str(info.value)).group(1))
    check_result_memory(longest, 1e-3, 3, 3, 2, 2, available=available)
    with pytest.raises(SettingsError):
        check_result_memory(1.1 * longest, 1e-3, 3, 3, 2, 2, available=available)
    # the estimate counts every logged series: 1 + 2 (q, q', q'', tau, TCP) + 2 (reference)
    assert result_bytes(999, 3, 3, 2, 2) == 8 * 1000 * (1 + 2 * (3 + 6 + 2 + 3) + 4)


# --- the start given one value per joint -------------------------------------------------


def test_q0_takes_one_angle_per_joint_on_a_robot_with_continuous_joints():
    """double_pendulum_continuous (nq = 4, nv = 2): q0 with 2 angles is the configuration
    of (cos, sin) pairs; 3 values are refused with the joints named in order."""
    robot = _load("double_pendulum_continuous")
    assert (robot.model.nq, robot.model.nv) == (4, 2)
    q = robot.configuration([0.3, -1.2])
    assert np.allclose(q, [math.cos(0.3), math.sin(0.3), math.cos(-1.2), math.sin(-1.2)])
    assert np.allclose(robot.configuration(q), q)  # Pinocchio's configuration as it is
    with pytest.raises(SettingsError, match="2 finite values, one per joint") as info:
        robot.configuration([0.1, 0.2, 0.3])
    assert "joint1, joint2" in str(info.value) and "continuous" in str(info.value)


# --- fuzz: mutated robot files ------------------------------------------------------------

FUZZ_MUTATIONS = 1200
"""Mutations of the fuzz test (the issue's floor: 1000)."""
FUZZ_VALUES = ["nan", "inf", "-inf", "-1", "0", "abc", "", "1e-3", "2.5", "0.2", "1e300"]


def _targets() -> list[tuple[str, str, str, int]]:
    """(element text, attribute, kind, occurrence) for every number of the URDF that the
    dynamics depend on."""
    targets = []
    for i in range(URDF.count("<mass ")):
        targets.append(("<mass ", "value", "mass", i))
    for i in range(URDF.count("<inertia ")):
        for a in ("ixx", "ixy", "ixz", "iyy", "iyz", "izz"):
            targets.append(("<inertia ", a, "inertia", i))
    for i in range(URDF.count("<axis ")):
        targets.append(("<axis ", "xyz", "axis", i))
    for i in range(URDF.count("<limit ")):
        for a in ("lower", "upper", "effort", "velocity"):
            targets.append(("<limit ", a, a, i))
    targets += [("<dynamics ", "damping", "coefficient", 0), ("<pc:passive ", "stiffness",
                "coefficient", 0), ("<pc:passive ", "rest_position", "real", 0)]  # fmt: skip
    return targets


def _element(text: str, start: str, n: int) -> tuple[int, int]:
    """(begin, end) of the n-th element that starts with ``start``."""
    i = [m.start() for m in re.finditer(re.escape(start), text)][n]
    return i, text.index(">", i) + 1


def _attrs(element: str) -> dict[str, str]:
    return dict(re.findall(r'(\w+)="([^"]*)"', element))


def _floats(raw: str) -> list[float] | None:
    try:
        return [float(x) for x in raw.split()]
    except ValueError:
        return None


def _expected_valid(text: str, start: str, n: int, kind: str) -> bool:
    """The oracle: whether the mutated element is physically valid, from the rules of the
    specification (finite numbers; mass >= 0 and a massless link has no inertia; inertia
    PSD with I1 + I2 >= I3; axis of 3 numbers not all 0; lower <= upper; effort, velocity
    and coefficients >= 0)."""
    begin, end = _element(text, start, n)
    attrs = _attrs(text[begin:end])
    values = {k: _floats(v) for k, v in attrs.items()}
    if any(v is None or len(v) == 0 or not all(map(math.isfinite, v)) for v in values.values()):
        return False
    if kind == "axis":
        return len(values["xyz"]) == 3 and any(values["xyz"])
    if any(len(v) != 1 for v in values.values()):
        return False
    x = {k: v[0] for k, v in values.items()}
    if kind in ("mass", "inertia"):
        inertial = text.rfind("<inertial>", 0, begin)
        block = text[inertial : text.index("</inertial>", inertial)]
        mass = _floats(_attrs(block[block.index("<mass ") :].split(">")[0])["value"])[0]
        i = {k: _floats(v)[0] for k, v in _attrs(block[block.index("<inertia ") :]).items()}
        matrix = np.array([[i["ixx"], i["ixy"], i["ixz"]], [i["ixy"], i["iyy"], i["iyz"]],
                           [i["ixz"], i["iyz"], i["izz"]]])  # fmt: skip
        if mass < 0 or (mass == 0 and np.any(matrix)):
            return False
        moments = np.sort(np.linalg.eigvalsh(matrix))
        slack = 1e-6 * np.trace(np.abs(matrix)) + 1e-15
        return bool(moments[0] >= -slack and moments[0] + moments[1] >= moments[2] - slack)
    if kind in ("lower", "upper", "effort", "velocity"):
        return x["lower"] <= x["upper"] and x["effort"] >= 0 and x["velocity"] >= 0
    if kind == "coefficient":
        return x.get("damping", x.get("stiffness")) >= 0
    return True


def test_mutated_robot_files_are_refused_exactly_when_invalid(tmp_path):
    """1200 files, each with one number of the URDF replaced (NaN, inf, negative, zero,
    text, empty, tiny, huge or ordinary): every one either loads (and the oracle calls it
    valid, and its model's inertias and limits are finite) or raises a ModelError with the
    file in the message (and the oracle calls it invalid); never another exception."""
    rng = np.random.default_rng(21)
    targets = _targets()
    counts = {"refused": 0, "loaded": 0}
    for k in range(FUZZ_MUTATIONS):
        start, attribute, kind, n = targets[rng.integers(len(targets))]
        value = FUZZ_VALUES[rng.integers(len(FUZZ_VALUES))]
        if kind == "axis":
            value = " ".join(FUZZ_VALUES[j] for j in rng.integers(len(FUZZ_VALUES), size=3))
        begin, end = _element(URDF, start, n)
        element = re.sub(rf'{attribute}="[^"]*"', f'{attribute}="{value}"', URDF[begin:end])
        text = URDF[:begin] + element + URDF[end:]
        valid = _expected_valid(text, start, n, kind)
        path = _write(tmp_path, text, f"m{k % 7}.urdf")
        try:
            robot = _load(path)
        except ModelError as exc:
            assert not valid, f"valid file refused ({start}{attribute}={value!r}): {exc}"
            assert str(path) in str(exc)
            counts["refused"] += 1
            continue
        assert valid, f"invalid value accepted: {start}{attribute}={value!r}"
        masses = [robot.model.inertias[j].mass for j in range(robot.model.njoints)]
        assert np.all(np.isfinite(masses)) and min(masses) >= 0
        counts["loaded"] += 1
    assert min(counts.values()) > 100, counts  # both outcomes exercised
    (tmp_path / "counts.json").write_text(json.dumps(counts))


def test_an_inertia_near_the_largest_double_is_judged_without_overflow(tmp_path):
    """ixx = 9e307 kg m^2 (a value a fuzzer found): the triangle inequality is checked on
    the inertia scaled to unit size, so the file is refused with a ModelError naming the
    link, not by an overflow warning (warnings are errors in this suite)."""
    text = _replace_nth(URDF, 'ixx="0.0045"', 'ixx="8.98846567431158e+307"')
    with pytest.raises(ModelError, match=r"link1.*triangle inequality"):
        _load(_write(tmp_path, text))
