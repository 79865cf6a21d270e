"""Command-line values that begin with a minus sign, and the message of a missing value.

argparse reads a token that begins with ``-`` as an option unless it is a plain negative
number: ``--q0 -1.57,0,0`` or ``--stable -1e-3`` would end with "expected one argument".
:func:`join_negative_values` rewrites ``--option VALUE`` as ``--option=VALUE`` when the
option takes one value and VALUE looks like a number or a list of numbers. The options
come from the parser itself, so an option added later is covered without a list to keep.
"""

from __future__ import annotations

import argparse
import re
from collections.abc import Sequence

NUMBER_LIKE = re.compile(r"-(\d|\.\d|inf|nan)", re.IGNORECASE)
"""A token that begins as a negative number does: ``-1.5,2``, ``-.5``, ``-1e-3``, ``-inf``."""

_MISSING = re.compile(r"argument (\S+): expected one argument")


class Parser(argparse.ArgumentParser):
    """An ArgumentParser whose message for a missing value shows the ``--option=VALUE``
    form (its subcommands' parsers are of this class too)."""

    def error(self, message: str):
        match = _MISSING.match(message)
        if match is not None:
            option = match.group(1).split("/")[-1]
            action = self._option_string_actions.get(option)
            value = (action.metavar if action is not None else None) or "VALUE"
            message = (
                f"argument {match.group(1)} needs a value; write {option}={value}, "
                "which also takes a value that begins with '-'"
            )
        super().error(message)


def join_negative_values(parser: argparse.ArgumentParser, argv: Sequence[str]) -> list[str]:
    """``argv`` with every ``--option VALUE`` whose VALUE looks like a negative number
    (:data:`NUMBER_LIKE`) joined into ``--option=VALUE``, for each option of ``parser``
    (or of the subcommand named in ``argv``) that takes one value.

    Args:
        parser: The parser that will read ``argv`` (with or without subcommands).
        argv: The command-line arguments after the program name.

    Returns:
        The arguments argparse reads as the user meant them; everything after ``--`` is
        left alone.
    """
    out: list[str] = []
    current = parser
    tokens = list(argv)
    i = 0
    while i < len(tokens):
        token = tokens[i]
        if token == "--":
            return out + tokens[i:]
        current = _subcommand(current, token) or current
        option = _one_value_option(current, token)
        if option is not None and i + 1 < len(tokens) and NUMBER_LIKE.match(tokens[i + 1]):
            out.append(f"{token}={tokens[i + 1]}")
            i += 2
            continue
        out.append(token)
        i += 1
    return out


def _subcommand(parser: argparse.ArgumentParser, token: str) -> argparse.ArgumentParser | None:
    """The parser of subcommand ``token`` of ``parser``, or None."""
    for action in parser._actions:
        if isinstance(action, argparse._SubParsersAction) and token in action.choices:
            return action.choices[token]
    return None


def _one_value_option(parser: argparse.ArgumentParser, token: str) -> argparse.Action | None:
    """The option ``token`` names (in full or by a unique prefix, as argparse reads it) if
    it takes exactly one value, else None."""
    if not token.startswith("-") or "=" in token:
        return None
    actions = parser._option_string_actions
    action = actions.get(token)
    if action is None and parser.allow_abbrev and token.startswith("--"):
        matches = {actions[s] for s in actions if s.startswith(token)}
        action = matches.pop() if len(matches) == 1 else None
    if action is None or action.nargs not in (None, 1):
        return None
    return action
