"""Joint position and velocity limits in the plan: an active set of penalty rows.

The limits come from the robot (:class:`~predictive_control.model.joint_limits.JointLimits`:
the file's, overridden or off). Like the torque box (:mod:`.torque_limits`), the
multi-segment plan sees them through an active set (:class:`JointActiveSet`): where a
plan's position of coordinate j leaves ``[lower + margin, upper - margin]`` on segment k,
the next plan of the section adds the row ``w_p (q_j - q_target)`` with the target on that
edge to segment k (:func:`~predictive_control.problem.costs.add_joint_limit_rows`); likewise
``w_v (q'_j - v_target)`` where its velocity leaves ``+-(v_max - margin_v)``. A row is
dropped again where the penalised motion comes back inside. A plan that stays inside
never sees a row: it is the unconstrained plan, bit for bit.

A binding penalty leaves the penalised optimum a little beyond its target (the pull of
the tracking term over the row's weight); when the plan still leaves the edge by more
than :data:`SHIFT_TOL` of the margin, the target is moved inward by that excess and the
section planned again (at most ``max_limit_iterations`` plans, shared with the torque
box). On a passive coordinate the rows act through the coupling (Eq. (3)): the motors
hold it inside where they can; where they cannot, the run's status says so.

**The margins.** The applied motion is the plant's answer to the plan's torque; between
two re-plans it differs from the planned motion by the linearisation error of the plan
and, on a real robot, by the model error. The margin is what keeps it inside:
``margin = min(MARGIN_FRACTION x (upper - lower), MARGIN_MAX)`` for positions (2 % of the
range, at most 10 mrad: 4 mrad on a +-0.1 rad joint) and likewise for velocities. On the
series-elastic case of ``docs/own_loop.md`` the measured motion used 3.5 of its 4 mrad.
"""

from __future__ import annotations

import math

import numpy as np

from ..model.joint_limits import JointLimits
from ..solvers.compiled import samples_leave_edges

MARGIN_FRACTION = 0.02
"""The plan's margin inside a range, as a fraction of its width (positions) or of v_max
(velocities): covers the penalty's residual excess and the applied motion's departure
from the plan between re-plans (module docstring)."""
MARGIN_MAX = 0.01
"""Largest position margin [rad or m]: the plan's departure from the applied motion does
not grow with the width of a range (a +-pi joint keeps 10 mrad, not 0.13 rad)."""
VELOCITY_MARGIN_MAX = 0.05
"""Largest velocity margin [rad/s or m/s]."""
SHIFT_TOL = 0.1
"""A target is moved inward when the penalised plan leaves its edge by more than this
fraction of the margin."""
WINDOW_FRACTION = 0.5
"""Position rows enter only on the first half of the horizon's segments, the end of a plan
being its least determined part. Measured on the series-elastic case (docs/own_loop.md):
with rows on every segment its motor 1 reached 0.54 rad/s against 0.2, with the first
half 0.19."""
VELOCITY_WINDOW = 0.5
"""Velocity rows enter only on the first half of the segments (a quarter was tried: the
series-elastic motor then left its speed limit by 0.9 rad/s)."""

SHIFT_GAIN = 1.0
"""The fraction of a penalised plan's excess by which its target moves inward per plan
(0.5 was tried on the series-elastic case: the position left its range by 32 mrad)."""
LEAVE_FRACTION = 0.25
"""An active row is dropped when the penalised plan's extreme on its segment lies this
fraction of the margin inside its target."""
POSITION_WEIGHT = 2.0e4
"""Largest w_p of an active position row [1/rad]: far above the tracking term's pull on a
joint (w_r x lever ~ 1e3 per rad at 0.5 m)."""
VELOCITY_WEIGHT = 2.0e3
"""Largest w_v of an active velocity row [s/rad]."""
MODE_GROWTH = 10.0
"""Largest h x rate of the optimal modes a row adds on a segment of length h (half of
:data:`~predictive_control.control.multisegment_settings.MAX_SEGMENT_GROWTH`, which the junction
system resolves). Against the effort term w_tau m_j q_j'', with m_j = 1 / (M^-1)_jj the inertia
coordinate j has with every other joint free (a motor on a light rotor behind a spring
feels its rotor only), a position row adds the rate sqrt(w_p / (w_tau m_j)) and a
velocity row w_v / (w_tau m_j); each weight is capped so that its rate stays within
MODE_GROWTH / h (:func:`row_weights`)."""


def row_weights(inertia: np.ndarray, w_tau: float, segment_s: float) -> tuple[np.ndarray, ...]:
    """(w_p, w_v) per coordinate [1/rad], [s/rad], shape (f,) each: the largest weights
    whose modes stay within :data:`MODE_GROWTH` over a segment, at most
    :data:`POSITION_WEIGHT` and :data:`VELOCITY_WEIGHT`.

    Args:
        inertia: m_j = 1 / (M^-1)_jj at the neutral configuration [kg m^2], shape (f,).
        w_tau: The effort weight [1/(N m)].
        segment_s: The segment length h [s].
    """
    rate = MODE_GROWTH / segment_s
    scale = w_tau * np.asarray(inertia, dtype=float)
    return np.minimum(POSITION_WEIGHT, rate**2 * scale), np.minimum(VELOCITY_WEIGHT, rate * scale)


