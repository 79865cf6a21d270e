"""Where robots come from: a URDF path, a bundled robot, or ``example-robot-data``.

Bundled robots live in the top-level ``robots/`` folder, installed as the package
``predictive_control.robots``; ``example-robot-data`` (6.x) ships URDF files only, under
``cmeel.prefix/share/example-robot-data/robots/<robot>_description/urdf``.
"""

from __future__ import annotations

import os
import re
import sys
from functools import lru_cache
from importlib import metadata, resources
from pathlib import Path

from ..errors import URDFError

ERD_ALIASES = {"ur3": "ur3_robot", "ur5": "ur5_robot", "ur10": "ur10_robot"}
"""Short names for example-robot-data files whose stem is not the robot's name."""


def bundled_dir() -> Path:
    """Directory of the bundled robots (``robots/`` in the source tree)."""
    try:
        return Path(str(resources.files("predictive_control.robots")))
    except ModuleNotFoundError:  # running from a source tree without installation
        return Path(__file__).resolve().parents[2] / "robots"


def bundled_robots() -> dict[str, Path]:
    """Bundled robot names and their URDF or MJCF (``.xml``) files."""
    files = [*bundled_dir().glob("*.urdf"), *bundled_dir().glob("*.xml")]
    return {p.stem: p for p in sorted(files)}


@lru_cache(maxsize=1)
def erd_share_dir() -> Path | None:
    """The ``share`` directory of example-robot-data (holds ``example-robot-data/robots``)."""
    candidates = []
    try:
        dist = metadata.distribution("example-robot-data")
        candidates.append(Path(str(dist.locate_file("cmeel.prefix/share"))))
    except metadata.PackageNotFoundError:
        pass
    candidates += [Path(p) / "cmeel.prefix" / "share" for p in sys.path if p]
    candidates += [Path(sys.prefix) / "share"]
    for c in candidates:
        if (c / "example-robot-data" / "robots").is_dir():
            return c
    return None


@lru_cache(maxsize=1)
def erd_robots() -> dict[str, Path]:
    """example-robot-data robot names and their URDF files."""
    share = erd_share_dir()
    if share is None:
        return {}
    files = sorted((share / "example-robot-data" / "robots").glob("*/urdf/*.urdf"))
    found = {p.stem: p for p in files}
    for alias, stem in ERD_ALIASES.items():
        if stem in found:
            found.setdefault(alias, found[stem])
    return found


def resolve(source: str | os.PathLike[str]) -> tuple[Path, list[str]]:
    """Turn a robot source into a URDF path and extra ``package://`` directories.

    Raises:
        URDFError: The source is neither an existing file nor a known robot name.
    """
    text = os.fspath(source)
    path = Path(text)
    looks_like_path = path.suffix.lower() in (".urdf", ".xml") or os.sep in text
    if path.exists() or looks_like_path:
        return path, []
    if text in bundled_robots():
        return bundled_robots()[text], []
    erd = erd_robots()
    if text in erd:
        share = erd_share_dir()
        return erd[text], [str(share)] if share else []
    names = ", ".join(sorted(bundled_robots()))
    erd_names = ", ".join(sorted(n for n in erd if "_" not in n or n in ERD_ALIASES.values())[:25])
    raise URDFError(
        "neither a file nor a known robot name",
        file=text,
        hint=f"bundled robots: {names}; example-robot-data robots include: {erd_names}",
    )


_PACKAGE_URI = re.compile(r"package://([^/\"'\s]+)/")


def package_dirs_for(path: Path, text: str) -> list[str]:
    """Directories that resolve the ``package://NAME/...`` URIs of a robot file at ``path``.

    A file inside its package (``.../NAME/urdf/robot.urdf``, or example-robot-data's
    ``share/example-robot-data/robots/...``) finds its meshes when the directory holding
    ``NAME`` is a package directory; so a robot loaded by its path (e.g. by ``replay``)
    gets the same meshes as when loaded by name.
    """
    names = set(_PACKAGE_URI.findall(text))
    dirs = []
    for parent in path.resolve().parents:
        if parent.name in names and str(parent.parent) not in dirs:
            dirs.append(str(parent.parent))
    return dirs
