"""Reference TCP paths r_d(t) (paper Eq. (6)): shapes and waypoint files.

Every path gives position, velocity and acceleration at any time (vectorised: an array of
N times gives arrays of shape (N, l)) and names the world axes it prescribes
(``axes``: (0, 1) for a path in the x-y plane, (0, 1, 2) for a spatial path).
After ``duration_s`` the path holds its end point.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np

from ..compiled import jit, register_warm_up
from ..errors import PathError

PLANES = {"xy": (0, 1), "xz": (0, 2), "yz": (1, 2)}


def rest_to_rest(u: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The 9th-order rest-to-rest time law s(u) and its first two derivatives.

    ``s = 126 u^5 - 420 u^6 + 540 u^7 - 315 u^8 + 70 u^9`` on [0, 1]: s(0) = 0, s(1) = 1,
    derivatives 1 to 4 vanish at both ends; clamped outside [0, 1].
    """
    u = np.clip(u, 0.0, 1.0)
    s = u**5 * (126 - 420 * u + 540 * u**2 - 315 * u**3 + 70 * u**4)
    ds = u**4 * (630 - 2520 * u + 3780 * u**2 - 2520 * u**3 + 630 * u**4)
    dds = u**3 * (2520 - 12600 * u + 22680 * u**2 - 17640 * u**3 + 5040 * u**4)
    return s, ds, dds


@jit
def _circle_positions(t, duration, start_angle, sweep, radius, center, i, j):
    """Points of :class:`HalfCircle` at the times t (one compiled loop: the controller
    samples the reference at ~100 times per section)."""
    P = np.empty((t.size, center.size))
    for e in range(t.size):
        u = min(max(t[e] / duration, 0.0), 1.0)
        s = u**5 * (126.0 + u * (-420.0 + u * (540.0 + u * (-315.0 + 70.0 * u))))
        th = start_angle + sweep * s
        P[e, :] = center
        P[e, i] += radius * np.cos(th)
        P[e, j] += radius * np.sin(th)
    return P