class JointActiveSet:
    """Which (segment, coordinate) pairs carry the joint-limit rows, and their targets.

    Args:
        limits: The robot's joint limits.
        segments: K.
        weights: (w_p, w_v) per coordinate (:func:`row_weights`), shapes (f,).
        velocity_rows: Plan with the velocity rows too (False: the velocity limits are
            only checked).
    """

    def __init__(
        self,
        limits: JointLimits,
        segments: int,
        weights: tuple[np.ndarray, ...],
        velocity_rows: bool = True,
    ):
        self.limits = limits
        f = limits.lower.size
        rows = limits.q_index >= 0
        width = np.where(rows, limits.upper - limits.lower, np.inf)
        margin = np.where(np.isfinite(width), np.minimum(MARGIN_FRACTION * width, MARGIN_MAX), 0.0)
        self.position_margin = margin
        """The plan's margin inside each position range [rad or m], shape (f,)."""
        self.velocity_margin = np.where(
            np.isfinite(limits.velocity),
            np.minimum(MARGIN_FRACTION * limits.velocity, VELOCITY_MARGIN_MAX),
            0.0,
        )
        """The plan's margin inside each velocity limit [rad/s or m/s], shape (f,)."""
        self._hi = np.where(rows, limits.upper - margin, np.inf)
        self._lo = np.where(rows, limits.lower + margin, -np.inf)
        self._vmax = limits.velocity - self.velocity_margin
        self._position_rows = rows & limits.has_position
        self._velocity_rows = limits.has_velocity & bool(velocity_rows)
        self._q_index = np.array(limits.q_index, dtype=np.int64)  # (writable: the kernel's)
        self.window = np.arange(segments) < math.ceil(WINDOW_FRACTION * segments)
        """The segments where a position row may enter (the first part of the horizon)."""
        self.velocity_window = np.arange(segments) < math.ceil(VELOCITY_WINDOW * segments)
        """The segments where a velocity row may enter."""
        self.sign_p = np.zeros((segments, f))
        """+1 (upper edge active), -1 (lower) or 0 per segment and coordinate."""
        self.target_p = np.zeros((segments, f))
        self.sign_v = np.zeros((segments, f))
        self.target_v = np.zeros((segments, f))
        self._empty = True  # (whether sign_p and sign_v are all zero: set where they change)

        self.position_weight, self.velocity_weight = weights
        self.bound: set[tuple[str, str]] = set()
        """(joint, "position" or "velocity") of every row that entered since the start of
        the run: the limits that bound the plans."""

    @property
    def any(self) -> bool:
        """Whether some coordinate is limited at all."""
        return bool(self._position_rows.any() or self._velocity_rows.any())

    @property
    def empty(self) -> bool:
        """Whether no row is active (asked twice per plan: kept, not recomputed)."""
        return self._empty

    def clear(self) -> None:
        for array in (self.sign_p, self.target_p, self.sign_v, self.target_v):
            array[:] = 0.0
        self.bound.clear()
        self._empty = True

    def terms(self, q_start: np.ndarray) -> dict[str, np.ndarray]:
        """The joint-limit rows' data of a section starting at q_start (nq,)
        (``SectionLinearisation.arrays``' keywords)."""
        x0 = self.limits.positions(q_start)
        x0 = np.where(np.isfinite(x0), x0, 0.0)
        active_p = self.sign_p != 0
        active_v = self.sign_v != 0
        return {
            "joint_limits": (
                self.position_weight[None, :] * active_p,
                np.where(active_p, x0[None, :] - self.target_p, 0.0),
                self.velocity_weight[None, :] * active_v,
                np.where(active_v, self.target_v, 0.0),
            )
        }

    def update(self, positions: np.ndarray, velocities: np.ndarray) -> bool:
        """Add the pairs whose planned motion leaves its edge, move the targets of the
        active ones that still leave it, drop those back inside; True when anything
        changed.

        Args:
            positions: The plan's coordinates at a few times of each segment, (K, S, f)
                (NaN for coordinates without a position).
            velocities: The plan's velocities there, (K, S, f).
        """
        changed = False
        high, low = np.max(positions, axis=1), np.min(positions, axis=1)
        changed |= _update(self.sign_p, self.target_p, high, low, self._hi, self._lo,
                           self.position_margin, self._position_rows, self.window)  # fmt: skip
        vhigh, vlow = np.max(velocities, axis=1), np.min(velocities, axis=1)
        changed |= _update(self.sign_v, self.target_v, vhigh, vlow, self._vmax, -self._vmax,
                           self.velocity_margin, self._velocity_rows,
                           self.velocity_window)  # fmt: skip
        for kind, sign in (("position", self.sign_p), ("velocity", self.sign_v)):
            for j in np.flatnonzero(np.any(sign != 0, axis=0)):
                self.bound.add((self.limits.names[j], kind))
        self._empty = not (self.sign_p.any() or self.sign_v.any())
        return changed

    def beyond(self, positions: np.ndarray, velocities: np.ndarray) -> bool:
        """Whether a plan's samples (as :meth:`update`) leave an edge anywhere (the quick
        test of a plan with no row active), on the segments where rows may enter."""
        positions, velocities = positions[self.window], velocities[self.velocity_window]
        with np.errstate(invalid="ignore"):
            p = self._position_rows
            if p.any():
                if np.any(positions[:, :, p] > self._hi[p]) or np.any(
                    positions[:, :, p] < self._lo[p]
                ):
                    return True
            v = self._velocity_rows
            return bool(v.any() and np.any(np.abs(velocities[:, :, v]) > self._vmax[v]))

    def plan_leaves(self, plan) -> bool:
        """:meth:`beyond` on a plan's :func:`sample_states`, in one compiled call (the
        quick test after every plan while no row is active)."""
        lay = plan.layout
        samples = tuple(np.ascontiguousarray(W, dtype=float) for W in sample_states(plan, True))
        return samples_leave_edges(
            samples, np.asarray(plan.q_start, dtype=float), self._q_index, lay.y0.start,
            lay.y1.start, self._hi, self._lo, self._vmax, self._position_rows,
            self._velocity_rows, self.window, self.velocity_window,
        )  # fmt: skip


