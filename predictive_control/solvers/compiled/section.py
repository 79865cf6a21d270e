"""One multi-segment section solved in one compiled call (numba).

:func:`plan_section` takes the section's coefficients
(:class:`~predictive_control.problem.linearisation.SectionArrays`, built by the problem
stage from every cost term) and the segment constants (:class:`SegmentData`), and returns
a :class:`CompiledPlan`: the Euler-Lagrange system of every segment
(:mod:`.euler_lagrange`), the segment flows (:mod:`.shift_flow`), the junction solve
(:mod:`.junction`, :mod:`.elimination`) and the states inside the segments that the next section's
linearisation points and the consistency check need. The numpy modules
(:mod:`~predictive_control.problem.euler_lagrange`,
:mod:`~predictive_control.solvers.junction_system`) are the reference it is tested
against, stage by stage.
"""

from __future__ import annotations

import os
from typing import NamedTuple

import numpy as np

from ...compiled import jit
from .elimination import solve_junctions_blocked
from .euler_lagrange import OK, SINGULAR_JUNCTION, euler_lagrange
from .expm import balance, balanced_stack, states_within_batched
from .junction import junction_rows
from .shift_flow import segment_flow_shifted, shared_segment_flow
from .stiff_flow import flows_direct
from .torque_rate import torque_rate_system


class SegmentData(NamedTuple):
    """What every segment of a section shares, and the section's start.

    Attributes:
        D: Basis derivative matrix (n, n); h: segment length [s].
        phi0, phih: phi(0), phi(h), (n,).
        v0: Measured velocity q'_s at the section start [rad/s], (f,).
        thetas: Fractions of a segment at which every segment's state is wanted too;
            the first must be 1/2 (or none: no states, and the gap is NaN).
        Y: Deviations y_k of the linearisation points, (K, f) (for the consistency gap).
        phi_starts: Empty (0, n): independent segments; or phi(kh) of every segment, (K, n),
            when the segments are one linearisation on sub-intervals (their forcing P_k =
            P e^{kh D}): then one series gives every flow
            (:func:`~.shift_flow.shared_segment_flow`).
    """

    D: np.ndarray
    h: float
    phi0: np.ndarray
    phih: np.ndarray
    v0: np.ndarray
    thetas: np.ndarray
    Y: np.ndarray
    phi_starts: np.ndarray


class CompiledPlan(NamedTuple):
    """The result of :func:`plan_section`.

    Attributes:
        status: :data:`~.euler_lagrange.OK`, ``SINGULAR_KKT`` (with ``segment``) or
            ``SINGULAR_JUNCTION``.
        segment: The failing segment of a singular A_ho, else -1.
        aug: [[A_k, P_k], [0, D]] per segment, (K, N, N) with N = nz + n.
        flow: e^{h aug_k} on [I; 0] and [0; phi(0)], (K, N, nz + 1).
        starts: Segment start states w_k(0) = [z_k(0); phi(0)], (K, N).
        states: w_k(thetas[m] h), (n_theta, K, N).
        balance: Balancing diagonal of the exponentials, (N,).
        gap: max |y_k(h / 2) - Y_k| [rad]: the plan against its linearisation points.
    """

    status: int
    segment: int
    aug: np.ndarray
    flow: np.ndarray
    starts: np.ndarray
    states: np.ndarray
    balance: np.ndarray
    gap: float


def plan_section(arrays, seg, null=None) -> CompiledPlan:
    """The multi-segment section from its coefficients, in one compiled call.

    Args:
        arrays: :class:`~predictive_control.problem.linearisation.SectionArrays`.
        seg: :class:`SegmentData`.
        null: (K, p) bool or None: the constraint slots that hold no constraint on a
            segment (:func:`~.euler_lagrange.euler_lagrange`; the hard torque bounds').

    Returns:
        :class:`CompiledPlan`.
    """
    if null is None:
        return CompiledPlan(*_plan_multisegment(arrays, seg))
    return CompiledPlan(*_plan_multisegment(arrays, seg, null))