class Trajectory:
    """Base class of reference paths. Subclasses implement :meth:`_evaluate`."""

    axes: tuple[int, ...]
    duration_s: float

    @property
    def dim(self) -> int:
        """Number of prescribed outputs l."""
        return len(self.axes)

    def _evaluate(self, t: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        raise NotImplementedError

    def evaluate(self, t: float | np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(r_d, r_d', r_d'') at time(s) t [s]: [m], [m/s], [m/s^2]."""
        scalar = np.ndim(t) == 0
        p, v, a = self._evaluate(np.atleast_1d(np.asarray(t, dtype=float)))
        return (p[0], v[0], a[0]) if scalar else (p, v, a)

    def position(self, t: float | np.ndarray) -> np.ndarray:
        """r_d(t) [m]."""
        if hasattr(self, "_positions"):  # a cheaper path that skips the derivatives
            scalar = np.ndim(t) == 0
            p = self._positions(np.atleast_1d(np.asarray(t, dtype=float)))
            return p[0] if scalar else p
        return self.evaluate(t)[0]

    def velocity(self, t: float | np.ndarray) -> np.ndarray:
        """r_d'(t) [m/s]."""
        return self.evaluate(t)[1]

    def acceleration(self, t: float | np.ndarray) -> np.ndarray:
        """r_d''(t) [m/s^2]."""
        return self.evaluate(t)[2]


@dataclass(frozen=True)
class HalfCircle(Trajectory):
    """The benchmark half circle r_d = c + R [cos theta, sin theta], theta = pi s(t/T).

    Attributes:
        center: Circle centre [m], 2 coordinates (in ``plane``) or 3 (spatial path).
        radius: R [m].
        duration_s: Travel time T [s]; the end point is held afterwards.
        plane: Plane of the circle: "xy", "xz" or "yz".
        start_angle_rad: theta at t = 0 [rad]; 0 starts at c + (R, 0).
        sweep_rad: Angle travelled [rad]; +pi is counter-clockwise, -pi clockwise.
    """

    center: Sequence[float] = (0.2, 0.4)
    radius: float = 1.2
    duration_s: float = 5.0
    plane: str = "xy"
    start_angle_rad: float = 0.0
    sweep_rad: float = math.pi
    axes: tuple[int, ...] = field(init=False)

    def __post_init__(self) -> None:
        if self.plane not in PLANES:
            raise PathError(f"plane {self.plane!r} unknown", hint="use xy, xz or yz")
        if len(self.center) not in (2, 3):
            raise PathError("centre needs 2 or 3 coordinates")
        if not (self.radius > 0 and self.duration_s > 0):
            raise PathError("radius and duration must be positive")
        axes = PLANES[self.plane] if len(self.center) == 2 else (0, 1, 2)
        object.__setattr__(self, "axes", axes)
        object.__setattr__(self, "center", tuple(float(c) for c in self.center))

    def _positions(self, t: np.ndarray) -> np.ndarray:
        i, j = PLANES[self.plane] if len(self.center) == 3 else (0, 1)
        return _circle_positions(
            t, float(self.duration_s), float(self.start_angle_rad), float(self.sweep_rad),
            float(self.radius), np.array(self.center), i, j,
        )  # fmt: skip

    def _evaluate(self, t: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        s, ds, dds = rest_to_rest(t / self.duration_s)
        th = self.start_angle_rad + self.sweep_rad * s
        dth = self.sweep_rad * ds / self.duration_s
        ddth = self.sweep_rad * dds / self.duration_s**2
        c, sn = np.cos(th), np.sin(th)
        in_plane = np.stack([c, sn], axis=1)
        d1 = np.stack([-sn, c], axis=1)
        d2 = np.stack([-c, -sn], axis=1)
        p = self.radius * in_plane
        v = self.radius * d1 * dth[:, None]
        a = self.radius * (d2 * dth[:, None] ** 2 + d1 * ddth[:, None])
        if len(self.center) == 2:
            return np.asarray(self.center) + p, v, a
        i, j = PLANES[self.plane]
        P, V, A = (np.zeros((t.size, 3)) for _ in range(3))
        P[:] = self.center
        P[:, i] += p[:, 0]
        P[:, j] += p[:, 1]
        V[:, i], V[:, j] = v[:, 0], v[:, 1]
        A[:, i], A[:, j] = a[:, 0], a[:, 1]
        return P, V, A


@dataclass(frozen=True)
class StraightLine(Trajectory):
    """A straight segment from ``start`` to ``end`` with the rest-to-rest time law.

    Attributes:
        start: Start point [m] (2 or 3 coordinates).
        end: End point [m], same length as ``start``.
        duration_s: Travel time [s].
        plane: For 2-coordinate points, the world plane they live in.
    """

    start: Sequence[float]
    end: Sequence[float]
    duration_s: float = 2.0
    plane: str = "xy"
    axes: tuple[int, ...] = field(init=False)

    def __post_init__(self) -> None:
        if len(self.start) != len(self.end) or len(self.start) not in (2, 3):
            raise PathError("start and end need the same number (2 or 3) of coordinates")
        if not self.duration_s > 0:
            raise PathError("duration must be positive")
        if self.plane not in PLANES:
            raise PathError(f"plane {self.plane!r} unknown", hint="use xy, xz or yz")
        axes = PLANES[self.plane] if len(self.start) == 2 else (0, 1, 2)
        object.__setattr__(self, "axes", axes)

    def _evaluate(self, t: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        a0, a1 = np.asarray(self.start, float), np.asarray(self.end, float)
        s, ds, dds = rest_to_rest(t / self.duration_s)
        d = a1 - a0
        return (
            a0 + s[:, None] * d,
            (ds / self.duration_s)[:, None] * d,
            (dds / self.duration_s**2)[:, None] * d,
        )


@dataclass(frozen=True, eq=False)
class WaypointPath(Trajectory):
    """A path through timed waypoints, interpolated by a C2 cubic spline.

    The spline has zero velocity at both ends (clamped), so the arm starts and ends at
    rest; after the last waypoint the end point is held.

    Attributes:
        times_s: Strictly increasing waypoint times [s], shape (N,), N >= 2.
        points: Waypoints [m], shape (N, l) with l = 2 (in ``plane``) or 3.
        plane: For 2-column points, the world plane they live in.
        source: File the waypoints came from (for messages).
    """

    times_s: np.ndarray
    points: np.ndarray
    plane: str = "xy"
    source: str = "<waypoints>"
    axes: tuple[int, ...] = field(init=False)
    duration_s: float = field(init=False)

    def __post_init__(self) -> None:
        from scipy.interpolate import CubicSpline

        t = np.asarray(self.times_s, dtype=float)
        p = np.asarray(self.points, dtype=float)
        if t.ndim != 1 or t.size < 2:
            raise PathError("needs at least two waypoints", file=self.source)
        if p.ndim != 2 or p.shape[0] != t.size or p.shape[1] not in (2, 3):
            raise PathError(
                f"points must have shape (N, 2) or (N, 3), got {p.shape}", file=self.source
            )
        bad = ~np.isfinite(t) | ~np.all(np.isfinite(p), axis=1)
        if np.any(bad):
            raise PathError(
                "waypoint is not finite (NaN or inf)",
                file=self.source,
                row=int(np.flatnonzero(bad)[0]) + 1,
            )
        steps = np.diff(t)
        if np.any(steps <= 0):
            raise PathError(
                "time is not strictly increasing",
                file=self.source,
                row=int(np.flatnonzero(steps <= 0)[0]) + 2,
                column="t",
            )
        if self.plane not in PLANES:
            raise PathError(f"plane {self.plane!r} unknown", hint="use xy, xz or yz")
        object.__setattr__(self, "axes", PLANES[self.plane] if p.shape[1] == 2 else (0, 1, 2))
        object.__setattr__(self, "duration_s", float(t[-1]))
        object.__setattr__(self, "_t0", float(t[0]))
        object.__setattr__(self, "_spline", CubicSpline(t, p, bc_type="clamped", axis=0))

    def _evaluate(self, t: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        spline = self._spline  # type: ignore[attr-defined]
        tc = np.clip(t, self._t0, self.duration_s)  # type: ignore[attr-defined]
        inside = ((t >= self._t0) & (t <= self.duration_s))[:, None]  # type: ignore[attr-defined]
        return spline(tc), spline(tc, 1) * inside, spline(tc, 2) * inside


def warm_up() -> None:
    """Load (the first time on a machine: compile) this module's compiled sampler."""
    _circle_positions(np.linspace(0.0, 1.0, 3), 1.0, 0.0, np.pi, 1.0, np.zeros(3), 0, 1)


register_warm_up(__name__, warm_up)
