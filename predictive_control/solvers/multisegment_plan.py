"""The plan of one multi-segment section: K linked segment solutions.

A :class:`MultiSegmentPlan` (made by
:class:`~predictive_control.solvers.multisegment.SectionSolver`) holds each segment's
augmented system and start state; it evaluates the optimal motion anywhere in the section
(exactly: Van Loan's augmented exponential, by the compiled series of
:mod:`~predictive_control.solvers.compiled.expm`) and checks its own residuals in the
equations of the numpy reference.
"""

from __future__ import annotations

from functools import cached_property
from typing import TYPE_CHECKING, NamedTuple

import numpy as np

from ..compiled import jit_exact, register_warm_up
from . import compiled as kernels
from .junction_system import JunctionSystem

if TYPE_CHECKING:
    from .reference import ReferenceSolve


class TorqueModel(NamedTuple):
    """tau ~ T_m (M y'' + D_v y' + D_q y + c) on each segment (Eq. (5) linearised).

    Attributes:
        torque_map: T_m = H_a^+ T_a, (m, f).
        mass, d_dv, d_dq: M and the derivatives of ID at the segments' points, (K, f, f).
        constant: c, the constant part of the linearised ID, (K, f).
    """

    torque_map: np.ndarray
    mass: np.ndarray
    d_dv: np.ndarray
    d_dq: np.ndarray
    constant: np.ndarray


