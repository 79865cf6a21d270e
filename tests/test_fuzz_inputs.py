"""Property-based tests of the input readers (URDF, passive-joint specs, waypoint CSV).

Valid inputs round-trip exactly; random or mutated inputs either load or raise one of the
toolkit's own errors (a :class:`PredictiveControlError` subclass), never anything else.
"""

from __future__ import annotations

import itertools
import math
import re
import warnings
from pathlib import Path

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from predictive_control.errors import (
    ActuationError,
    ModelWarning,
    PassiveJointError,
    PathError,
    PredictiveControlError,
)
from predictive_control.model.passive_joints import (
    PassiveJoint,
    parse_passive_spec,
    parse_urdf_xml,
    read_passive_joints,
)
from predictive_control.model.robot import load_robot
from predictive_control.task.path_files import read_path_csv

PLANAR_3DOF = Path(__file__).resolve().parent.parent / "robots" / "planar_3dof.urdf"
BASE = PLANAR_3DOF.read_text(encoding="utf-8")
JOINTS = ("A1", "A2", "A3")

# Without A3's dynamics and passive lines: no joint of the template is passive.
PLAIN = BASE.replace('    <dynamics damping="2" friction="0.0"/>\n', "").replace(
    '    <pc:passive stiffness="10" rest_position="0.0"/>\n', ""
)
assert "pc:passive" not in PLAIN and "<dynamics" not in PLAIN

FUZZ = settings(
    max_examples=60, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture]
)
"""Budget per property: the whole file runs in well under 30 s."""

finite_non_negative = st.floats(min_value=0.0, max_value=1e9, allow_nan=False)
finite = st.floats(min_value=-1e3, max_value=1e3, allow_nan=False)


@pytest.fixture(scope="module")
def fuzz_dir(tmp_path_factory) -> Path:
    """One directory for the files written by the properties (overwritten per example)."""
    return tmp_path_factory.mktemp("fuzz")


def _urdf_with_passive(passive: dict[str, PassiveJoint]) -> str:
    """The planar_3dof URDF with exactly ``passive`` marked in the file (numbers by repr)."""
    text = PLAIN
    for name, pj in passive.items():
        block = re.search(rf'<joint name="{name}".*?</joint>', text, re.S).group(0)
        extra = (
            f'  <dynamics damping="{pj.damping!r}"/>\n'
            f'    <pc:passive stiffness="{pj.stiffness!r}" '
            f'rest_position="{pj.rest_position!r}"/>\n  </joint>'
        )
        text = text.replace(block, block.replace("</joint>", extra))
    return text


@st.composite
def passive_sets(draw, min_size: int = 0, max_size: int = 3) -> dict[str, PassiveJoint]:
    """A random subset of the joints with finite k >= 0, c >= 0 and q_rest."""
    names = draw(
        st.lists(st.sampled_from(JOINTS), unique=True, min_size=min_size, max_size=max_size)
    )
    return {
        n: PassiveJoint(n, draw(finite_non_negative), draw(finite_non_negative), draw(finite))
        for n in sorted(names)
    }


# --- (a) passive joints written into the URDF come back unchanged ---------------------


@FUZZ
@given(passive=passive_sets())
def test_passive_joints_round_trip_through_parser(passive):
    """read_passive_joints returns exactly the k, c, q_rest written into the file."""
    root = parse_urdf_xml(_urdf_with_passive(passive))
    assert read_passive_joints(root) == passive


@FUZZ
@given(passive=passive_sets(max_size=2))
def test_passive_joints_round_trip_through_load_robot(fuzz_dir, passive):
    """load_robot keeps the file's k, c, q_rest and makes the other joints actuated."""
    file = fuzz_dir / "a.urdf"
    file.write_text(_urdf_with_passive(passive), encoding="utf-8")
    robot = load_robot(file, load_visuals=False)
    assert robot.passive_joints == tuple(passive[n] for n in sorted(passive))
    passive_idx = [JOINTS.index(n) for n in sorted(passive)]
    assert robot.passive_v.tolist() == passive_idx
    assert robot.H.shape == (3, 3 - len(passive))
    # The torque at q = q_rest + 1, v = 1 shows k and c per joint: -k - c (0 if actuated).
    q = robot.neutral() + 1.0
    expected = np.zeros(3)
    for n, pj in passive.items():
        expected[JOINTS.index(n)] = -pj.stiffness - pj.damping
    # -k (q - q_rest) - c v with q - q_rest = 1 computed from q_rest + 1: 1 ulp of q
    np.testing.assert_allclose(robot.passive_torque(q, np.ones(3)), expected, rtol=1e-12)


@FUZZ
@given(passive=passive_sets(min_size=3))
def test_all_passive_in_file_is_actuation_error(fuzz_dir, passive):
    """Any numbers with every joint passive raise ActuationError, never load."""
    file = fuzz_dir / "all.urdf"
    file.write_text(_urdf_with_passive(passive), encoding="utf-8")
    with pytest.raises(ActuationError):
        load_robot(file, load_visuals=False)


