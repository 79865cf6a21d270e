"""The arithmetic of one closed-loop step, compiled: the plant's RK4 update and the
divergence check.

The plant (:class:`~predictive_control.sim.pinocchio_plant.PinocchioPlant`) integrates Eq. (1) by
the classical fourth-order Runge-Kutta method (paper Sec. 3): from (q, v) and the stage
slopes (v_i, q''_i),

    stage i:  q_i = q + c_i h v_{i-1},   v_i = v + c_i h q''_{i-1}   (c = 1/2, 1/2, 1)
    update:   q+ = q + h/6 (v_1 + 2 v_2 + 2 v_3 + v_4)
              v+ = v + h/6 (q''_1 + 2 q''_2 + 2 q''_3 + q''_4).

Where the configuration is Euclidean (nq = nv: revolute and prismatic joints) ``q + dq``
is Pinocchio's ``integrate``, and each line is one compiled call instead of a chain of
small numpy operations (the stages' dynamics stay Pinocchio's ABA). The kernels round as
numpy does, operation by operation in the same order (``jit_exact``), so the integrator
is the numpy one bit for bit.
"""

from __future__ import annotations

import math

import numpy as np

from ..compiled import jit_exact, register_warm_up
from ..model.dynamics import known_torque_force


@jit_exact
def stage_state(q, v, dq, a, step, q_s, v_s):
    """(q + step dq, v + step a): the state of an RK4 stage, written into ``q_s`` and
    ``v_s``, shapes (n,), (n,) (arrays the caller allocates: numpy's allocation and
    no returned arrays to box make the call a fraction of one that returns them)."""
    for i in range(q.shape[0]):
        q_s[i] = q[i] + step * dq[i]
        v_s[i] = v[i] + step * a[i]


@jit_exact
def _finite(tau):
    """Whether every entry of tau is finite (their sum is: NaN and inf propagate)."""
    total = 0.0
    for j in range(tau.shape[0]):
        total += tau[j]
    return math.isfinite(total)


@jit_exact
def stage_force(q, v, dq, a, step, terms, tau, q_s, v_s, out):
    """:func:`stage_state` and, for a torque known before the stage's state (an open-loop
    plan's), the right-hand side of Eq. (1) there, ``H tau + tau_passive(q_s, v_s)``,
    written into ``out`` (``terms = [H, -k, q_rest, c]`` of
    :attr:`PartitionedDynamics.force_terms
    <predictive_control.model.dynamics.PartitionedDynamics.force_terms>``): one call for
    the two, rounding as they do (the force as ``forward_dynamics`` builds it with no
    further force). Returns False, leaving ``out`` unwritten, if tau is not finite."""
    for i in range(q.shape[0]):
        q_s[i] = q[i] + step * dq[i]
        v_s[i] = v[i] + step * a[i]
    if not _finite(tau):
        return False
    known_torque_force(terms, tau, q_s, v_s, out)
    return True


@jit_exact
def open_loop_start(q, v, tau, terms, W):
    """The first stage of an open-loop step (its torque known): (q, v) kept as rows 0 and
    1 of the step's work array ``W`` (:data:`OPEN_LOOP_ROWS`) and the right-hand side of
    Eq. (1) at (q, v) under ``tau``, ``H tau + tau_passive(q, v)``, written into its force
    row, rounding as :meth:`PartitionedDynamics.forward_dynamics
    <predictive_control.model.dynamics.PartitionedDynamics.forward_dynamics>` builds it
    (``terms`` as in :func:`stage_force`). Returns False, writing nothing, if tau is not
    finite."""
    if not _finite(tau):
        return False
    for i in range(q.shape[0]):
        W[0, i] = q[i]
        W[1, i] = v[i]
    known_torque_force(terms, tau, q, v, W[8])
    return True


@jit_exact
def open_loop_stage(W, k, a, tau, step, terms):
    """:func:`stage_force` of RK4 stage k + 1 (k = 1, 2, 3) on the work array ``W`` of
    :func:`open_loop_start`: the previous stage's slope ``a`` kept as row 8 + k, the
    stage's state (q + step v_k, v + step a) as rows 2k, 2k + 1 (v_1 = v), its force in
    row 8; the same arithmetic in the same order as :func:`stage_force`, with four array
    arguments instead of nine. Returns False, leaving the force row unwritten, if tau is
    not finite."""
    n = W.shape[1]
    dq = 1 if k == 1 else 2 * k - 1
    qs, vs = 2 * k, 2 * k + 1
    for i in range(n):
        W[8 + k, i] = a[i]
        W[qs, i] = W[0, i] + step * W[dq, i]
        W[vs, i] = W[1, i] + step * a[i]
    if not _finite(tau):
        return False
    known_torque_force(terms, tau, W[qs], W[vs], W[8])
    return True


@jit_exact
def open_loop_update(W, a4, h, q_new, v_new):
    """:func:`rk4_update_finite` from the work array of :func:`open_loop_stage` (rows
    0, 1: q, v; 3, 5, 7: v_2, v_3, v_4; 9, 10, 11: q''_1, q''_2, q''_3) and the last
    slope ``a4``: (q+, v+) into ``q_new``, ``v_new``, and whether they are finite."""
    rk4_update(W[0], W[1], W[3], W[5], W[7], W[9], W[10], W[11], a4, h, q_new, v_new)
    return finite_state(q_new, v_new)


