"""A reference that moves while the controller runs: a target seen by a camera, a part on
a conveyor, a path streamed point by point.

Every section reads its reference r_d(t) over the whole horizon
(:meth:`~predictive_control.problem.linearisation.SectionLinearisation.cost_data` samples
``trajectory.position`` at the fit times of every segment), so a moving target needs a
*prediction* over the horizon from what is known now:

* ``"hold"``: the last position given, held (r_d' = 0);
* ``"constant_velocity"``: r_d(t) = p + v (t - t_p) from the last position p and velocity v
  given at t_p (a velocity not given: estimated from the last two positions);
* ``"given"``: a path handed over with :meth:`MovingTarget.follow` (a Trajectory or a
  callable t -> position), e.g. a conveyor's known law or streamed waypoints.

:class:`MovingTarget` is a :class:`~predictive_control.task.trajectory.Trajectory`, so it
goes wherever a path does (``OwnLoopController``, ``track``). It is the one mutable
reference: each update replaces one immutable snapshot in a single assignment, so a
planning thread reads either the old or the new target, never half of each.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from typing import NamedTuple

import numpy as np

from ..errors import PathError
from .trajectory import PLANES, Trajectory

PREDICTIONS = ("hold", "constant_velocity", "given")


class _Snapshot(NamedTuple):
    t_s: float
    position: np.ndarray
    velocity: np.ndarray
    path: Callable[[np.ndarray], tuple[np.ndarray, np.ndarray, np.ndarray]] | None


class MovingTarget(Trajectory):
    """A target updated at run time, predicted over the horizon (module docstring).

    Args:
        position: The target now [m], 2 coordinates (in ``plane``) or 3.
        velocity: Its velocity [m/s] (default 0).
        prediction: "hold", "constant_velocity" or "given".
        plane: Plane of a 2-coordinate target.
        t_s: Time of ``position`` [s].
        duration_s: How long a run on it lasts by default (``track``'s duration is this
            + 2 s) [s].
    """

    def __init__(
        self,
        position: Sequence[float],
        velocity: Sequence[float] | None = None,
        *,
        prediction: str = "constant_velocity",
        plane: str = "xy",
        t_s: float = 0.0,
        duration_s: float = 0.0,
    ):
        if prediction not in PREDICTIONS:
            raise PathError(f"prediction {prediction!r} unknown", hint=f"use one of {PREDICTIONS}")
        p = np.array(position, dtype=float)
        if p.ndim != 1 or p.size not in (2, 3):
            raise PathError("a target needs 2 or 3 coordinates [m]")
        if plane not in PLANES:
            raise PathError(f"plane {plane!r} unknown", hint="use xy, xz or yz")
        self.axes = PLANES[plane] if p.size == 2 else (0, 1, 2)
        self.prediction = prediction
        self.duration_s = float(duration_s)
        v = np.zeros_like(p) if velocity is None else self._vector(velocity, "velocity")
        self._snapshot = _Snapshot(float(t_s), p, v, None)
        self._previous: tuple[float, np.ndarray] | None = None

    def _vector(self, value, name: str) -> np.ndarray:
        x = np.array(value, dtype=float)
        if x.shape != (len(self.axes),) or not np.all(np.isfinite(x)):
            raise PathError(f"the target's {name} needs {len(self.axes)} finite values")
        return x

    def set(self, t_s: float, position: Sequence[float], velocity: Sequence[float] | None = None):
        """The target at time t_s [s]: position [m] and, optionally, velocity [m/s] (for
        ``constant_velocity`` without it: the difference of the last two positions)."""
        p = self._vector(position, "position")
        if velocity is not None:
            v = self._vector(velocity, "velocity")
        elif self._previous is not None and t_s > self._previous[0]:
            v = (p - self._previous[1]) / (t_s - self._previous[0])
        else:
            v = np.zeros_like(p)
        self._previous = (float(t_s), p)
        self._snapshot = _Snapshot(float(t_s), p, v, self._snapshot.path)

    def follow(self, path: Trajectory | Callable[[np.ndarray], np.ndarray]) -> None:
        """The prediction ``given``: follow ``path`` from now on (a Trajectory on the same
        axes, or a callable of an array of times (N,) returning positions (N, l))."""
        if isinstance(path, Trajectory):
            if tuple(path.axes) != tuple(self.axes):
                raise PathError(f"the path's axes {path.axes} are not the target's {self.axes}")
            evaluate = path.evaluate
        elif callable(path):
            evaluate = _differentiated(path)
        else:
            raise PathError("follow() takes a Trajectory or a callable t -> position")
        snap = self._snapshot
        self._snapshot = _Snapshot(snap.t_s, snap.position, snap.velocity, evaluate)

    def _evaluate(self, t: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        snap = self._snapshot  # (one read: a consistent target)
        n, l = t.size, snap.position.size
        if self.prediction == "given" and snap.path is not None:
            return snap.path(t)
        zeros = np.zeros((n, l))
        if self.prediction == "hold":
            return np.broadcast_to(snap.position, (n, l)).copy(), zeros, zeros.copy()
        dt = (t - snap.t_s)[:, None]
        return snap.position + dt * snap.velocity, np.tile(snap.velocity, (n, 1)), zeros


def _differentiated(path: Callable[[np.ndarray], np.ndarray]):
    """(p, p', p'') of a position callable by central differences (step 1 ms: a smooth
    path's second derivative to ~1e-6 relative)."""
    h = 1e-3

    def evaluate(t: np.ndarray):
        t = np.atleast_1d(np.asarray(t, dtype=float))
        p = np.asarray(path(t), dtype=float)
        pp, pm = np.asarray(path(t + h), dtype=float), np.asarray(path(t - h), dtype=float)
        if not (np.all(np.isfinite(p)) and math.isfinite(float(np.sum(pp + pm)))):
            raise PathError("the given path returned values that are not finite")
        return p, (pp - pm) / (2 * h), (pp - 2 * p + pm) / h**2

    return evaluate


__all__ = ["PREDICTIONS", "MovingTarget"]