class MultiSegmentPlan:
    """The optimal motion of one section, K segments; evaluate at any s in [0, H].

    Attributes:
        augmented: [[A_k, P_k], [0, D]] per segment, shape (K, nz + n, nz + n).
        flow: e^{h [[A_k, P_k], [0, D]]} applied to [I; 0] and to [0; phi(0)] per segment,
            shape (K, nz + n, nz + 1): w_k(h) = flow[k, :, :nz] z_k(0) + flow[k, :, nz].
        starts: Augmented start states w_k(0) = [z_k(0); phi(0)], shape (K, nz + n).
        segment_s: Segment length h [s].
        q_start: Configuration y is measured from (section start), shape (nq,).
        layout: Index slices of z.
        coefficients: (alpha_E, beta_E, gamma_E, P_E) of Eq. (26) per segment.
        basis: The basis on one segment.
        balance: Balancing diagonal of the exponentials (powers of two), shape (nz + n,).
        torque_rows: Rows of E holding w_tau * tau.
    """

    def __init__(
        self,
        *,
        augmented: np.ndarray,
        flow: np.ndarray,
        starts: np.ndarray,
        segment_s: float,
        q_start: np.ndarray,
        layout,
        coefficients: tuple[np.ndarray, ...],
        basis,
        balance: np.ndarray,
        torque_rows: slice,
        reference,
        states_at: dict[float, np.ndarray],
        consistency_gap: float,
        torque_model: TorqueModel | None = None,
    ):
        self.augmented = augmented
        self.flow = flow
        self.starts = starts
        self.segment_s = segment_s
        self.q_start = q_start
        self.layout = layout
        self.coefficients = coefficients
        self.basis = basis
        self.balance = balance
        self.torque_rows = torque_rows
        self.nz = layout.size
        self._reference = reference
        self._step_cache: dict[float, np.ndarray] = {}
        self.states_at = states_at
        """w_k(sigma) of every segment at some local times sigma [s] (from the series of
        the flows), shape (K, nz + n) each."""
        self.consistency_gap = consistency_gap
        """max_k |y_plan(middle of segment k) - y_k| [rad]: how far the plan strays from
        the points its linear models were built at (tangent space)."""
        self.torque_model = torque_model
        """The linear model of the torque on each segment (:class:`TorqueModel`), or None."""
        self._ends: np.ndarray | None = None

    @cached_property
    def reference(self) -> ReferenceSolve:
        """The same section by the numpy modules (for residual checks and tests)."""
        ref = self._reference
        return ref() if callable(ref) else ref

    @property
    def system(self):
        """Euler-Lagrange systems of all segments (numpy reference, leading axis K)."""
        return self.reference.system

    @property
    def junction(self) -> JunctionSystem:
        """The junction system, assembled densely by the reference path."""
        return self.reference.junction

    @property
    def terminal(self):
        """(R_t, c_t) of the terminal cost's gradient in the end condition, or None."""
        return self.reference.terminal

    @property
    def solution(self) -> np.ndarray:
        """This plan's segment start states Z, shape (K nz,)."""
        return self.starts[:, : self.nz].ravel()

    @property
    def n_segments(self) -> int:
        """K."""
        return self.starts.shape[0]

    @property
    def horizon_s(self) -> float:
        """H [s]."""
        return self.segment_s * self.n_segments

    def locate(self, s: float) -> tuple[int, float]:
        """Segment index and local time of section time s."""
        k = min(max(int(s // self.segment_s), 0), self.n_segments - 1)
        return k, s - k * self.segment_s

    def ends(self) -> np.ndarray:
        """Augmented states at the segment ends w_k(h), shape (K, nz + n) (computed once
        and shared: not to be written to; writable, as the compiled limit test takes the
        samples as one array type)."""
        if self._ends is None:
            self._ends = _segment_ends(self.flow, self.starts, self.nz)
        return self._ends

    def states_in_segments(self, sigma: float) -> np.ndarray:
        """z_k(sigma) of every segment for one local time sigma in [0, h], shape (K, nz)."""
        K, nz = self.n_segments, self.nz
        for s, W in self.states_at.items():
            if abs(s - sigma) <= 1e-12 * self.segment_s:
                return W[:, :nz]
        w = kernels.states_in_segments(self.augmented, self.starts, np.full(K, sigma), self.balance)
        return w[:, : self.nz]

    def rows_in_segments(self, sigma: float) -> np.ndarray:
        """:meth:`states_in_segments` as held: the whole rows w_k(sigma) of
        :attr:`states_at` where it has sigma (no slice, no copy; not to be written to),
        else :meth:`states_in_segments`; shape (K, >= nz)."""
        for s, W in self.states_at.items():
            if abs(s - sigma) <= 1e-12 * self.segment_s:
                return W
        return self.states_in_segments(sigma)

    def torque_samples(self) -> np.ndarray:
        """The linearised torque at the start, middle and end of every segment [N m],
        shape (K, 3, m) (needs :attr:`torque_model`)."""
        model, lay = self.torque_model, self.layout
        mids = self.states_in_segments(0.5 * self.segment_s)
        return kernels.torque_samples(
            model.torque_map, model.mass, model.d_dv, model.d_dq, model.constant,
            self.starts, np.ascontiguousarray(mids), self.flow, lay.y2.start, lay.y1.start,
            lay.y0.start,
        )  # fmt: skip

    def state(self, s: float) -> np.ndarray:
        """z(s)."""
        return self.states(np.array([s]))[0]

    def states(self, s: np.ndarray) -> np.ndarray:
        """z at several section times, shape (N, nz)."""
        s = np.atleast_1d(np.asarray(s, dtype=float))
        loc = [self.locate(x) for x in s]
        ks = np.array([k for k, _ in loc], dtype=np.int64)
        sig = np.array([x for _, x in loc])
        w = kernels.states_in_segments(self.augmented[ks], self.starts[ks], sig, self.balance)
        return w[:, : self.nz]

    def state_near_start(self, s: float, step: float) -> np.ndarray:
        """z(s) for s = j * step inside segment 0 by cached propagation (plant path)."""
        j = s / step
        jr = round(j)
        if abs(j - jr) > 1e-6 or jr < 0 or (jr * step) > self.segment_s + 1e-12:
            return self.state(s)
        return self._stepped(step, jr + 1)[jr, : self.nz]

    def stage_states(self, count: int, step: float) -> np.ndarray:
        """z(j step) for j = 0 .. count - 1, shape (count, nz): :meth:`state_near_start`
        at each (the cached propagation inside segment 0, :meth:`states` beyond)."""
        end = self.segment_s + 1e-12  # state_near_start's last j: j step <= end
        inside = int(end // step) + 1
        while inside > 0 and (inside - 1) * step > end:
            inside -= 1
        while inside * step <= end:
            inside += 1
        inside = min(inside, count)
        Z = self._stepped(step, inside)[:inside, : self.nz]
        if inside == count:
            return Z
        return np.vstack([Z, self.states(np.arange(inside, count) * step)])

    def stage_points(
        self, first: int, count: int, step: float, q_start: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """The planned motion (q_start + y, y', y'') at s = j step, j = first .. first +
        count - 1, on a Euclidean configuration (nq = f, ``q_start`` (f,)), as
        C-contiguous arrays (count, f) each: :meth:`stage_states`' rows split by a
        compiled call (with the propagation where it is not cached yet), the same numbers
        as slicing them and adding q_start."""
        lay, end = self.layout, first + count
        offsets = (lay.y0.start, lay.y1.start, lay.y2.start)
        if (end - 1) * step > self.segment_s + 1e-12:  # beyond segment 0
            W = np.ascontiguousarray(self.stage_states(end, step))
            P = _split_states(W, first, count, q_start, *offsets)
        elif step not in self._step_cache:  # the propagation and the split in one call
            W, P = _chain_points(self.augmented[0], self.starts[0], step, self.balance,
                                 max(end, 1), first, count, q_start, *offsets)  # fmt: skip
            self._step_cache[step] = W
        else:
            P = _split_states(self._stepped(step, end), first, count, q_start, *offsets)
        return P[0], P[1], P[2]

    def _stepped(self, step: float, count: int) -> np.ndarray:
        """w(j step) in segment 0 for j = 0 .. at least count - 1, each propagated from
        the one before and cached per step, shape (>= count, nz + n)."""
        count = max(count, 1)
        W = self._step_cache.get(step)
        if W is None:
            W = self._step_cache[step] = kernels.propagate_chain(
                self.augmented[0], self.starts[0], step, self.balance, count
            )
        elif W.shape[0] < count:
            more = kernels.propagate_chain(
                self.augmented[0], W[-1], step, self.balance, count - W.shape[0] + 1
            )
            W = self._step_cache[step] = np.vstack([W, more[1:]])
        return W

    def motion(self, s: float, step: float | None = None) -> tuple[np.ndarray, ...]:
        """(y, y', y'') of the planned motion at section time s."""
        z = self.state(s) if step is None else self.state_near_start(s, step)
        lay = self.layout
        return z[lay.y0], z[lay.y1], z[lay.y2]

    def error_vector(self, s: float, z: np.ndarray) -> np.ndarray:
        """E (Eq. (26)) of the segment holding s, at state z."""
        k, sigma = self.locate(s)
        aE, bE, cE, PE = (c[k] for c in self.coefficients)
        lay = self.layout
        phi = self.basis.values(sigma)
        return aE @ z[lay.y2] + bE @ z[lay.y1] + cE @ z[lay.y0] + PE @ phi

    def residuals(self) -> dict[str, float]:
        """Relative residuals of this plan in the reference system's equations.

        Returns:
            ``system``: the junction system's normwise backward error
            |A Z - b| / (|A| |Z| + |b|) (max norms); ``ode``: max relative
            residual of z' = A_k z + P_k phi at interior points (central differences);
            ``corners``: max jump of the continuity quantities at junctions relative to
            their size; ``end``: the final conditions at s = H relative to their terms'
            size; ``constraint``: the per-segment end conditions relative to their terms.
        """
        J = self.junction
        Z = self.solution
        scale = np.abs(J.A).sum(axis=1).max() * np.abs(Z).max() + np.abs(J.b).max()
        res_sys = float(np.abs(J.A @ Z - J.b).max() / max(scale, 1e-300))
        return {"system": res_sys, **self._equation_residuals()}

    def _equation_residuals(self) -> dict[str, float]:
        """The residuals of :meth:`residuals` but the junction system's."""
        h, nz, K = self.segment_s, self.nz, self.n_segments
        basis, system = self.basis, self.system
        ode = 0.0
        for k in range(K):
            for sigma in (0.3 * h, 0.7 * h):
                s = k * h + sigma
                eps = 1e-4 * h
                z = self.state(s)
                dz = (self.state(s + eps) - self.state(s - eps)) / (2 * eps)
                rhs = system.A_fof[k] @ z + system.P_fof[k] @ basis.values(sigma)
                ode = max(ode, np.linalg.norm(dz - rhs) / max(np.linalg.norm(rhs), 1e-12))
        rows = system.boundary_rows()
        ends = self.ends()[:, :nz]
        phi0, phih = basis.values(0.0), basis.values(h)
        corners, end, g_max = 0.0, 0.0, 0.0
        for k in range(K):
            vals = {key: rows.R[key][k] @ ends[k] + rows.C[key][k] @ phih for key in rows.R}
            for key in system.end_keys:
                scale = np.linalg.norm(np.abs(rows.R[key][k]) @ np.abs(ends[k])) + 1e-12
                g_max = max(g_max, np.linalg.norm(vals[key]) / scale)
            if k + 1 < K:
                z0 = self.starts[k + 1, :nz]
                for key in system.continuity_keys:
                    other = rows.R[key][k + 1] @ z0 + rows.C[key][k + 1] @ phi0
                    scale = np.linalg.norm(vals[key]) + np.linalg.norm(other) + 1e-12
                    corners = max(corners, np.linalg.norm(vals[key] - other) / scale)
            else:
                if self.terminal is not None:  # p0 + dPhi/dy = 0 at s = H
                    vals["p0"] = vals["p0"] + self.terminal[0] @ ends[k] + self.terminal[1]
                # Relative to the largest term of the end conditions: a quantity that is
                # itself ~0 there (e.g. tau' under a rate penalty) has no scale of its own.
                keys = system.final_keys
                scale = max(
                    np.linalg.norm(np.abs(rows.R[key][k]) @ np.abs(ends[k])) for key in keys
                )
                for key in keys:
                    end = max(end, np.linalg.norm(vals[key]) / (scale + 1e-12))
        return {
            "ode": float(ode),
            "corners": float(corners),
            "end": float(end),
            "constraint": float(g_max),
        }


@jit_exact
def _segment_ends(flow, starts, nz):
    """w_k(h) = Phi_k w_k(0)[:nz] + gamma_k of every segment (``flow`` (K, N, nz + 1):
    [Phi_k | gamma_k]), shape (K, N): a loop, a fifth of the time of numpy's batched
    product on a 3DoF arm's section."""
    K, N = flow.shape[0], flow.shape[1]
    out = np.empty((K, N))
    for k in range(K):
        for i in range(N):
            acc = flow[k, i, nz]
            for j in range(nz):
                acc += flow[k, i, j] * starts[k, j]
            out[k, i] = acc
    return out


@jit_exact
def _split_states(W, first, count, q_start, y0, y1, y2):
    """(q_start + y, y', y'') of the states W[first : first + count] (y, y', y'' at
    the offsets y0, y1, y2 of z), shape (3, count, f): one array, each (count, f) block
    C-contiguous (for the stacked RNEA without copies)."""
    f = q_start.shape[0]
    out = np.empty((3, count, f))
    for r in range(count):
        for i in range(f):
            out[0, r, i] = q_start[i] + W[first + r, y0 + i]
            out[1, r, i] = W[first + r, y1 + i]
            out[2, r, i] = W[first + r, y2 + i]
    return out


@jit_exact
def _chain_points(A, w0, sigma, d, chain, first, count, q_start, y0, y1, y2):
    """:func:`propagate_chain <predictive_control.solvers.compiled.propagate_chain>` of
    ``chain`` states and :func:`_split_states` of rows first .. first + count - 1 in one
    call: (W (chain, N), (3, count, f))."""
    W = kernels.propagate_chain(A, w0, sigma, d, chain)
    return W, _split_states(W, first, count, q_start, y0, y1, y2)


def warm_up() -> None:
    """Load (the first time on a machine: compile) :func:`propagate_chain
    <predictive_control.solvers.compiled.propagate_chain>` and the stage points' split
    with a run's argument types (C-contiguous float64 arrays, Python floats and ints)."""
    A, w = np.zeros((2, 2)), np.ones(2)
    W = kernels.propagate_chain(A, w, 0.5, w, 2)
    _split_states(W, 0, 2, np.zeros(1), 0, 0, 1)
    _segment_ends(np.zeros((2, 3, 3)), np.zeros((2, 3)), 2)
    _chain_points(A, w, 0.5, w, 2, 0, 2, np.zeros(1), 0, 0, 1)


register_warm_up(__name__, warm_up)