def _update(sign, target, high, low, hi, lo, margin, rows, window, shift=True) -> bool:
    """One active-set step for one kind of row (positions or velocities), in place;
    ``shift``: move the targets of active rows that still leave their edge."""
    new = sign.copy()
    tol = SHIFT_TOL * margin[None, :] if shift else np.inf
    with np.errstate(invalid="ignore"):
        enter_hi = window[:, None] & rows & (sign == 0) & (high > hi[None, :])
        enter_lo = window[:, None] & rows & (sign == 0) & (low < lo[None, :]) & ~enter_hi
        new[enter_hi], new[enter_lo] = 1.0, -1.0
        target[enter_hi] = np.broadcast_to(hi, target.shape)[enter_hi]
        target[enter_lo] = np.broadcast_to(lo, target.shape)[enter_lo]
        # Active rows whose plan still leaves the edge: move the target inward by the excess.
        over_hi = (sign > 0) & (high - hi[None, :] > tol)
        over_lo = (sign < 0) & (lo[None, :] - low > tol)
        target[over_hi] -= SHIFT_GAIN * (high - hi[None, :])[over_hi]
        target[over_lo] += SHIFT_GAIN * (lo[None, :] - low)[over_lo]
        # (never past the middle of the range: a weak row asks for the edge, not beyond)
        middle = np.where(np.isfinite(hi + lo), 0.5 * (hi + lo), 0.0)[None, :]
        target[:] = np.where(sign > 0, np.maximum(target, middle), target)
        target[:] = np.where(sign < 0, np.minimum(target, middle), target)
        leave = ((sign > 0) & (high < target - LEAVE_FRACTION * margin[None, :])) | (
            (sign < 0) & (low > target + LEAVE_FRACTION * margin[None, :])
        )
    new[leave] = 0.0
    target[leave] = 0.0
    changed = bool(np.any(new != sign) or over_hi.any() or over_lo.any())
    sign[:] = new
    return changed


def sample_states(plan, rows: bool = False) -> tuple[np.ndarray, ...]:
    """A multi-segment plan's states at the start, quarter points and end of every
    segment: five arrays (K, >= nz); ``rows``: the quarter points' as the plan holds them
    (:meth:`~predictive_control.solvers.multisegment_plan.MultiSegmentPlan.rows_in_segments`:
    whole rows w_k, C-contiguous where the section solve gave them, not sliced to z)."""
    h = plan.segment_s
    at = plan.rows_in_segments if rows else plan.states_in_segments
    return (plan.starts, at(0.25 * h), at(0.5 * h), at(0.75 * h), plan.ends())


def plan_samples(plan, limits: JointLimits) -> tuple[np.ndarray, np.ndarray]:
    """A multi-segment plan's coordinates and velocities at the start, quarter points and
    end of every segment, shapes (K, 5, f) each (positions NaN where a coordinate has
    none)."""
    lay = plan.layout
    Z = np.stack([W[:, : plan.nz] for W in sample_states(plan)], axis=1)
    rows = limits.q_index >= 0
    q0 = np.zeros(limits.lower.size)
    q0[rows] = plan.q_start[limits.q_index[rows]]
    positions = np.where(rows[None, None, :], q0[None, None, :] + Z[:, :, lay.y0], np.nan)
    return positions, Z[:, :, lay.y1]


__all__ = ["MARGIN_FRACTION", "JointActiveSet", "plan_samples", "row_weights", "sample_states"]
