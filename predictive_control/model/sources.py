"""Where robots come from: a URDF path, a bundled robot, or ``example-robot-data``.

Bundled robots live in the top-level ``robots/`` folder, installed as the package
``predictive_control.robots``; ``example-robot-data`` (6.x) ships URDF files only, under
``cmeel.prefix/share/example-robot-data/robots/<folder>/urdf`` or ``.../<folder>/robots``.
Its robots are known by their file stems and by the names its former Python loaders gave
them (:data:`ERD_LOADER_NAMES`); a misspelt name is answered with the nearest names.
"""

from __future__ import annotations

import difflib
import os
import re
import sys
from functools import lru_cache
from importlib import metadata, resources
from pathlib import Path

from ..errors import URDFError

ERD_LOADER_NAMES = {
    "ur3": "ur_description/ur3_robot",
    "ur5": "ur_description/ur5_robot",
    "ur10": "ur_description/ur10_robot",
    "ur3_limited": "ur_description/ur3_joint_limited_robot",
    "ur5_limited": "ur_description/ur5_joint_limited_robot",
    "ur10_limited": "ur_description/ur10_joint_limited_robot",
    "anymal": "anymal_b_simple_description/anymal",
    "anymal_c": "anymal_c_simple_description/anymal",
    "anymal_kinova": "anymal_b_simple_description/anymal-kinova",
    "asr_twodof": "asr_twodof_description/TwoDofs",
    "b1_z1": "b1_description/b1-z1",
    "hector": "hector_description/quadrotor_base",
    "hyq": "hyq_description/hyq_no_sensors",
    "iris": "iris_description/iris_simple",
    "solo8": "solo_description/solo",
    "talos": "talos_data/talos_reduced",
    "talos_box": "talos_data/talos_reduced_box",
    "talos_arm": "talos_data/talos_left_arm",
    "talos_full": "talos_data/talos_full_v2",
    "talos_full_box": "talos_data/talos_full_v2_box",
}
"""Names of example-robot-data robots whose file stem is another name (or is shared by two
folders), as the package's Python loaders (4.x) named them: name -> folder/stem."""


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
    """example-robot-data robot names (file stems and loader names) and their URDF files."""
    share = erd_share_dir()
    if share is None:
        return {}
    robots = share / "example-robot-data" / "robots"
    files = sorted(robots.glob("*/urdf/*.urdf")) + sorted(robots.glob("*/robots/*.urdf"))
    found: dict[str, Path] = {}
    for path in files:
        found.setdefault(path.stem, path)
    for name, where in ERD_LOADER_NAMES.items():
        folder, stem = where.split("/")
        matches = [p for p in files if p.parent.parent.name == folder and p.stem == stem]
        if matches:
            found[name] = matches[0]
    return found


def close_names(name: str, known: list[str], count: int = 3) -> list[str]:
    """The known names nearest to a misspelt one (difflib's ratio, at least 0.6)."""
    return difflib.get_close_matches(name, known, n=count, cutoff=0.6)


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
    near = close_names(text, [*bundled_robots(), *erd])
    names = ", ".join(sorted(bundled_robots()))
    erd_names = ", ".join(sorted(erd))
    hint = f"bundled robots: {names}; example-robot-data robots: {erd_names}"
    if near:
        hint = f"did you mean {' or '.join(near)}?"
    raise URDFError("neither a file nor a known robot name", file=text, hint=hint)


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
