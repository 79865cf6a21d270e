"""Identified values back into a robot file: a URDF that ``track`` reads as it is.

:func:`write_identified_urdf` copies the model's URDF and writes, for each identified
passive joint, ``<dynamics damping>`` and ``<pc:passive stiffness rest_position>`` (the
convention of ``robots/README.md``; added where the joint was made passive on the command
line, so the file now says it; a Gazebo ``<springStiffness>`` of the joint is updated too,
so the two forms agree), and for each identified link its ``<inertial>`` (mass, centre of
mass as the origin, rotational inertia about it in the link's axes). Everything else is
kept: other elements, attributes and comments. The file is read back with
:func:`~predictive_control.model.robot.load_robot` before it replaces its target, and its
values compared with the identified ones.
"""

from __future__ import annotations

import math
import os
import re
import tempfile
from collections.abc import Iterable, Mapping
from pathlib import Path
from xml.etree import ElementTree as ET

import defusedxml.ElementTree as SafeET
import numpy as np
import pinocchio as pin

from ..errors import ModelError, OutputError, UnsupportedModelError
from ..model.passive_joints import (
    PC_NAMESPACE,
    PassiveJoint,
    declared_namespaces,
    parse_urdf_xml,
    read_urdf_text,
)
from ..model.physical_parameters import link_inertia
from ..model.robot import Robot, load_robot
from ..sim.result import atomic_write

READ_BACK_TOL = 1e-9
"""Relative agreement of the file read back with the values written (17 digits are
written: the check catches an element written where the reader does not look)."""


def _text(value: float) -> str:
    return f"{value:.17g}"


def write_identified_urdf(
    robot: Robot,
    out: str | os.PathLike[str],
    passive: Iterable[PassiveJoint] = (),
    links: Mapping[str, pin.Inertia] | None = None,
    note: str = "",
) -> Path:
    """Write ``robot``'s URDF with the identified values to ``out``.

    Args:
        robot: The model (loaded from a URDF).
        out: The file to write.
        passive: Identified passive joints (k, c, q_rest).
        links: Identified link inertias in their link frames, by link.
        note: A comment written at the top of ``<robot>`` (where the values come from).

    Returns:
        The path written.

    Raises:
        UnsupportedModelError: The robot was not loaded from a URDF.
        OutputError: The file cannot be written.
        ModelError: The file read back does not give the values written.
    """
    source = robot.source
    text = read_urdf_text(source)
    root = parse_urdf_xml(text, source) if not _is_mjcf(text) else None
    if root is None:
        raise UnsupportedModelError(
            "identified values can be written into a URDF only; this robot is MJCF",
            file=source,
            hint="set the joints' stiffness, springref and damping and the bodies' inertial "
            "in the MJCF file by hand from the printed table",
        )
    for prefix, uri in declared_namespaces(text):
        ET.register_namespace(prefix, uri)
    ET.register_namespace("pc", PC_NAMESPACE)
    parser = SafeET.DefusedXMLParser(target=ET.TreeBuilder(insert_comments=True), forbid_dtd=True)
    parser.feed(text)
    tree_root = parser.close()
    passive = list(passive)
    for pj in passive:
        _write_joint(tree_root, pj, source)
    for name, inertia in (links or {}).items():
        _write_inertial(tree_root, name, inertia, source)
    if note:
        comment = ET.Comment(f" {note.replace('--', '- -')} ")
        comment.tail = "\n  "
        tree_root.insert(0, comment)
    body = ET.tostring(tree_root, encoding="unicode")
    start = re.search(r"<robot[\s>]", text)
    prolog = text[: start.start()] if start else ""  # declaration, comments before <robot>
    if "<?xml" not in prolog:
        prolog = '<?xml version="1.0"?>\n' + prolog
    document = prolog + body + "\n"
    path = Path(out)
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".urdf")
        os.close(fd)
        Path(tmp).write_text(document, encoding="utf-8")
    except OSError as exc:
        raise OutputError(str(path), f"cannot be written ({exc.strerror or exc})") from None
    try:
        _check_read_back(tmp, robot, passive, links or {})
        atomic_write(path, lambda f: f.write(document.encode("utf-8")))
    finally:
        if os.path.exists(tmp):
            os.unlink(tmp)
    return path