@jit
def _plan_multisegment(arrays, seg, null=None):
    """:func:`plan_section`'s compiled body: :func:`_plan_section`'s, the flows of
    independent segments by :func:`~.stiff_flow.flows_direct` (stiff segments scaled and
    squared directly). :func:`_plan_section` stays the paper's method's entry
    (:mod:`~predictive_control.solvers.one_linearisation`), its code unchanged, so that
    its figures stay bit for bit."""
    p, f = arrays.alpha_g.shape[1], arrays.alpha_g.shape[2]
    # Without slots the builder is called as before the slots existed, without the mask.
    if null is None:
        aug, Rr, Cr, status, bad = euler_lagrange(
            arrays.alpha_E,
            arrays.beta_E,
            arrays.gamma_E,
            arrays.P_E,
            arrays.alpha_g,
            arrays.beta_g,
            arrays.gamma_g,
            arrays.P_g,
            seg.D,
        )
    else:
        aug, Rr, Cr, status, bad = euler_lagrange(
            arrays.alpha_E,
            arrays.beta_E,
            arrays.gamma_E,
            arrays.P_E,
            arrays.alpha_g,
            arrays.beta_g,
            arrays.gamma_g,
            arrays.P_g,
            seg.D,
            null,
        )
    K, N, n = aug.shape[0], aug.shape[1], seg.D.shape[0]
    nz = N - n
    if status != OK or seg.phi_starts.shape[0] > 0:  # (shared segments: the paper's flows)
        start_values = np.zeros(2 * f)
        start_values[f:] = seg.v0
        return _solve_segments(aug, Rr, Cr, status, bad, f, p, start_values, 4 * f, arrays,
                               seg)  # fmt: skip
    d = balance(aug[0])
    stack = balanced_stack(aug, seg.h, d)
    flow, _ = flows_direct(aug, seg.h, d, f, p, seg.phi0, stack)
    start_values = np.zeros(2 * f)  # y = 0, y' = q'_s (Eqs. (14)-(15))
    start_values[f:] = seg.v0
    X, Yb, b, rows = junction_rows(flow, Rr, Cr, seg.phi0, seg.phih, start_values, 4 * f,
                                   f, p, arrays.terminal_c, arrays.terminal_P)  # fmt: skip
    Z, ok = solve_junctions_blocked(X, Yb, b, rows)
    starts = np.empty((K, N))
    n_theta = seg.thetas.shape[0]
    states = np.empty((n_theta, K, N))
    if not ok:
        return SINGULAR_JUNCTION, -1, aug, flow, starts, states, d, np.nan
    for k in range(K):
        starts[k, :nz] = Z[k]
        starts[k, nz:] = seg.phi0
    if n_theta == 0:
        return OK, -1, aug, flow, starts, states, d, np.nan
    states = states_within_batched(aug, starts, seg.h, d, seg.thetas, stack)
    gap, y0 = 0.0, 3 * f + 2 * p  # the plan against its points (thetas[0] = 1/2)
    for k in range(K):
        for i in range(f):
            gap = max(gap, abs(states[0, k, y0 + i] - seg.Y[k, i]))
    return OK, -1, aug, flow, starts, states, d, gap


@jit
def _plan_section(arrays, seg):
    """:func:`plan_section`'s compiled body. It returns a plain tuple: boxing a named
    tuple calls its Python constructor, and a Ctrl-C arriving just then crashed numba's
    boxing code (segmentation fault, numba 0.68)."""
    p, f = arrays.alpha_g.shape[1], arrays.alpha_g.shape[2]
    aug, Rr, Cr, status, bad = euler_lagrange(
        arrays.alpha_E,
        arrays.beta_E,
        arrays.gamma_E,
        arrays.P_E,
        arrays.alpha_g,
        arrays.beta_g,
        arrays.gamma_g,
        arrays.P_g,
        seg.D,
    )
    start_values = np.zeros(2 * f)  # y = 0, y' = q'_s (Eqs. (14)-(15))
    start_values[f:] = seg.v0
    return _solve_segments(aug, Rr, Cr, status, bad, f, p, start_values, 4 * f, arrays, seg)


