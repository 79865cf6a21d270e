"""Command-line values that begin with a minus sign: every option that takes one value
reads ``--option -1.5,...`` as ``--option=-1.5,...``, and a missing value is named with the
``--option=VALUE`` form. The options are enumerated from the parsers themselves."""

from __future__ import annotations

import argparse

import numpy as np
import pytest

from predictive_control.cli import build_parser, main
from predictive_control.cli.arguments import join_negative_values
from predictive_control.sim.result import SimulationResult

NEGATIVE_VALUE = {float: "-1.5e-3", int: "-3"}
"""A value of each option type that plain argparse takes for an option (``-1e-3`` is not a
plain negative number to it); any other type gets :data:`NEGATIVE_VECTOR`."""
NEGATIVE_VECTOR = "-1.5708,-1.5708,1.5708,-1.5708,-1.5708,0"
"""The home pose of MuJoCo Menagerie's UR5e: a vector whose first value is negative."""


def one_value_options() -> list[tuple[str, argparse.Action]]:
    """(subcommand, option) for every option of every subcommand that takes one value and
    has no fixed choices (a choice never begins with '-')."""
    parser = build_parser()
    sub = next(a for a in parser._actions if isinstance(a, argparse._SubParsersAction))
    out = []
    for command, subparser in sub.choices.items():
        for action in subparser._actions:
            if action.option_strings and action.nargs in (None, 1) and not action.choices:
                out.append((command, action))
    return out


OPTIONS = one_value_options()


def required_arguments(command: str, skip: argparse.Action) -> list[str]:
    """Placeholder values of the positionals and required options of ``command``."""
    parser = build_parser()
    sub = next(a for a in parser._actions if isinstance(a, argparse._SubParsersAction))
    out = [command]
    for action in sub.choices[command]._actions:
        if action is skip or action.dest == skip.dest:
            continue
        if not action.option_strings and action.nargs not in ("?", "*"):
            out.append("x")
        elif action.option_strings and action.required:
            out += [action.option_strings[-1], "x"]
    return out


def parse(argv: list[str]) -> dict:
    """The namespace argparse makes of ``argv`` after :func:`join_negative_values`."""
    parser = build_parser()
    return vars(parser.parse_args(join_negative_values(parser, argv)))


def test_the_enumeration_finds_the_vector_options():
    """The enumerated options include every vector option of track and the sweep's floats."""
    names = {(c, a.option_strings[-1]) for c, a in OPTIONS}
    for option in ("--q0", "--v0", "--center", "--start", "--end", "--passive", "--lock"):
        assert ("track", option) in names
    assert {("sweep", "--stable"), ("sweep", "--unstable"), ("benchmark", "--w-r")} <= names


@pytest.mark.parametrize(
    ("command", "action"), OPTIONS, ids=[f"{c} {a.option_strings[-1]}" for c, a in OPTIONS]
)
def test_a_negative_value_after_a_space_parses_as_the_equals_form(command, action):
    """``--option -1.5,...`` gives the namespace of ``--option=-1.5,...``, with the value."""
    option = action.option_strings[-1]
    value = NEGATIVE_VALUE.get(action.type, NEGATIVE_VECTOR)
    base = required_arguments(command, action)
    spaced = parse([*base, option, value])
    joined = parse([*base, f"{option}={value}"])
    assert spaced == joined
    converted = action.type(value) if action.type is not None else value
    expected = [converted] if isinstance(action, argparse._AppendAction) else converted
    assert spaced[action.dest] == expected


def test_a_unique_prefix_of_an_option_is_joined_as_argparse_reads_it():
    """``--cent -0.2,0.4`` (argparse's abbreviation of --center) parses as --center does."""
    assert parse(["track", "x", "--cent", "-0.2,0.4"])["center"] == "-0.2,0.4"


@pytest.mark.parametrize(
    ("argv", "option", "metavar"),
    [
        (["track", "planar_3dof", "--q0"], "--q0", "VALUE"),
        (["track", "planar_3dof", "--out", "-results"], "--out", "VALUE"),
        (["track", "planar_3dof", "--torque-limit", "--quiet"], "--torque-limit", "JOINT=N"),
    ],
)
def test_a_missing_value_is_named_with_the_equals_form(capsys, argv, option, metavar):
    """A value missing (or not a number and beginning with '-'): exit 2, one error line that
    shows ``--option=VALUE``."""
    with pytest.raises(SystemExit) as info:
        main(argv)
    assert info.value.code == 2
    err = capsys.readouterr().err
    (line,) = [x for x in err.splitlines() if "error:" in x]
    assert line == (
        f"predictive-control track: error: argument {option} needs a value; write "
        f"{option}={metavar}, which also takes a value that begins with '-'"
    )


def test_the_equals_form_the_message_offers_takes_a_value_beginning_with_minus():
    """``--out=-results``, the form the message offers, reads '-results' as the value."""
    assert str(parse(["track", "x", "--out=-results"])["out"]) == "-results"


def test_track_with_negative_first_values_runs_as_the_equals_form(tmp_path, capsys):
    """track with --q0, --v0, --center and a --passive rest position whose first (or last)
    value is negative, after a space, gives the very run of the ``=`` form."""
    values = {
        "--q0": "-0.3,2.6,0",  # the TCP at (-0.035, 0.658) m
        "--v0": "-0.01,0,0",
        "--center": "-0.135,0.658",  # the half circle starts at the TCP
        "--passive": "A3:10:2:-0.05",
    }
    common = ["track", "planar_3dof", "--radius", "0.1", "--path-duration", "2"]
    common += ["--hold", "0", "--no-plots", "--quiet"]
    spaced = [x for option, value in values.items() for x in (option, value)]
    joined = [f"{option}={value}" for option, value in values.items()]
    assert main([*common, *spaced, "--out", str(tmp_path / "spaced")]) == 0
    assert main([*common, *joined, "--out", str(tmp_path / "joined")]) == 0
    capsys.readouterr()
    a = SimulationResult.load(tmp_path / "spaced")
    b = SimulationResult.load(tmp_path / "joined")
    np.testing.assert_array_equal(a.q[0], [-0.3, 2.6, 0.0])
    np.testing.assert_array_equal(a.v[0], [-0.01, 0.0, 0.0])
    for name in ("q", "v", "tau", "desired"):
        np.testing.assert_array_equal(getattr(a, name), getattr(b, name))