OPEN_LOOP_ROWS = 12
"""Rows of the open-loop step's work array: q, v, (q_i, v_i) of stages 2-4, the force
of the stage at hand, the slopes q''_1 .. q''_3."""


@jit_exact
def rk4_update(q, v, v2, v3, v4, a1, a2, a3, a4, h, q_new, v_new):
    """(q+, v+) of the RK4 update from the stage slopes (module docstring; the first
    stage's position slope is v itself), written into ``q_new`` and ``v_new``."""
    w = h / 6.0
    for i in range(q.shape[0]):
        q_new[i] = q[i] + w * (((v[i] + 2.0 * v2[i]) + 2.0 * v3[i]) + v4[i])
        v_new[i] = v[i] + w * (((a1[i] + 2.0 * a2[i]) + 2.0 * a3[i]) + a4[i])


@jit_exact
def rk4_update_finite(q, v, v2, v3, v4, a1, a2, a3, a4, h, q_new, v_new):
    """:func:`rk4_update`, then :func:`finite_state` of (q+, v+), in one call: whether
    every entry of the new state is finite."""
    rk4_update(q, v, v2, v3, v4, a1, a2, a3, a4, h, q_new, v_new)
    return finite_state(q_new, v_new)


@jit_exact
def within_bounds(q, v, tau, tcp, axes, desired, max_speed, max_error_m, max_torque):
    """Whether a logged step is certainly inside the divergence bounds: q finite, every
    |v_i| <= max_speed, |tcp[axes] - desired| <= max_error_m, every |tau_j| <= max_torque
    (False also for any NaN; the simulator then looks closer)."""
    total = 0.0
    for i in range(q.shape[0]):
        total += q[i]
    if not math.isfinite(total):
        return False
    for i in range(v.shape[0]):
        if not abs(v[i]) <= max_speed:
            return False
    squared = 0.0
    for i in range(axes.shape[0]):
        e = tcp[axes[i]] - desired[i]
        squared += e * e
    if not math.sqrt(squared) <= max_error_m:
        return False
    for j in range(tau.shape[0]):
        if not abs(tau[j]) <= max_torque:
            return False
    return True


@jit_exact
def log_step(k, q, v, a, tau, tcp, log, axes, desired, max_speed, max_error_m, max_torque):
    """Row k of the run's log set to the step's (q, v, a, tau, tcp), side by side (``log``
    of shape (steps, nq + 2 f + m + 3): columns q, v, a, tau, tcp in turn), then
    :func:`within_bounds` of the step against ``desired[k]``, in one call."""
    c = 0
    for i in range(q.shape[0]):
        log[k, c + i] = q[i]
    c += q.shape[0]
    n = v.shape[0]
    for i in range(n):
        log[k, c + i] = v[i]
        log[k, c + n + i] = a[i]
    c += 2 * n
    for j in range(tau.shape[0]):
        log[k, c + j] = tau[j]
    c += tau.shape[0]
    for i in range(3):
        log[k, c + i] = tcp[i]
    return within_bounds(q, v, tau, tcp, axes, desired[k], max_speed, max_error_m, max_torque)


def log_columns(nq: int, nv: int, m: int) -> tuple[slice, ...]:
    """The column ranges of q, v, a, tau and the TCP in :func:`log_step`'s log."""
    ends = np.cumsum([nq, nv, nv, m, 3]).tolist()
    return tuple(slice(start, end) for start, end in zip([0, *ends[:-1]], ends))


@jit_exact
def finite_state(q, v):
    """Whether every entry of q and v is finite."""
    total = 0.0
    for i in range(q.shape[0]):
        total += q[i]
    for i in range(v.shape[0]):
        total += v[i]
    return math.isfinite(total)


def warm_up() -> None:
    """Load (the first time on a machine: compile) the step kernels with a run's argument
    types (C-contiguous float64 vectors, the torque also read-only, Python floats)."""
    x = np.zeros(2)
    stage_state(x, x, x, x, 0.5, np.empty(2), np.empty(2))
    locked = np.zeros(2)
    locked.setflags(write=False)
    for tau in (x, locked):
        stage_force(x, x, x, x, 0.5, np.zeros((2, 5)), tau, np.empty(2), np.empty(2), np.empty(2))
    rk4_update(x, x, x, x, x, x, x, x, x, 1e-3, np.empty(2), np.empty(2))
    finite_state(x, x)
    rk4_update_finite(x, x, x, x, x, x, x, x, x, 1e-3, np.empty(2), np.empty(2))
    W = np.zeros((OPEN_LOOP_ROWS, 2))
    for tau in (x, locked):
        open_loop_start(x, x, tau, np.zeros((2, 5)), W)
        open_loop_stage(W, 1, x, tau, 0.5, np.zeros((2, 5)))
    open_loop_update(W, x, 1e-3, np.empty(2), np.empty(2))
    axes = np.arange(2)
    locked = np.zeros(2)
    locked.setflags(write=False)
    log, desired = np.zeros((2, 13)), np.zeros((2, 2))
    for tau in (x, locked):
        within_bounds(x, x, tau, np.zeros(3), axes, x, 1.0, 1.0, 1.0)
        log_step(0, x, x, x, tau, np.zeros(3), log, axes, desired, 1.0, 1.0, 1.0)


register_warm_up(__name__, warm_up)
