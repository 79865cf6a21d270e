"""The constant terms of a section's linear models along a predicted motion
(``MultiSegmentSettings.affine_terms = "plan"``).

A segment's linear models (Eqs. (20)-(27)) are first-order Taylor polynomials of the
nonlinear rows about the segment's point x_k: along a motion x(s) their error grows like
|x(s) - x_k|^2 over the segment, which is why the multi-segment plan's accuracy follows
the number of linearisations per horizon. Here the Jacobians stay those of x_k, but the
constant terms are set so that the models equal the nonlinear rows along a predicted
motion x_p(s) (the shifted previous plan): the residual of every nonlinear row F,

    r(s) = F(x_p(s)) - [F(x_k) + F'(x_k) (x_p(s) - x_k)],

is sampled along x_p on a uniform grid of each segment and fitted on the segment's basis,
like the reference (Eqs. (22)-(23)), into P_E and P_g. The shifted previous plan ends dt_a
before the section: the last segment's fit leaves out its samples beyond that end (a plan
held at its end state there put the TCP residual of 5 ms earlier at the horizon: 4x the
RMS on the flexible arm). The rows F are the TCP position of
the tracking rows, M q'' + h of the effort, torque-limit and constraint rows (Eqs. (3),
(5)) and the static force of the static-effort rows; the posture, velocity, joint-limit
and trust rows are linear. The model error along the new plan x(s) is then of order
|x(s) - x_p(s)| |x_p(s) - x_k| instead of |x(s) - x_k|^2: with one linearisation per
section and a richer basis the plan is as accurate as with many linearisations
(``docs/peer_acados_flexible.json``).
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

from ..errors import SettingsError
from .basis import BasisOnInterval

MAX_SUBSTEPS = 8
"""Most sample steps per application interval the grid may take."""


class SampleGrid:
    """The sample times of a section's segments: s_j = j step, j = 0 .. K h / step, with
    the step a whole fraction of both the segment length h and the shift dt_a (so that a
    plan's states there come from its stage-state recursions) and at least
    ``2 n + 2`` samples per segment for the n basis functions besides those of one shift.

    Args:
        basis: The basis on one segment [0, h].
        segments: K.
        shift_s: The application interval dt_a [s] by which the previous plan is shifted.

    Raises:
        SettingsError: No step of at most :data:`MAX_SUBSTEPS` per dt_a divides h.
    """

    def __init__(self, basis: BasisOnInterval, segments: int, shift_s: float):
        h, n = basis.length, basis.size
        for r in range(1, MAX_SUBSTEPS + 1):
            per_segment = h * r / shift_s
            if abs(per_segment - round(per_segment)) <= 1e-9 * per_segment:
                if round(per_segment) >= 2 * n + 2 + r:
                    break
        else:
            raise SettingsError(
                "affine_terms", "plan",
                f"the segment length {h:g} s must be a multiple of dt_apply_s / r for some "
                f"r <= {MAX_SUBSTEPS} (e.g. a whole number of application intervals)",
            )  # fmt: skip
        self.step_s = shift_s / r
        """Sample step [s]."""
        self.per_segment = round(per_segment)
        """Steps per segment."""
        self.shift_steps = r
        """Steps per application interval."""
        self.segments = segments
        sigma = np.arange(self.per_segment + 1) * self.step_s
        self._Phi = basis.values(sigma)  # (samples, n)
        self.fit = self._fit(0)
        """(samples, n): the least-squares coefficients of samples F (rows, samples) on the
        basis are F @ fit."""
        self._tails = {0: self.fit}

    def _fit(self, dropped: int) -> np.ndarray:
        """The fit matrix without the last ``dropped`` samples (their rows zero)."""
        keep = self._Phi.shape[0] - dropped
        fit = np.zeros_like(self._Phi)
        fit[:keep] = np.linalg.pinv(self._Phi[:keep]).T
        return fit

    def fit_of(self, k: int, beyond: int) -> np.ndarray:
        """Segment k's fit matrix when the section's last ``beyond`` samples lie beyond
        the sampled plan's end (left out of the last segment's fit)."""
        if k < self.segments - 1 or beyond == 0:
            return self.fit
        fit = self._tails.get(beyond)
        if fit is None:
            fit = self._tails[beyond] = self._fit(beyond)
        return fit

    @property
    def count(self) -> int:
        """Samples of a section (segments share their end samples)."""
        return self.segments * self.per_segment + 1

    def first_index(self, shift_s: float) -> int:
        """The stage index j of a plan whose state at j step is the section's first sample,
        for a plan that started ``shift_s`` before the section."""
        j = shift_s / self.step_s
        if abs(j - round(j)) > 1e-9 * max(j, 1.0):
            raise ValueError(f"shift {shift_s} s is not a multiple of the step {self.step_s} s")
        return round(j)


class PlanSamples(NamedTuple):
    """A predicted motion at a :class:`SampleGrid`'s times (q, q', q''), shapes
    (count, nq), (count, f), (count, f), the grid, and how many of the last samples lie
    beyond the end of the plan they come from (not fitted)."""

    Q: np.ndarray
    V: np.ndarray
    A: np.ndarray
    grid: SampleGrid
    beyond: int = 0


def add_plan_residuals(arrays, lin, samples: PlanSamples, ID: np.ndarray, R: np.ndarray,
                       Y: np.ndarray, G: np.ndarray | None, layout: dict) -> None:  # fmt: skip
    """Add the fitted residuals of the module docstring to P_E, P_g (and the terminal
    rows' P) of a section's arrays, in place.

    Args:
        arrays: The section's :class:`~predictive_control.problem.linearisation.SectionArrays`.
        lin: Its :class:`~predictive_control.problem.linearisation.PointModels` (ID with the
            disturbance estimate already subtracted).
        samples: The motion x_p at the grid's times.
        ID: M q'' + h at the samples, minus the same disturbance estimate [N m], (count, f).
        R: The output frame's position at the samples [m], (count, 3).
        Y: The samples' deviations q (-) q_ref [rad], (count, f).
        G: The static force at the samples [N m], (count, f), with the static-effort rows;
            else None.
        layout: ``axes`` (l,), ``w_r``, ``w_tau``, ``Tm`` (m, f), ``Tu`` (p, f), the row
            slices ``tracking``, ``effort`` and ``limits`` (or None), ``limit_w`` (K, m),
            ``terminal_scale``.
    """
    grid = samples.grid
    K, per = grid.segments, grid.per_segment
    axes, Tm, limits = layout["axes"], layout["Tm"], layout["limits"]
    l, f = axes.shape[0], Y.shape[1]
    M = np.triu(lin.M) + np.swapaxes(np.triu(lin.M, 1), -1, -2)
    jacobian = np.concatenate([lin.Dq, lin.Dv, M], axis=2)  # (K, f, 3 f): on (y, y', y'')
    for k in range(K):
        j = slice(k * per, (k + 1) * per + 1)
        dx = np.hstack([Y[j] - lin.Y[k], samples.V[j] - lin.V[k], samples.A[j] - lin.Acc[k]])
        res = np.empty((dx.shape[0], l + 2 * f))  # [TCP, M q'' + h, effort's force]
        res[:, :l] = R[j][:, axes] - lin.R[k, axes] - dx[:, :f] @ lin.J[k][axes].T
        res[:, l : l + f] = ID[j] - lin.ID[k] - dx @ jacobian[k].T
        res[:, l + f :] = res[:, l : l + f]
        if G is not None:  # (tau - tau_s(q): the static force's residual removed)
            res[:, l + f :] -= G[j] - lin.G[k] - dx[:, :f] @ lin.dG[k].T
        C = res.T @ grid.fit_of(k, samples.beyond)  # (l + 2 f, n): fitted on the basis
        arrays.P_E[k, layout["tracking"]] -= layout["w_r"] * C[:l]
        arrays.P_E[k, layout["effort"]] += layout["w_tau"] * (Tm @ C[l + f :])
        if limits is not None:
            arrays.P_E[k, limits] += layout["limit_w"][k][:, None] * (Tm @ C[l : l + f])
        arrays.P_g[k] += layout["Tu"] @ C[l : l + f]
    arrays.terminal_P[:] = layout["terminal_scale"] * arrays.P_E[K - 1, :l]
