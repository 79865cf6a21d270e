"""The TCP frame of a robot: the file's frame by name, or a tool point fixed on its link.

``--tcp FRAME`` names a frame of the model (default ``tcp`` if present, else the model's
last frame); ``--tcp FRAME:x,y,z`` (``tcp_offset``) adds the frame ``FRAME_offset`` at
(x, y, z) [m] in FRAME's axes, on the same link and with its orientation, and makes it the
TCP: a tool offset without editing the robot file.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np
import pinocchio as pin

from ..errors import FrameNotFoundError, SettingsError


def tcp_frame_at(
    model: pin.Model, tcp_frame: str | None, tcp_offset: Sequence[float] | None, file: str
) -> tuple[str, tuple[float, float, float] | None]:
    """The TCP frame's name (the offset frame added to ``model`` when an offset is given)
    and the offset.

    Raises:
        FrameNotFoundError: No frame of that name (the frames that exist are listed).
        SettingsError: The offset is not three finite numbers.
    """
    frame = tcp_frame or ("tcp" if model.existFrame("tcp") else model.frames[-1].name)
    if not model.existFrame(frame):
        raise FrameNotFoundError(frame, [f.name for f in model.frames], file=file)
    if tcp_offset is None:
        return frame, None
    offset = _offset_vector(tcp_offset)
    return add_offset_frame(model, frame, offset), offset


def _offset_vector(tcp_offset: Sequence[float]) -> tuple[float, float, float]:
    try:
        xyz = tuple(float(x) for x in tcp_offset)
    except (TypeError, ValueError):
        raise SettingsError("tcp_offset", tcp_offset, "three numbers x, y, z [m]") from None
    if len(xyz) != 3 or not all(math.isfinite(x) for x in xyz):
        raise SettingsError("tcp_offset", list(xyz), "three finite numbers x, y, z [m]")
    return xyz  # type: ignore[return-value]


def add_offset_frame(model: pin.Model, frame: str, offset: Sequence[float]) -> str:
    """Add the frame ``<frame>_offset`` at ``offset`` [m] in ``frame``'s axes, on the same
    link (parent joint) and with its orientation; returns its name."""
    parent_id = model.getFrameId(frame)
    parent = model.frames[parent_id]
    name = f"{frame}_offset"
    placement = parent.placement * pin.SE3(np.eye(3), np.asarray(offset, dtype=float))
    model.addFrame(pin.Frame(name, parent.parentJoint, parent_id, placement,
                             pin.FrameType.OP_FRAME))  # fmt: skip
    return name


def frame_index(model: pin.Model, name: str) -> int:
    """Index of the frame called ``name``.

    A URDF may give a joint and a link the same name (Pinocchio then has two frames of it,
    and ``getFrameId`` refuses to choose); the link's frame is taken, which for a fixed
    joint is at the same place.
    """
    matches = [i for i, frame in enumerate(model.frames) if frame.name == name]
    if len(matches) == 1:
        return matches[0]
    bodies = [i for i in matches if model.frames[i].type == pin.FrameType.BODY]
    return (bodies or matches)[0]


__all__ = ["add_offset_frame", "frame_index", "tcp_frame_at"]