# --- (b) passive-joint specifications round-trip ----------------------------------------

joint_names = st.text(
    alphabet=st.characters(blacklist_characters=":", blacklist_categories=("Cs",)),
    min_size=1,
    max_size=12,
).filter(lambda s: not any(ch.isspace() for ch in s))
blanks = st.sampled_from(["", " ", "  ", "\t"])


@FUZZ
@given(
    name=joint_names,
    k=finite_non_negative,
    c=finite_non_negative,
    q_rest=st.none() | finite,
    pad=st.lists(blanks, min_size=8, max_size=8),
)
def test_passive_spec_round_trips(name, k, c, q_rest, pad):
    """JOINT:K:C[:Q_REST] written with repr (and blanks around fields) parses back exactly."""
    fields = [repr(k), repr(c)] + ([] if q_rest is None else [repr(q_rest)])
    body = ":".join(f"{pad[2 * i]}{f}{pad[2 * i + 1]}" for i, f in enumerate(fields))
    spec = f"{pad[6]}{name}{pad[7]}:{body}"
    expected = PassiveJoint(name, k, c, 0.0 if q_rest is None else q_rest)
    assert parse_passive_spec(spec) == expected


@FUZZ
@given(spec=st.text(max_size=40))
def test_random_passive_spec_is_valid_or_passive_joint_error(spec):
    """Any text given as --passive parses to a valid PassiveJoint or raises PassiveJointError."""
    try:
        pj = parse_passive_spec(spec)
    except PassiveJointError:
        return
    assert pj.stiffness >= 0 and pj.damping >= 0 and math.isfinite(pj.rest_position)


# --- (c) random and mutated URDF text ---------------------------------------------------

ATTRIBUTE = re.compile(r'="([^"]*)"')
ELEMENT = re.compile(r"<(\w+)[^<>]*/>|<(\w+)[^<>]*>.*?</\2>", re.S)
JOINT_END = re.compile(r"</joint>")
odd_values = st.sampled_from(
    [
        "",
        "nan",
        "inf",
        "-1",
        "1e999",
        "abc",
        "0 0",
        "1 2 3 4",
        "-0",
        "fixed",
        "floating",
        "continuous",
        "prismatic",
        "planar",
        "A1",
        "A3",
        "tcp",
        "package://x/y.stl",
        "&amp;",
    ]
)
attribute_values = (
    odd_values
    | st.floats().map(repr)
    | st.text(
        alphabet=st.characters(blacklist_characters='"<&', blacklist_categories=("Cs", "Cc")),
        max_size=8,
    )
)
passive_elements = st.builds(
    lambda attrs: "<pc:passive " + " ".join(f'{k}="{v}"' for k, v in attrs.items()) + "/>",
    st.dictionaries(st.sampled_from(["stiffness", "rest_position", "damping"]), attribute_values),
)


@st.composite
def mutated_urdf(draw) -> str:
    """planar_3dof (with a passive A3) after 1-4 random edits.

    Most edits keep the XML well-formed (attribute values, removed, duplicated or added
    elements) so that the URDF and passive-joint rules are reached; some insert or delete
    raw characters.
    """
    text = BASE
    kinds = ["chars", "attribute", "attribute", "drop", "duplicate", "passive"]
    for _ in range(draw(st.integers(1, 4))):
        kind = draw(st.sampled_from(kinds))
        if kind == "chars":
            at = draw(st.integers(0, len(text)))
            cut = draw(st.integers(0, 20))
            piece = draw(st.text(max_size=6) | st.sampled_from(["<", ">", '"', "</joint>"]))
            text = text[:at] + piece + text[at + cut :]
        elif kind == "attribute":
            spans = [m.span(1) for m in ATTRIBUTE.finditer(text)]
            if spans:
                start, end = draw(st.sampled_from(spans))
                text = text[:start] + draw(attribute_values) + text[end:]
        elif kind in ("drop", "duplicate"):
            spans = [m.span() for m in ELEMENT.finditer(text) if "robot" not in m.groups()]
            if spans:
                start, end = draw(st.sampled_from(spans))
                keep = text[start:end] * 2 if kind == "duplicate" else ""
                text = text[:start] + keep + text[end:]
        else:
            spans = [m.start() for m in JOINT_END.finditer(text)]
            if spans:
                at = draw(st.sampled_from(spans))
                text = text[:at] + draw(passive_elements) + text[at:]
    return text


def _parse_or_toolkit_error(text: str) -> None:
    try:
        read_passive_joints(parse_urdf_xml(text, "fuzz.urdf"), "fuzz.urdf")
    except PredictiveControlError:
        pass


