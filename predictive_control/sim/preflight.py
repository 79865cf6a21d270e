"""Checks of output paths before a run: fail in a second, not after the simulation.

:func:`check_writable_dir` and :func:`check_writable_file` create a temporary file where the
results will go and remove it again, so a read-only directory, a missing permission or a
path that is a file is an :class:`~predictive_control.errors.OutputError` (exit code 8)
before anything is computed. Nothing is left behind: a directory that does not exist yet
is tested through its nearest existing parent and created only when results are written.
"""

from __future__ import annotations

import os
import tempfile
from pathlib import Path

from ..errors import OutputError


def _nearest_existing(path: Path) -> Path:
    p = path.absolute()
    while not p.exists() and p != p.parent:
        p = p.parent
    return p


def _probe(directory: Path, shown: str, option: str) -> None:
    """Create and remove a temporary file in an existing ``directory``."""
    if not directory.is_dir():
        raise OutputError(shown, f"{directory} is not a directory", f"choose another {option}")
    try:
        fd, tmp = tempfile.mkstemp(dir=directory, prefix=".predictive-control-", suffix=".tmp")
    except OSError as exc:
        raise OutputError(
            shown, f"cannot write there ({exc.strerror or exc})", f"choose another {option}"
        ) from None
    os.close(fd)
    os.unlink(tmp)


def check_writable_dir(path: str | os.PathLike[str] | None, option: str = "--out") -> None:
    """Refuse an output directory that cannot be created or written.

    Raises:
        OutputError: ``path`` is a file, or no file can be created in it (or in the
            nearest existing parent from which it would be created).
    """
    if path is None:
        return
    out = Path(path)
    if out.exists() and not out.is_dir():
        raise OutputError(str(out), "exists and is not a directory", f"choose another {option}")
    _probe(_nearest_existing(out), str(out), option)


def check_writable_file(path: str | os.PathLike[str] | None, option: str = "--html") -> None:
    """Refuse an output file that cannot be written (a directory, or no permission).

    Raises:
        OutputError: With the path, the reason and the option to change.
    """
    if path is None:
        return
    out = Path(path)
    if out.is_dir():
        raise OutputError(str(out), "is a directory, not a file", f"give a file name to {option}")
    if out.exists() and not os.access(out, os.W_OK):
        raise OutputError(str(out), "exists and is not writable", f"choose another {option}")
    _probe(_nearest_existing(out.parent), str(out), option)


__all__ = ["check_writable_dir", "check_writable_file"]