def plan_torque_rate_section(arrays, rate, seg) -> CompiledPlan:
    """The multi-segment section of the torque-rate variant
    (:mod:`predictive_control.problem.torque_rate`) in one compiled call: its system
    (:func:`~.torque_rate.torque_rate_system`), then the flows, junction rows and solve of
    :func:`plan_section`.

    Args:
        arrays: :class:`~predictive_control.problem.linearisation.SectionArrays`.
        rate: :class:`~.torque_rate.TorqueRateData`.
        seg: :class:`SegmentData` (``phi_starts`` empty: independent segments).

    Returns:
        :class:`CompiledPlan` with z = [y'''; lam'; tau'; y''; lam; tau; y'; y] (status
        ``SINGULAR_KKT``: M singular at ``segment``).
    """
    return CompiledPlan(*_plan_torque_rate_section(arrays, rate, seg))


@jit
def _plan_torque_rate_section(arrays, rate, seg):
    """:func:`plan_torque_rate_section`'s compiled body (a plain tuple, as
    :func:`_plan_section`)."""
    f, m = rate.H.shape
    aug, Rr, Cr, status, bad = torque_rate_system(
        arrays.beta_E, arrays.gamma_E, arrays.P_E, arrays.id_const, rate, seg.D
    )
    start_values = np.zeros(2 * f + m)  # y = 0, y' = q'_s, tau = the torque applied before
    start_values[f : 2 * f] = seg.v0
    start_values[2 * f :] = rate.tau_start
    # (lam, tau) in the places of mu: p = f + m; y, y', tau, p1, p0, p_tau continuous.
    return _solve_segments(aug, Rr, Cr, status, bad, f, f + m, start_values, 4 * f + 2 * m,
                           arrays, seg)  # fmt: skip


@jit
def _solve_segments(aug, Rr, Cr, status, bad, f, p, start_values, n_continuity, arrays, seg):
    """The part of a section solve that the variants share: from the segments' augmented
    matrices (z of Eq. (35) with sizes f and p) and boundary rows (in the order of
    :func:`~.junction.junction_rows`) to the flows, the junction solve, the states within
    the segments and the consistency gap. Returns :class:`CompiledPlan`'s fields."""
    K = aug.shape[0]
    n = seg.D.shape[0]
    nz = 4 * f + 2 * p
    N = nz + n
    n_theta = seg.thetas.shape[0]
    starts = np.empty((K, N))
    states = np.empty((n_theta, K, N))
    if status != OK:
        return status, bad, aug, np.empty((K, N, nz + 1)), starts, states, np.ones(N), np.nan
    d = balance(aug[0])
    shared = seg.phi_starts.shape[0] > 0
    stack = balanced_stack(aug[:0] if shared and n_theta == 0 else aug, seg.h, d)
    if shared:
        flow, _ = shared_segment_flow(aug, seg.h, d, f, p, seg.phi_starts, seg.phih)
    else:
        flow, _ = segment_flow_shifted(aug, seg.h, d, f, p, seg.phi0, stack)
    X, Yb, b, rows = junction_rows(flow, Rr, Cr, seg.phi0, seg.phih, start_values, n_continuity,
                                   f, p, arrays.terminal_c, arrays.terminal_P)  # fmt: skip
    Z, ok = solve_junctions_blocked(X, Yb, b, rows)
    if not ok:
        return SINGULAR_JUNCTION, -1, aug, flow, starts, states, d, np.nan
    for k in range(K):
        starts[k, :nz] = Z[k]
        starts[k, nz:] = seg.phi0
    if n_theta == 0:
        return OK, -1, aug, flow, starts, states, d, np.nan
    states = states_within_batched(aug, starts, seg.h, d, seg.thetas, stack)
    # How far the plan's mid-segment configurations are from the points (thetas[0] = 1/2).
    gap, y0 = 0.0, 3 * f + 2 * p
    for k in range(K):
        for i in range(f):
            gap = max(gap, abs(states[0, k, y0 + i] - seg.Y[k, i]))
    return OK, -1, aug, flow, starts, states, d, gap


def compiled_here() -> bool:
    """Whether numba's cache holds the section kernel already (else its first call
    compiles it and the kernels it calls: most of the ~2 min that solvers.compiled's
    warm-up takes on a cold cache)."""
    cache = getattr(_plan_section, "_cache", None)
    path = getattr(cache, "_cache_path", None)
    if path is None or not os.path.isdir(path):
        return False
    return any(
        name.startswith("section._plan_section") and name.endswith(".nbi")
        for name in os.listdir(path)
    )