@FUZZ
@given(text=st.text(max_size=200) | st.text(alphabet="<>/=\"' robtjin:pcasve", max_size=200))
def test_random_text_parses_or_raises_toolkit_error(text):
    """Random text given to parse_urdf_xml + read_passive_joints raises only toolkit errors."""
    _parse_or_toolkit_error(text)


@FUZZ
@given(text=mutated_urdf())
def test_mutated_urdf_parses_or_raises_toolkit_error(text):
    """A mutated URDF given to parse_urdf_xml + read_passive_joints raises only toolkit errors."""
    _parse_or_toolkit_error(text)


@settings(FUZZ, max_examples=100)
@given(text=mutated_urdf())
def test_mutated_urdf_loads_or_raises_toolkit_error(fuzz_dir, text):
    """load_robot on a mutated URDF file returns a Robot or raises a toolkit error."""
    file = fuzz_dir / "c.urdf"
    file.write_text(text, encoding="utf-8")
    try:
        with warnings.catch_warnings():  # what is not modelled is named in a ModelWarning
            warnings.simplefilter("ignore", ModelWarning)
            robot = load_robot(file)
    except PredictiveControlError:
        return
    assert robot.n_actuators >= 1
    assert robot.H.shape == (robot.nv, robot.n_actuators)


# --- (d) waypoint CSV files ------------------------------------------------------------

header_names = st.sampled_from(["t", "x", "y", "z", "T", " x ", "w", "", "1.0", "time"])
cells = (
    st.floats(allow_nan=True, allow_infinity=True).map(repr)
    | st.integers(-5, 5).map(str)
    | st.sampled_from(["", " ", "nan", "inf", "-inf", "abc", "1e999", "0x1", "1_0", "+1"])
    | st.text(
        alphabet=st.characters(blacklist_characters=',"\r\n#', blacklist_categories=("Cs",)),
        max_size=6,
    )
)


def _expected_valid(table: list[list[str]]) -> bool:
    """Slow, obvious reference of the file rules (cells have no comma, quote, newline or #).

    ``table`` is the header followed by the data rows; blank lines are skipped.
    """
    lines = [line for line in table if ",".join(line).strip()]
    if not lines:
        return False
    names = [h.strip().lower() for h in lines[0]]
    rows = lines[1:]
    if sorted(names) not in (sorted("txy"), sorted("txyz")) or len(rows) < 2:
        return False
    times = []
    for row in rows:
        if len(row) != len(names):
            return False
        try:
            values = [float(c) for c in row]
        except ValueError:
            return False
        if not all(math.isfinite(v) for v in values):
            return False
        times.append(values[names.index("t")])
    return all(b > a for a, b in itertools.pairwise(times))


@st.composite
def csv_tables(draw) -> tuple[list[str], list[list[str]]]:
    if draw(st.booleans()):
        header = draw(st.permutations(draw(st.sampled_from([list("txy"), list("txyz")]))))
    else:
        header = draw(st.lists(header_names, min_size=1, max_size=5))
    width = len(header)
    n_rows = draw(st.integers(0, 5))
    rows = []
    for i in range(n_rows):
        if draw(st.integers(0, 3)) == 0:  # sometimes a random row
            rows.append(draw(st.lists(cells, min_size=1, max_size=6)))
        else:  # mostly a plausible row: increasing time, numbers
            row = [draw(st.floats(-10, 10).map(repr)) for _ in range(width)]
            if "t" in header:
                row[header.index("t")] = repr(float(i))
            rows.append(row)
    return header, rows


@FUZZ
@given(table=csv_tables(), comment=st.booleans())
def test_csv_tables_match_reference_rules(fuzz_dir, table, comment):
    """read_path_csv accepts a table iff the reference rules do; otherwise raises PathError."""
    header, rows = table
    lines = [",".join(header)] + [",".join(r) for r in rows]
    if comment:
        lines.insert(1, "# a comment")
    text = "\n".join(lines).strip("\n")
    file = fuzz_dir / "d.csv"
    file.write_text(text + "\n", encoding="utf-8")
    if _expected_valid([header, *rows]):
        path = read_path_csv(file)
        assert path.times_s.size == sum(1 for r in rows if ",".join(r).strip())
        assert np.all(np.diff(path.times_s) > 0)
    else:
        with pytest.raises(PathError) as info:
            read_path_csv(file)
        assert str(file) in str(info.value)


@FUZZ
@given(data=st.binary(max_size=200) | st.text(max_size=200).map(str.encode))
def test_random_csv_bytes_load_or_raise_path_error(fuzz_dir, data):
    """Any bytes as a waypoint file give a WaypointPath or raise PathError, nothing else."""
    file = fuzz_dir / "raw.csv"
    file.write_bytes(data)
    try:
        path = read_path_csv(file)
    except PathError:
        return
    assert path.times_s.size >= 2