def _is_mjcf(text: str) -> bool:
    return SafeET.fromstring(text, forbid_dtd=True).tag == "mujoco"


def _element(parent: ET.Element, tag: str, before: str | None = None) -> ET.Element:
    """``parent``'s child ``tag``, created (before the first ``before`` child) if absent."""
    found = parent.find(tag)
    if found is not None:
        return found
    child = ET.Element(tag)
    child.tail = parent[-1].tail if len(parent) else "\n  "
    anchor = parent.find(before) if before else None
    if anchor is not None:
        parent.insert(list(parent).index(anchor), child)
    else:
        if len(parent):
            parent[-1].tail = parent.text or "\n    "
        parent.append(child)
    return child


def _write_joint(root: ET.Element, pj: PassiveJoint, file: str) -> None:
    joint = next((j for j in root.findall("joint") if j.get("name") == pj.name), None)
    if joint is None:
        raise ModelError(f"no <joint name='{pj.name}'> to write into", file=file)
    _element(joint, "dynamics").set("damping", _text(pj.damping))
    passive = _element(joint, f"{{{PC_NAMESPACE}}}passive")
    passive.set("stiffness", _text(pj.stiffness))
    passive.set("rest_position", _text(pj.rest_position))
    for gazebo in root.findall("gazebo"):
        if gazebo.get("reference") == pj.name and gazebo.find("springStiffness") is not None:
            gazebo.find("springStiffness").text = _text(pj.stiffness)
            _element(gazebo, "springReference").text = _text(pj.rest_position)


def _write_inertial(root: ET.Element, name: str, inertia: pin.Inertia, file: str) -> None:
    link = next((e for e in root.findall("link") if e.get("name") == name), None)
    if link is None:
        raise ModelError(f"no <link name='{name}'> to write into", file=file)
    inertial = _element(link, "inertial", before="visual")
    _element(inertial, "origin").attrib = {
        "xyz": " ".join(_text(c) for c in inertia.lever),
        "rpy": "0 0 0",
    }
    _element(inertial, "mass").attrib = {"value": _text(inertia.mass)}
    I = inertia.inertia
    _element(inertial, "inertia").attrib = {
        "ixx": _text(I[0, 0]), "ixy": _text(I[0, 1]), "ixz": _text(I[0, 2]),
        "iyy": _text(I[1, 1]), "iyz": _text(I[1, 2]), "izz": _text(I[2, 2]),
    }  # fmt: skip


def _check_read_back(
    path: str, robot: Robot, passive: list[PassiveJoint], links: Mapping[str, pin.Inertia]
) -> None:
    """Load the written file and compare its values with those written.

    Raises:
        ModelError: A value differs (the element is named).
    """
    import warnings

    with warnings.catch_warnings():  # the source's notes were shown when it was loaded
        warnings.simplefilter("ignore")
        back = load_robot(path, tcp_frame=robot.tcp_frame, load_visuals=False)
    found = {pj.name: pj for pj in back.passive_joints}
    for pj in passive:
        got = found.get(pj.name)
        expected = (pj.stiffness, pj.damping, pj.rest_position)
        values = None if got is None else (got.stiffness, got.damping, got.rest_position)
        if values is None or not np.allclose(values, expected, rtol=READ_BACK_TOL, atol=1e-300):
            raise ModelError(
                f"the written file gives {values}, not the identified {expected}",
                file=path,
                element=f"joint '{pj.name}'",
            )
    back_with_source = back
    for name, inertia in links.items():
        read = link_inertia(back_with_source, name, f"link '{name}'").inertia
        scale = max(float(np.abs(inertia.toDynamicParameters()).max()), 1e-300)
        diff = np.abs(read.toDynamicParameters() - inertia.toDynamicParameters()).max()
        if not math.isfinite(diff) or diff > READ_BACK_TOL * scale:
            raise ModelError(
                "the written <inertial> does not read back as the identified inertia",
                file=path,
                element=f"link '{name}'",
            )
