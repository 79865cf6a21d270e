"""Joint position and velocity limits: read from the robot file, overridden by name.

A URDF gives them as ``<limit lower upper velocity>`` (Pinocchio's
``lowerPositionLimit``, ``upperPositionLimit``, ``velocityLimit``); lower == upper, as
exporters write for "none", is no position range (the validity check notes it,
:mod:`.validation`), and a velocity of 0 no velocity limit. An MJCF file gives a hinge's
or slide's ``range`` when MuJoCo counts it limited (``limited``, the compiler's
``autolimits`` and angle unit: :func:`~predictive_control.model.mjcf_classes.is_limited`);
MJCF has no velocity limit. The command line's ``--joint-limit JOINT=LO:HI[:VMAX]`` and
``RobotSource(joint_limit_overrides=...)`` replace a joint's, ``--ignore-joint-limits``
(``RobotSource(joint_limits=False)``) drops them all.

The description is one :class:`JointLimits` per robot, by velocity coordinate: the
controller keeps its plans inside it (:mod:`~predictive_control.control.joint_limits`),
a start outside it is refused before a run, and a run whose motion leaves it ends with
the status ``limit`` (:mod:`~predictive_control.sim.result`). Only joints with one
coordinate (revolute, prismatic) have limits; a continuous joint has none.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, replace

import numpy as np
import pinocchio as pin

from ..errors import SettingsError

OVERRIDE_SOURCE = "--joint-limit (joint_limit_overrides)"
"""The source of a limit given by the options rather than the robot file."""
LIMIT_TOLERANCE = 1e-9
"""A state counts as outside a limit when it is beyond it by more than this (relative to
the limit's scale, at least 1): the rounding of a state that sits on it."""


@dataclass(frozen=True)
class JointLimitOverride:
    """A joint's limits given by the user (``JOINT=LO:HI[:VMAX]``).

    Attributes:
        joint: The joint's name.
        lower, upper: Position range [rad or m] (lower < upper; +-inf: no bound).
        velocity: Largest |q'| [rad/s or m/s], or None: the file's.
    """

    joint: str
    lower: float
    upper: float
    velocity: float | None = None

    def __post_init__(self) -> None:
        text = f"{self.joint}={self.lower:g}:{self.upper:g}"
        if math.isnan(self.lower) or math.isnan(self.upper) or not self.lower < self.upper:
            raise SettingsError("joint_limit", text, "give LO < HI [rad or m]")
        if self.velocity is not None and not (self.velocity > 0):
            raise SettingsError("joint_limit", f"{text}:{self.velocity:g}", "VMAX must be > 0")


@dataclass(frozen=True)
class LimitViolation:
    """One joint's excursion beyond one of its limits.

    Attributes:
        joint: The joint's name.
        kind: "position" or "velocity".
        time_s: When it was first beyond [s].
        value: The value then [rad, m, rad/s or m/s].
        bound: The limit it crossed.
        excess: The largest excursion beyond it over the run.
        passive: Whether the joint is passive.
    """

    joint: str
    kind: str
    time_s: float
    value: float
    bound: float
    excess: float
    passive: bool

    def describe(self) -> str:
        """e.g. ``A1 position 0.1012 rad beyond 0.1 at t = 1.234 s (max 1.2 mrad past)``."""
        unit = "rad" if self.kind == "position" else "rad/s"
        role = " (passive)" if self.passive else ""
        return (
            f"{self.joint}{role} {self.kind} {self.value:.4g} {unit} beyond {self.bound:.4g} "
            f"at t = {self.time_s:.3f} s (by up to {self.excess:.3g} {unit})"
        )


@dataclass(frozen=True, eq=False)
class JointLimits:
    """Position and velocity limits per velocity coordinate (f,).

    Attributes:
        lower, upper: Position range [rad or m], -inf / inf where none, shape (f,).
        velocity: Largest |q'| [rad/s or m/s], inf where none, shape (f,).
        names: The joint of each coordinate.
        q_index: Index in q of each coordinate (-1: a joint of more than one coordinate,
            which has no position limit), shape (f,).
        passive: Whether each coordinate is passive, shape (f,).
        sources: Where each coordinate's limits come from ("" where none).
    """

    lower: np.ndarray
    upper: np.ndarray
    velocity: np.ndarray
    names: tuple[str, ...]
    q_index: np.ndarray
    passive: np.ndarray
    sources: tuple[str, ...]

    def __post_init__(self) -> None:
        for array in (self.lower, self.upper, self.velocity, self.q_index, self.passive):
            array.setflags(write=False)

    @classmethod
    def from_model(
        cls,
        model: pin.Model,
        passive_v: Sequence[int],
        source: str,
        ranges: Mapping[str, tuple[float, float]] | None = None,
    ) -> JointLimits:
        """The limits a loaded model carries.

        Args:
            model: The Pinocchio model (after locks).
            passive_v: Velocity indices of the passive joints.
            source: The file, for the sources.
            ranges: MJCF: the limited joints' ranges [rad or m] by name (Pinocchio's
                MJCF parser ignores ``limited``); None: the URDF's limits from the model.
        """
        f = model.nv
        lower, upper = np.full(f, -math.inf), np.full(f, math.inf)
        velocity = np.full(f, math.inf)
        names, sources = [""] * f, [""] * f
        q_index = np.full(f, -1, dtype=np.int64)
        for j in range(1, model.njoints):
            joint = model.joints[j]
            for k in range(joint.nv):
                names[joint.idx_v + k] = model.names[j]
            if joint.nv != 1 or joint.nq != 1:
                continue
            iv, iq, name = joint.idx_v, joint.idx_q, model.names[j]
            q_index[iv] = iq
            if ranges is None:
                lo, hi = float(model.lowerPositionLimit[iq]), float(model.upperPositionLimit[iq])
                vmax = float(model.velocityLimit[iv])
                if lo < hi and (math.isfinite(lo) or math.isfinite(hi)):
                    lower[iv], upper[iv] = lo, hi
                if 0 < vmax < math.inf:
                    velocity[iv] = vmax
                kind = "URDF <limit>"
            elif name in ranges:
                lower[iv], upper[iv] = ranges[name]
                kind = "MJCF range"
            if math.isfinite(lower[iv]) or math.isfinite(upper[iv]) or velocity[iv] < math.inf:
                sources[iv] = f"{kind} in {source}"
        passive = np.zeros(f, dtype=bool)
        passive[np.asarray(passive_v, dtype=np.int64)] = True
        return cls(lower, upper, velocity, tuple(names), q_index, passive, tuple(sources))

    def overridden(self, overrides: Sequence[JointLimitOverride]) -> JointLimits:
        """These limits with some joints' replaced.

        Raises:
            SettingsError: An override names no joint with one coordinate.
        """
        lower, upper, velocity = self.lower.copy(), self.upper.copy(), self.velocity.copy()
        sources = list(self.sources)
        for o in overrides:
            rows = [i for i, n in enumerate(self.names) if n == o.joint and self.q_index[i] >= 0]
            if not rows:
                movable = ", ".join(n for n, i in zip(self.names, self.q_index) if i >= 0)
                raise SettingsError(
                    "joint_limit",
                    o.joint,
                    f"{o.joint!r} is not a revolute or prismatic joint of the robot "
                    f"(these are: {movable or 'none'})",
                )
            i = rows[0]
            lower[i], upper[i] = o.lower, o.upper
            if o.velocity is not None:
                velocity[i] = o.velocity
            sources[i] = OVERRIDE_SOURCE
        return replace(self, lower=lower, upper=upper, velocity=velocity, sources=tuple(sources))

    def without(self) -> JointLimits:
        """No limits at all (``--ignore-joint-limits``)."""
        f = self.lower.size
        return replace(
            self, lower=np.full(f, -math.inf), upper=np.full(f, math.inf),
            velocity=np.full(f, math.inf), sources=("",) * f,
        )  # fmt: skip

    @property
    def has_position(self) -> np.ndarray:
        """Coordinates with a finite position bound, shape (f,)."""
        return np.isfinite(self.lower) | np.isfinite(self.upper)

    @property
    def has_velocity(self) -> np.ndarray:
        """Coordinates with a velocity limit, shape (f,)."""
        return np.isfinite(self.velocity)

    @property
    def any(self) -> bool:
        """Whether some coordinate is limited."""
        return bool(np.any(self.has_position) or np.any(self.has_velocity))

    def positions(self, Q: np.ndarray) -> np.ndarray:
        """The limited coordinates' positions of configurations Q (..., nq), shape (..., f)
        (NaN for coordinates of joints with more than one)."""
        Q = np.asarray(Q, dtype=float)
        out = np.full((*Q.shape[:-1], self.lower.size), math.nan)
        rows = self.q_index >= 0
        out[..., rows] = Q[..., self.q_index[rows]]
        return out

    def outside(self, q: np.ndarray, v: np.ndarray | None = None) -> list[str]:
        """One line per coordinate of the state (q (nq,), v (f,)) outside its limits:
        joint, value and range (empty: inside)."""
        lines = []
        x = self.positions(q)
        for i, name in enumerate(self.names):
            lo, hi = self.lower[i], self.upper[i]
            if self.q_index[i] >= 0 and not _inside(x[i], lo, hi):
                lines.append(f"{name} = {x[i]:.4g} outside [{lo:.4g}, {hi:.4g}]")
            if v is not None and abs(v[i]) > self.velocity[i] * (1 + LIMIT_TOLERANCE):
                lines.append(f"{name}' = {v[i]:.4g} beyond +-{self.velocity[i]:.4g}")
        return lines

    def violations(self, t: np.ndarray, Q: np.ndarray, V: np.ndarray) -> list[LimitViolation]:
        """Every coordinate whose motion (t (N,), Q (N, nq), V (N, f)) leaves a limit:
        when first, and by how much at most."""
        out = []
        X = self.positions(Q)
        for i, name in enumerate(self.names):
            checks = []
            if self.q_index[i] >= 0 and self.has_position[i]:
                checks.append(("position", X[:, i] - self.upper[i], self.upper[i], X[:, i]))
                checks.append(("position", self.lower[i] - X[:, i], self.lower[i], X[:, i]))
            if self.has_velocity[i]:
                checks.append(("velocity", np.abs(V[:, i]) - self.velocity[i],
                               self.velocity[i], V[:, i]))  # fmt: skip
            for kind, beyond, bound, values in checks:
                scale = max(1.0, abs(bound)) * LIMIT_TOLERANCE
                hit = np.flatnonzero(beyond > scale)
                if hit.size:
                    first = int(hit[0])
                    out.append(LimitViolation(
                        name, kind, float(t[first]), float(values[first]),
                        float(math.copysign(bound, values[first]) if kind == "velocity"
                              else bound),
                        float(np.max(beyond)), bool(self.passive[i]),
                    ))  # fmt: skip
        return out

    def describe(self) -> str:
        """e.g. ``A1 [-0.1, 0.1] rad, 0.2 rad/s; A2 0.5 rad/s`` ("none" without any)."""
        items = []
        for i, name in enumerate(self.names):
            parts = []
            if self.has_position[i]:
                parts.append(f"[{self.lower[i]:.4g}, {self.upper[i]:.4g}]")
            if self.has_velocity[i]:
                parts.append(f"|v| {self.velocity[i]:.4g}")
            if parts:
                role = " (passive)" if self.passive[i] else ""
                items.append(f"{name}{role} {', '.join(parts)}")
        return "; ".join(items) or "none"


def _inside(x: float, lo: float, hi: float) -> bool:
    tol = LIMIT_TOLERANCE * max(1.0, abs(lo) if math.isfinite(lo) else 1.0)
    tol_hi = LIMIT_TOLERANCE * max(1.0, abs(hi) if math.isfinite(hi) else 1.0)
    return (x >= lo - tol) and (x <= hi + tol_hi)


def parse_joint_limit(text: str) -> JointLimitOverride:
    """``JOINT=LO:HI[:VMAX]`` (the command line's form) as an override.

    Raises:
        SettingsError: Not of that form, or not numbers.
    """
    name, sep, values = text.partition("=")
    parts = values.split(":")
    if not sep or not name or len(parts) not in (2, 3):
        raise SettingsError("--joint-limit", text, "use JOINT=LO:HI or JOINT=LO:HI:VMAX")
    try:
        numbers = [float(p) for p in parts]
    except ValueError:
        raise SettingsError("--joint-limit", text, "LO, HI and VMAX must be numbers") from None
    return JointLimitOverride(name, numbers[0], numbers[1], numbers[2] if len(parts) == 3 else None)


__all__ = [
    "JointLimitOverride",
    "JointLimits",
    "LimitViolation",
    "parse_joint_limit",
]
