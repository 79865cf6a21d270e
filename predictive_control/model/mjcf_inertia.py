"""Body inertias that MuJoCo's compiler computes and Pinocchio's MJCF parser does not.

Pinocchio reads a body's ``<inertial>`` and nothing else. MuJoCo, whose files these are,
takes a body's mass and inertia from its geoms (shape, size and ``density`` or ``mass``)
where the body has no ``<inertial>`` (``<compiler inertiafromgeom="auto">``, the default)
or always (``"true"``), and rescales or bounds the inertias where the compiler says so
(``settotalmass``, ``boundmass``, ``boundinertia``, ``balanceinertia="true"``). Such a body
came out of Pinocchio without its mass, or with one MuJoCo does not use: a link of 6 kg in
geoms welded to a 10 kg tip read as the tip alone, with nothing said.

:func:`compiler_inertia_sources` finds what in a file makes MuJoCo's inertias differ from
its ``<inertial>`` elements; :func:`mujoco_inertias` then builds every joint's inertia from
the bodies MuJoCo compiled (each body's mass, centre of mass and principal inertia, moved
into its joint's frame by Pinocchio's body frame), so that the model is the one MuJoCo
simulates. Without the ``mujoco`` package such a file is refused, naming the body.
"""

from __future__ import annotations

import importlib.util
from pathlib import Path
from xml.etree.ElementTree import Element

import numpy as np
import pinocchio as pin

from ..errors import ModelError

MUJOCO_HINT = (
    "install the mujoco extra (pip install 'predictive-control[mujoco]'), whose compiler the "
    "toolkit then uses for these inertias, or give each such body an <inertial>"
)


def compiler_inertia_sources(root: Element) -> list[str]:
    """What makes MuJoCo's body inertias differ from the file's ``<inertial>`` elements,
    one entry per kind ("body 'link3' from the geoms ...", "<compiler settotalmass>");
    empty when Pinocchio's reading is MuJoCo's. Bodies welded to the world (no joint on
    their path) do not move and are left out."""
    mode = "auto"
    settings: list[str] = []
    for compiler in root.iter("compiler"):
        mode = compiler.get("inertiafromgeom", mode)
        for key in ("settotalmass", "boundmass", "boundinertia"):
            raw = compiler.get(key)
            if raw is not None and _positive(raw) and key not in settings:
                settings.append(key)
        if compiler.get("balanceinertia") == "true" and "balanceinertia" not in settings:
            settings.append("balanceinertia")
    from_geoms: list[str] = []
    if mode != "false":
        for worldbody in root.iter("worldbody"):
            _visit(worldbody, moving=False, always=mode == "true", found=from_geoms)
    sources = []
    if from_geoms:
        shown = ", ".join(from_geoms[:6])
        if len(from_geoms) > 6:
            shown += f", ... ({len(from_geoms)})"
        sources.append(f"{shown} from the geoms (inertiafromgeom='{mode}')")
    sources.extend(f"<compiler {key}>" for key in settings)
    return sources


def _visit(element: Element, moving: bool, always: bool, found: list[str]) -> None:
    for body in element.findall("body"):
        moves = moving or body.find("joint") is not None or body.find("freejoint") is not None
        geoms = [g for g in body.findall("geom") if not _massless(g)]
        if moves and geoms and (always or body.find("inertial") is None):
            found.append(f"body '{body.get('name', '')}'")
        _visit(body, moves, always, found)


def _massless(geom: Element) -> bool:
    return geom.get("mass") == "0" or geom.get("density") == "0"


def _positive(raw: str) -> bool:
    try:
        return any(float(v) > 0 for v in raw.split())
    except ValueError:
        return True  # not a number: MuJoCo refuses the file when it compiles it


def mujoco_inertias(model: pin.Model, path: Path, sources: list[str], file: str) -> pin.Model:
    """``model`` with every joint's inertia built from MuJoCo's compiled bodies.

    Raises:
        ModelError: ``mujoco`` is not installed, MuJoCo cannot compile the file, or one of
            its bodies has no body frame in Pinocchio's model (an unnamed body).
    """
    what = "; ".join(sources)
    if importlib.util.find_spec("mujoco") is None:
        raise ModelError(
            f"MuJoCo's compiler sets body inertias that Pinocchio's parser does not read: {what}",
            file=file,
            element="<worldbody>",
            hint=MUJOCO_HINT,
        )
    import mujoco

    try:
        compiled = mujoco.MjModel.from_xml_path(str(path))
    except Exception as exc:  # MuJoCo raises ValueError with its compiler's message
        first = str(exc).strip().splitlines()[0] if str(exc).strip() else type(exc).__name__
        raise ModelError(
            f"MuJoCo cannot compile the file to compute its inertias ({what}): {first}",
            file=file,
            element="<mujoco>",
            hint="fix what MuJoCo names, or give every moving body an <inertial>",
        ) from None
    model = model.copy()
    inertias = [pin.Inertia.Zero() for _ in range(model.njoints)]
    for b in range(1, compiled.nbody):
        name = compiled.body(b).name
        if compiled.body_weldid[b] == 0:
            continue  # welded to the world: it does not move (Pinocchio may leave it out)
        if not name or not model.existFrame(name, pin.FrameType.BODY):
            if compiled.body_mass[b] == 0.0:
                continue
            raise ModelError(
                f"body {name or f'number {b}'} of {compiled.body_mass[b]:g} kg has no frame "
                "in Pinocchio's model",
                file=file,
                element=f"body '{name}'" if name else "<body>",
                hint="give every body with a mass a unique name='...'",
            )
        frame = model.frames[model.getFrameId(name, pin.FrameType.BODY)]
        w, x, y, z = compiled.body_iquat[b]
        axes = pin.Quaternion(w, x, y, z).matrix()
        inertia = pin.Inertia(
            float(compiled.body_mass[b]),
            np.array(compiled.body_ipos[b]),
            axes @ np.diag(compiled.body_inertia[b]) @ axes.T,
        )
        inertias[frame.parentJoint] += frame.placement.act(inertia)
    for joint in range(1, model.njoints):
        model.inertias[joint] = inertias[joint]
    return model


__all__ = ["compiler_inertia_sources", "mujoco_inertias"]
