"""MJCF's ``<include file="...">``, expanded as MuJoCo expands it.

MuJoCo replaces each ``<include>`` by the children of the included file's ``<mujoco>``
root, recursively, each path relative to the directory of the main file, and refuses a
file included twice. MuJoCo Menagerie's ``scene.xml`` files include the robot this way and
dm_control's suite models include their shared assets. Pinocchio's MJCF parser reads the
includes of an assets file, but not those of a body tree (a scene that includes its robot
reads as "no body found"). :func:`expand_includes` expands them for the toolkit's own
reading (springs, motors, classes, placements), and :func:`expanded_file` gives Pinocchio
the expanded file, with the asset folders made absolute so that meshes are found where
MuJoCo finds them.
"""

from __future__ import annotations

import contextlib
import tempfile
from collections.abc import Iterator
from pathlib import Path
from xml.etree import ElementTree
from xml.etree.ElementTree import Element

from ..errors import UnsupportedModelError, URDFError
from .passive_joints import parse_xml

MAX_INCLUDES = 200
"""Most files one model may include (MuJoCo includes each at most once)."""


def expand_includes(root: Element, main: Path, file: str) -> Element:
    """``root`` (the main file's ``<mujoco>``, changed in place) with every ``<include>``
    replaced by its file's content.

    Args:
        root: The parsed main file.
        main: Its path (includes are relative to its directory).
        file: The main file's name for the messages.

    Raises:
        URDFError: An include without ``file``, a file that is missing, not XML or not
            ``<mujoco>``, or one included twice; naming the include and the fix.
    """
    seen: set[Path] = set()
    directory = main.resolve().parent

    def expand(parent: Element, source: str) -> None:
        index = 0
        while index < len(parent):
            child = parent[index]
            if child.tag != "include":
                expand(child, source)
                index += 1
                continue
            name = child.get("file")
            where = f"<include file='{name}'> in {source}"
            if not name:
                raise URDFError(f"{where}: no file", file=file,
                                hint="write <include file='PATH'/>, relative to the main "
                                "file's directory")  # fmt: skip
            path = (directory / name).resolve()
            if path in seen:
                raise URDFError(f"{where}: the file is included twice", file=file,
                                hint="include each file once, as MuJoCo requires")  # fmt: skip
            if len(seen) >= MAX_INCLUDES or not path.is_file():
                raise URDFError(f"{where}: no such file ({path})", file=file,
                                hint="give the path relative to the main file's directory, "
                                f"{directory}")  # fmt: skip
            seen.add(path)
            try:
                text = path.read_text(encoding="utf-8")
            except UnicodeDecodeError:
                raise URDFError(f"{where}: not a text file (UTF-8 expected)", file=file) from None
            included = parse_xml(text, str(path))
            if included.tag != "mujoco":
                raise URDFError(f"{where}: its root is <{included.tag}>, not <mujoco>",
                                file=file, hint="an included MJCF file is a <mujoco> "
                                "element whose children are inserted in place")  # fmt: skip
            expand(included, name)
            parent.remove(child)
            for offset, element in enumerate(list(included)):
                parent.insert(index + offset, element)
            index += len(included)

    expand(root, Path(file).name)
    if seen:
        root.set(EXPANDED, "1")
    return root


WORLD_BODY = "predictive_control_world"
"""The jointless body at the world origin that holds a file's moving top-level bodies
where it has more than one: Pinocchio's MJCF parser builds the first top-level body's tree
only."""


def _moves(body: Element) -> bool:
    return any(e.tag in ("joint", "freejoint") for e in body.iter())


def moving_top_bodies(root: Element) -> list[Element]:
    """The top-level bodies (of every ``<worldbody>`` section) with a joint in their tree;
    the others are welded to the world and do not enter the dynamics."""
    return [b for w in root.findall("worldbody") for b in w.findall("body") if _moves(b)]


def wraps_top_bodies(root: Element) -> bool:
    """Whether the file has more than one top-level body (over its ``<worldbody>``
    sections), which :func:`expanded_file` rewrites."""
    return sum(len(w.findall("body")) for w in root.findall("worldbody")) > 1


EXPANDED = "_predictive_control_expanded"
"""Attribute set on a root whose includes :func:`expand_includes` expanded (removed again
when :func:`expanded_file` writes it)."""
ASSET_FOLDERS = ("assetdir", "meshdir", "texturedir")
"""``<compiler>`` attributes naming folders relative to the main file."""


@contextlib.contextmanager
def expanded_file(root: Element, main: Path) -> Iterator[Path]:
    """The path Pinocchio should read: ``main`` itself when it included nothing and has one
    ``<worldbody>`` with one top-level body, else a temporary copy of the expanded
    ``root`` with its ``<worldbody>`` sections merged into the first, as MuJoCo merges
    them (Pinocchio 4.0-4.1 reads the first body tree once per section), the top-level
    bodies welded to the world left out (they do not move; a scene's table before the
    robot left the robot out, as Pinocchio builds the first top-level tree only), several
    moving ones put under one jointless :data:`WORLD_BODY` at the origin, and its
    ``<compiler>`` asset folders absolute (``main``'s folder where none is given);
    removed on exit.

    Raises:
        UnsupportedModelError: A welded top-level body beside other moving ones (Pinocchio
            misplaces a welded body under :data:`WORLD_BODY`).
    """
    worldbodies = root.findall("worldbody")
    if root.get(EXPANDED) is None and len(worldbodies) <= 1 and not wraps_top_bodies(root):
        yield main
        return
    copy = ElementTree.fromstring(ElementTree.tostring(root, encoding="unicode"))
    copy.attrib.pop(EXPANDED, None)
    first, *others = copy.findall("worldbody")
    for section in others:
        first.extend(list(section))
        copy.remove(section)
    static = [b for b in first.findall("body") if not _moves(b)]
    for body in static:  # welded to the world: no dynamics (and Pinocchio builds one tree)
        first.remove(body)
    moving = first.findall("body")
    if len(moving) > 1:
        for body in moving:
            if body.find("joint") is None and body.find("freejoint") is None:
                raise UnsupportedModelError(
                    f"top-level body '{body.get('name', '')}' is welded to the world, beside "
                    "other moving bodies: Pinocchio's MJCF parser places such a body wrongly "
                    "when the toolkit joins the trees",
                    file=str(main),
                    hint="put the welded base's children under it as top-level bodies, or "
                    "keep one moving top-level body",
                )
        wrapper = Element("body", {"name": WORLD_BODY})
        for body in moving:
            first.remove(body)
            wrapper.append(body)
        first.append(wrapper)
    directory = main.resolve().parent
    compilers = list(copy.iter("compiler"))
    if not any(c.get(key) is not None for c in compilers for key in ASSET_FOLDERS):
        copy.insert(0, Element("compiler", {"assetdir": str(directory)}))
    for compiler in compilers:
        for key in ASSET_FOLDERS:
            if compiler.get(key) is not None:
                compiler.set(key, str(directory / compiler.get(key)))
    with tempfile.TemporaryDirectory(prefix="predictive-control-mjcf-") as folder:
        path = Path(folder) / main.name
        path.write_text(ElementTree.tostring(copy, encoding="unicode"), encoding="utf-8")
        yield path


__all__ = [
    "WORLD_BODY",
    "expand_includes",
    "expanded_file",
    "moving_top_bodies",
    "wraps_top_bodies",
]
